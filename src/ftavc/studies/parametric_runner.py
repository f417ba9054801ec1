"""The parametric-fault study runner (Chapter VI, Figures 6-4 / 6-6): RLS vs Beard-Jones.

The plant becomes a case of a :class:`~ftavc.fdi.parametric.SystemLibrary` (e.g. a
mass added at midspan) at ``fault_time``; two detectors watch it and each drives the
switch to the matching controller:

* continuous RLS on the modal parameters (eq. 6-7, 6-8) and the system-library
  automaton (:class:`~ftavc.fdi.parametric.RLSDetector`, Figure 6-3);
* a Beard-Jones filter on the dominant direction of ``Delta A`` (eq. 6-9..6-11), its
  continuous residual conditioned, thresholded and debounced by the
  :class:`~ftavc.supervisor.Supervisor` (policy ``latch``).

Because RLS is nonlinear it is not a block of the LTI simulator: the detectors run
causally on a record in which the controller stays nominal, and the loop is then
re-simulated with the switch scheduled one sample after each detection. The
re-simulated record must agree with the first one up to the switch (nothing before it
depends on the switch); the two are compared with a stated relative tolerance
(:data:`PREFIX_RTOL`), never for bit identity: the block simulator may partition the
record differently around a scheduled switch, which changes the rounding (1 ulp).

This module belongs to the studies layer: it combines the controllers, fdi,
simulation and supervisor layers (it was ``ftavc.fdi.parametric.run_*`` before).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import control
import numpy as np

from ..controllers.parametric_library import design_controller_library
from ..evaluation import calibrate_thresholds
from ..exceptions import ModelError
from ..fdi.parametric import (
    ParametricDetection,
    RLSDetector,
    SystemLibrary,
    design_parametric_beard_jones,
)
from ..fdi.rls import ContinuousRLS, RLSResult
from ..models.beam import PiezoBeam
from ..models.signals import input_indices
from ..simulation import PlantChange, Simulator
from ..simulation.faults import Disturbance, SensorNoise
from ..supervisor.core import Conditioning, Supervisor

__all__ = ["PREFIX_RTOL", "run_added_mass_scenario", "run_parametric_scenario"]

PREFIX_RTOL = 1e-9
"""Relative tolerance (of ``max |y|``) of the re-simulated record against the first one
before the switch: far above round-off (~1e-16), far below any physical effect."""


def _passthrough_monitor(
    extra: control.StateSpace | None, labels: Sequence[str]
) -> control.StateSpace:
    """Monitor = ``extra`` (BJ) outputs followed by the known inputs ``labels`` (recorded)."""
    if extra is None:
        ins = list(labels)
        D = np.eye(len(ins))
        return control.ss(np.zeros((0, 0)), np.zeros((0, len(ins))), np.zeros((len(ins), 0)),
                          D, inputs=ins, outputs=[f"rec_{s}" for s in labels], name="recorder")
    ins = list(extra.input_labels)
    for s in labels:
        if s not in ins:
            ins.append(s)
    A = np.asarray(extra.A)
    B = np.zeros((A.shape[0], len(ins)))
    B[:, : extra.ninputs] = np.asarray(extra.B)
    C = np.vstack([np.asarray(extra.C), np.zeros((len(labels), A.shape[0]))])
    D = np.zeros((extra.noutputs + len(labels), len(ins)))
    D[: extra.noutputs, : extra.ninputs] = np.asarray(extra.D)
    for r, s in enumerate(labels):
        D[extra.noutputs + r, ins.index(s)] = 1.0
    outs = list(extra.output_labels) + [f"rec_{s}" for s in labels]
    return control.ss(A, B, C, D, inputs=ins, outputs=outs, name="monitor_and_recorder")


@dataclass
class _Run:
    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    d: np.ndarray
    bj: np.ndarray
    mode: np.ndarray
    mode_names: list[str]
    switch_samples: list[int]
    result: Any


def _simulate(sim, duration, faults, disturbance, noise, seed, schedule, n_bj) -> _Run:
    res = sim.run(duration, faults, disturbance=disturbance, sensor_noise=noise, seed=seed,
                  mode_schedule=schedule, initial_mode="nominal")
    raw = np.asarray(res.residual_raw)
    return _Run(t=res.t, y=np.asarray(res.y), u=np.asarray(res.u_cmd), d=raw[:, n_bj:],
                bj=raw[:, :n_bj], mode=np.asarray(res.mode), mode_names=list(res.mode_names),
                switch_samples=list(res.switch_samples), result=res)


def run_added_mass_scenario(
    beam: PiezoBeam, *, fraction: float = 0.1, position: float | None = None, **kwargs: Any
) -> dict[str, Any]:
    """Figures 6-4 / 6-6: a point mass (``fraction`` of the beam's mass at ``position``,
    default midspan) added at ``fault_time`` (default 2 s); see
    :func:`run_parametric_scenario` for the other arguments and the result."""
    lib = SystemLibrary.added_mass(beam, fraction, position)
    return run_parametric_scenario(lib, fault="added_mass", **kwargs)


def _scan_all(spec: Supervisor, names: list[str], raw: np.ndarray, start: int,
              dt: float) -> tuple[int, np.ndarray]:
    """Run the supervisor over the whole record from ``start``; return the first switch
    sample (-1 if none) and the continuous (conditioned) residual."""
    stt = spec.bind(names, raw.shape[1]).new_state(dt)
    raw = np.ascontiguousarray(raw)
    c = np.zeros_like(raw)
    bits = np.zeros(raw.shape, np.int8)
    m = np.zeros(raw.shape[0], np.int64)
    first, pos = -1, start
    while pos < raw.shape[0]:
        k = stt.scan(raw[pos:], c[pos:], bits[pos:], m[pos:])
        if k < 0:
            break
        if first < 0:
            first = pos + k
        pos += k + 1
    return first, c


def _setup(lib: SystemLibrary, fault: str, bj_case: str | None, controllers, dt: float,
           bj_options) -> SimpleNamespace:
    """Check the cases, design the controllers and the parametric BJ filter, build the
    simulator (plant nominal, monitor = BJ filter + recorder of the known inputs)."""
    if fault not in lib or lib.code(fault) == 0:
        raise ModelError(f"fault must name a non-nominal case of the library {lib.names}")
    if controllers is None:
        controllers, _ = design_controller_library(lib)
    missing = [n for n in lib.names if n not in controllers]
    if missing:
        raise ModelError(f"controller library has no entry for {missing}")
    bj_case = fault if bj_case is None else bj_case
    if bj_case not in lib or lib.code(bj_case) == 0:
        raise ModelError(f"bj_case must name a non-nominal case of the library {lib.names}")
    sys0 = lib.statespace("nominal")
    pbj = design_parametric_beard_jones(sys0, lib.statespace(bj_case),
                                        **{"names": [bj_case], **dict(bj_options or {})})
    known = [sys0.input_labels[i] for i in input_indices(sys0, "d")]
    mon = _passthrough_monitor(pbj.monitor, known)
    return SimpleNamespace(lib=lib, fault=fault, bj_case=bj_case, controllers=controllers,
                           sys0=sys0, sys1=lib.statespace(fault), pbj=pbj, known=known,
                           nbj=pbj.monitor.noutputs, sim=Simulator(sys0, controllers, mon, None,
                                                                   dt=dt))


def _calibrate_bj(env, duration, dist, noise, seeds, cond, skip, dt, false_alarm_per_hour,
                  window, floor) -> tuple[np.ndarray, Any]:
    """BJ thresholds from fault-free runs (seeds ``seeds``) for a false-alarm target: the
    one threshold rule of the studies (:func:`ftavc.evaluation.calibrate_thresholds`)."""
    sup_cal = Supervisor(threshold=1e300, fault_names=env.pbj.fault_names, actuators=[0],
                         policy="latch", conditioning=cond)
    arrays = []
    for sd in seeds:
        cal = _simulate(env.sim, duration, (), dist, noise, int(sd), [(0.0, "nominal")],
                        env.nbj)
        _, c = _scan_all(sup_cal, env.pbj.fault_names, cal.bj, 0, dt)
        arrays.append(np.abs(c[skip:]))
    try:
        calib = calibrate_thresholds(arrays, dt, false_alarm_rate_per_hour=false_alarm_per_hour,
                                     window=min(window, (duration - skip * dt) / 5),
                                     n_bootstrap=0, fault_names=env.pbj.fault_names)
    except ModelError:  # no tail to fit (a constant residual): its peak, never below floor
        return np.maximum(np.max(np.vstack(arrays), axis=0), floor), None
    return np.maximum(calib.thresholds, floor), calib


def _prefix_agreement(run: _Run, base: _Run, k: int) -> float:
    """``max |y_run - y_base| / max |y_base|`` over the samples before the switch."""
    if k <= 0:
        return 0.0
    scale = float(np.max(np.abs(base.y[:k]))) or 1.0
    return float(np.max(np.abs(run.y[:k] - base.y[:k]))) / scale


def run_parametric_scenario(
    library: SystemLibrary,
    *,
    fault: str = "added_mass",
    bj_case: str | None = None,
    fault_time: float = 2.0,
    fault_clear: float | None = None,
    duration: float = 4.0,
    dt: float = 5e-4,
    disturbance_rms: float = 1.0,
    disturbance_band: tuple[float, float] = (1.0, 200.0),
    noise_fraction: float = 0.01,
    alpha: float = 2.0,
    rls_threshold: float = 0.02,
    rls_debounce: float = 0.05,
    bj_debounce: float = 0.01,
    seed: int = 0,
    calibration_seeds: Sequence[int] | None = None,
    false_alarm_per_hour: float = 1.0,
    calibration_window: float = 0.1,
    threshold_floor: float = 1e-6,
    rls_options: Mapping[str, Any] | None = None,
    bj_options: Mapping[str, Any] | None = None,
    conditioning: Any = None,
    controllers: Mapping[str, control.StateSpace] | None = None,
) -> dict[str, Any]:
    """The plant becomes case ``fault`` of ``library`` at ``fault_time``; RLS and
    Beard-Jones detection; supervisor switch to the matching controller.

    The RLS automaton may switch to any case of the library (the one the estimates
    match); the Beard-Jones filter (one direction, from ``Delta A`` of case
    ``bj_case``, default ``fault``) has no system library (Figure 6-5) and switches to
    ``bj_case`` when its residual crosses the threshold -- whatever changed the plant.

    Steps: (1) a noise-free nominal run sets the sensor-noise RMS to ``noise_fraction``
    of each sensor's RMS; (2) fault-free runs with ``calibration_seeds`` (default: 8
    seeds derived from ``seed``, never equal to it) set the BJ threshold for
    ``false_alarm_per_hour`` (Rice tail of the onset counts of the conditioned residual after
    0.5 s, never below ``threshold_floor``); (3) the plant changes at ``fault_time``
    with the controller left nominal; both detectors run causally on the record; (4)
    for each detector the loop is re-simulated with the switch scheduled one sample
    after its detection, the record before the switch is compared with the first one
    (``prefix_rel_diff``, ``prefix_consistent`` at :data:`PREFIX_RTOL`), and the
    detector is re-run on the new record to confirm it; (5) RLS: while the automaton
    switches again on the reconfigured loop (e.g. back to nominal when the plant change
    ends at ``fault_clear``), that switch is scheduled too and the loop re-simulated
    (:func:`_close_the_loop`: the on-line automaton, exactly, for a causal detector);
    ``schedule`` lists the switches.

    Returns a dict with ``library``, ``controllers``, ``bj_filter``, ``bj_threshold``,
    ``bj_calibration`` (ThresholdCalibration), ``calibration_seeds``, ``noise_rms``,
    ``base_run`` and, per method ``"rls"`` / ``"bj"``: ``detection_time``, ``delay``
    (``inf`` if the fault was missed), ``target``, ``n_switches``, ``switch_times``,
    ``final_mode``, ``prefix_rel_diff``, ``prefix_consistent``, ``redetect_time``,
    ``run`` and, for RLS, ``estimates``, ``detection``, ``alarm_time`` /
    ``alarm_delay``; plus ``timings``.
    """
    t_start = time.perf_counter()
    env = _setup(library, fault, bj_case, controllers, dt, bj_options)
    if calibration_seeds is None:
        from .runner import derive_seed

        calibration_seeds = [derive_seed(seed, "calibration", i) for i in range(8)]
    if int(seed) in [int(s) for s in calibration_seeds]:
        raise ModelError(f"calibration seeds {list(calibration_seeds)} contain the run seed "
                         f"{seed}: the thresholds would be calibrated on the run's own noise")
    dist = Disturbance(rms=disturbance_rms, band=tuple(disturbance_band))
    events = [PlantChange(plant=env.sys1, name=fault, start=fault_time, stop=fault_clear)]
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    clean = _simulate(env.sim, duration, (), dist, None, seed, [(0.0, "nominal")], env.nbj)
    rms = np.sqrt(np.mean(clean.y**2, axis=0))
    noise = (SensorNoise(rms=tuple(float(v) for v in noise_fraction * rms))
             if noise_fraction > 0 else None)
    cond = Conditioning() if conditioning is None else conditioning
    skip = int(round(0.5 / dt))
    bj_threshold, bj_cal = _calibrate_bj(env, duration, dist, noise, calibration_seeds, cond,
                                         skip, dt, false_alarm_per_hour, calibration_window,
                                         threshold_floor)
    sup = Supervisor(threshold=bj_threshold, fault_names=env.pbj.fault_names, actuators=[0],
                     policy="latch", debounce=bj_debounce, conditioning=cond)
    timings["calibration_s"] = time.perf_counter() - t0
    rls_detect, bj_detect = _detectors(env, sup, skip, dt, alpha, rls_options, rls_threshold,
                                       rls_debounce)
    t0 = time.perf_counter()
    base = _simulate(env.sim, duration, events, dist, noise, seed, [(0.0, "nominal")], env.nbj)
    timings["simulation_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    det0, _ = rls_detect(base)
    timings["rls_s"] = time.perf_counter() - t0
    k_bj, c_base = bj_detect(base)
    out: dict[str, Any] = {
        "library": env.lib, "controllers": env.controllers, "bj_filter": env.pbj,
        "bj_threshold": bj_threshold, "bj_calibration": bj_cal,
        "calibration_seeds": [int(s) for s in calibration_seeds],
        "noise_rms": rms * noise_fraction, "base_run": base, "bj_envelope_base": c_base,
        "rls_detection_base": det0,
    }
    ctx = SimpleNamespace(env=env, duration=duration, events=events, dist=dist, noise=noise,
                          seed=seed, base=base, fault_time=fault_time, sup=sup,
                          bj_threshold=bj_threshold)
    for method in ("rls", "bj"):
        if method == "rls":
            k_det = det0.switch_samples[0] if det0.switch_samples else -1
            target = env.lib.names[int(det0.mode[min(k_det + 1, det0.mode.size - 1)])]
        else:
            k_det, target = k_bj, env.bj_case
        out[method] = _resimulate(ctx, method, k_det, target, rls_detect, bj_detect)
    timings["total_s"] = time.perf_counter() - t_start
    out["timings"] = timings
    return out


def _detectors(env, sup: Supervisor, skip: int, dt: float, alpha: float, rls_options,
               rls_threshold: float, rls_debounce: float):
    """The two causal detectors on a record: RLS + automaton, and the BJ supervisor."""
    opts = {"alpha": alpha, "input_hold": {lab: "zoh" for lab in env.known}}
    opts.update(dict(rls_options or {}))
    detector = RLSDetector(env.lib, threshold=rls_threshold, debounce=rls_debounce)

    def rls_detect(run: _Run) -> tuple[ParametricDetection, RLSResult]:
        est = ContinuousRLS(env.lib.regression_model(), **opts)
        inputs = {**{lab: run.d[:, i] for i, lab in enumerate(env.known)},
                  **{f"u{i + 1}": run.u[:, i] for i in range(run.u.shape[1])}}
        res = est.run(run.y, inputs, dt)
        return detector.evaluate(res), res

    def bj_detect(run: _Run) -> tuple[int, np.ndarray]:
        # the start-up transient (first 0.5 s) is skipped, as in the calibration
        return _scan_all(sup, env.pbj.fault_names, run.bj, skip, dt)

    return rls_detect, bj_detect


def _resimulate(c: SimpleNamespace, method: str, k_det: int, target: str | None,
                rls_detect, bj_detect) -> dict[str, Any]:
    """Step (4): the loop with the switch scheduled one sample after the detection."""
    base = c.base
    rec: dict[str, Any] = {"detection_sample": k_det, "target": target}
    if k_det < 0:
        rec.update(detection_time=float("nan"), delay=float("inf"), n_switches=0,
                   switch_times=[], final_mode="nominal", run=base, target=None,
                   prefix_rel_diff=0.0, prefix_consistent=True,
                   redetect_time=float("nan"), automaton_switches=0)
        return rec
    t_det = float(base.t[k_det])
    t_sw = float(base.t[min(k_det + 1, base.t.size - 1)])
    run = _simulate(c.env.sim, c.duration, c.events, c.dist, c.noise, c.seed,
                    [(0.0, "nominal"), (t_sw, target)], c.env.nbj)
    k_sw = k_det + 1
    rec["prefix_rel_diff"] = _prefix_agreement(run, base, k_sw)
    rec["prefix_consistent"] = bool(rec["prefix_rel_diff"] <= PREFIX_RTOL)
    names = run.mode_names
    modes = [names[int(m)] for m in run.mode]
    changes = [i for i in range(1, len(modes)) if modes[i] != modes[i - 1]]
    rec.update(detection_time=t_det, delay=t_det - c.fault_time, switch_time=t_sw,
               n_switches=len(changes), switch_times=[float(run.t[i]) for i in changes],
               final_mode=modes[-1], run=run)
    if method == "rls":
        det, est = rls_detect(run)
        schedule = [(0.0, "nominal"), (t_sw, target)]
        run, det, est, schedule = _close_the_loop(c, run, det, est, schedule, rls_detect)
        if len(schedule) > 2:  # the automaton switched again on the reconfigured loop
            modes = [run.mode_names[int(m)] for m in run.mode]
            changes = [i for i in range(1, len(modes)) if modes[i] != modes[i - 1]]
            rec.update(n_switches=len(changes), switch_times=[float(run.t[i]) for i in changes],
                       final_mode=modes[-1], run=run)
        rec.update(detection=det, estimates=est, redetect_time=det.detection_time(),
                   automaton_switches=det.n_switches, alarm_time=det.alarm_time(),
                   schedule=schedule)
        rec["alarm_delay"] = rec["alarm_time"] - c.fault_time
    else:
        k2, c2 = bj_detect(run)
        rec["redetect_time"] = float(run.t[k2]) if k2 >= 0 else float("nan")
        rec["envelope"] = c2
        rec["automaton_switches"] = int(k2 >= 0)
        after = c2[k2:] if k2 >= 0 else c2[:0]
        # would a non-latching ("follow") rule release it?  min envelope / threshold_off
        rec["min_envelope_over_release"] = (
            float(np.min(after / (c.sup.hysteresis * c.bj_threshold))) if after.size else
            float("nan"))
    return rec


MAX_LOOP_PASSES = 6
"""Re-simulations :func:`_close_the_loop` may add (one per further automaton switch)."""


def _close_the_loop(c: SimpleNamespace, run: _Run, det, est, schedule: list, rls_detect):
    """The automaton in the loop, exactly, for a causal detector: while the detector run
    on the reconfigured record switches more often than the schedule holds, schedule its
    next switch (one sample after it) and re-simulate. Nothing before a switch depends
    on it, so the fixed point is the trajectory of an on-line supervisor; the earlier
    switches are reproduced on every pass (checked: the detector's first switches must
    name the scheduled cases, else :class:`ModelError`)."""
    T = run.t.size
    for _ in range(MAX_LOOP_PASSES):
        sw = [(int(k), det.names[int(det.mode[min(k + 1, T - 1)])])
              for k in det.switch_samples]
        done = [name for _, name in schedule[1:]]
        if [name for _, name in sw[: len(done)]] != done[: len(sw)]:
            raise ModelError(f"RLS automaton on the reconfigured loop switched to "
                             f"{[n for _, n in sw]}, not to the scheduled {done}")
        if len(sw) <= len(done):
            break
        k, name = sw[len(done)]
        schedule = schedule + [(float(run.t[min(k + 1, T - 1)]), name)]
        run = _simulate(c.env.sim, c.duration, c.events, c.dist, c.noise, c.seed, schedule,
                        c.env.nbj)
        det, est = rls_detect(run)
    return run, det, est, schedule
