"""Study kind ``ftc``: the fault-tolerant loop (plant, controller library, residual
generator, supervisor) simulated for every variant of the scenario.

Used by ``m1-parity-vs-bj``, ``m2-high-order``, ``m2-truncated``, ``m2-feedthrough``,
``m3-discrete``, ``m4-h2-ftc`` and the demo. Besides the standard run metrics
(:mod:`ftavc.studies.events`) it measures, per run, the stability of every library
controller on the simulated plant, and for the primary run the closed-loop frequency
responses disturbance -> sensor 1 for every fault mode (Figures 2-2, 3-3, 5-11). The
figures and metrics ``[study]`` asks for (Figures 4-6, 5-4, 5-7, 5-10) come from
:mod:`ftavc.studies.extra_figures`; ``[controller] reconfigure = false`` keeps the
nominal controller in every mode (detection only).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import DesignError, ModelError
from ..models import discretize, frequency_response, input_indices
from ..modes import FaultMode, all_modes
from ..plotting import freq_grid, natural_frequencies_of
from . import build
from . import extra_figures as xf
from .figures import frf_modes_figure
from .runner import Context, RunData, StudyOutput

__all__ = ["execute"]


def _sampled(s: dict) -> bool:
    return bool(s["controller"]["sample_rate_hz"]) or s["plant"]["source"] in ("identified",
                                                                               "lab",
                                                                               "model-file")


def _ideal_schedule(s: dict) -> list:
    """Mode schedule of a perfect supervisor: the mode follows the injected faults."""
    monitored = [a - 1 for a in s["controller"]["monitored"]]
    times = sorted({0.0} | {e["onset"] for e in s["faults"]["events"]}
                   | {e["clear"] for e in s["faults"]["events"] if np.isfinite(e["clear"])})
    out = []
    for t in times:
        failed = [e["actuator"] - 1 for e in s["faults"]["events"]
                  if e["onset"] <= t < e["clear"] and e["actuator"] - 1 in monitored]
        out.append((float(t), FaultMode(tuple(failed))))
    return out


def _simulate(s: dict, plant, lib, mon, sup, faults, seed: int, noise_rms=None,
              duration: float | None = None, mode_schedule=None):
    from ..simulation import faults as fl
    from ..simulation.engine import simulate as eng
    d = s["disturbance"]
    dist = None if d["kind"] == "none" or d["rms"] == 0 else fl.Disturbance(
        rms=d["rms"], band=tuple(d["band_hz"]))
    noise = None
    if noise_rms is not None and np.any(np.asarray(noise_rms) > 0):
        noise = fl.SensorNoise(rms=noise_rms)
    dt = None if _sampled(s) else s["run"]["dt"]
    return eng(plant, lib, mon, sup, duration=duration or s["run"]["duration"], dt=dt,
               faults=faults, disturbance=dist, sensor_noise=noise, seed=seed,
               mode_schedule=mode_schedule)


def _noise_rms(s: dict, plant, lib, mon, ctx: Context) -> Any:
    n = s["noise"]
    rms = np.atleast_1d(np.asarray(n["sensor_rms"], float))
    if not np.any(rms > 0):
        return None
    if not n["relative"]:
        return rms if rms.size > 1 else float(rms[0])
    key = build.design_key("noise-ref", s["plant"], s["controller"], s["fdi"], s["disturbance"],
                           s["identification"], s["faults"], s["run"])

    def ref():
        # the run's own faults and disturbance, noise-free, with a perfect supervisor
        # (the mode follows the injected faults): the "signal" of the noise ratio
        res = _simulate(s, plant, lib, mon, None, build.fault_events(s), seed=s["run"]["seed"],
                        mode_schedule=_ideal_schedule(s))
        return np.sqrt(np.mean(res.y ** 2, axis=0))

    yrms = ctx.memo(key, ref)
    return rms * yrms


def calibrated_thresholds(s: dict, plant, lib, mon, fmodel, ctx: Context) -> tuple:
    """``(noise_rms, thresholds, calibration record)`` of a loop: the sensor noise level
    (:func:`_noise_rms`) and the thresholds from fault-free calibration runs on the plant,
    or on the FDI design model (``[thresholds] calibrate_on = "design_model"``, with a
    monitor designed there). The one calibration path of studies and deployments."""
    noise_rms = _noise_rms(s, plant, lib, mon, ctx)
    cplant = cmon = None
    if s["thresholds"]["calibrate_on"] == "design_model":
        cplant = fmodel
        cmon, _ = build.residual_generator(s, ctx, fmodel, lib)
    thr, calib = _thresholds(s, plant, lib, mon, noise_rms, ctx, cplant, cmon)
    return noise_rms, thr, calib


def _thresholds(s: dict, plant, lib, mon, noise_rms, ctx: Context, calib_plant=None,
                calib_mon=None):
    """Residual thresholds of the run: the one rule of every study (``[thresholds]``).

    ``rule = "false_alarm_rate"``: ``calibration_runs`` fault-free runs of the run's own
    set-up (disturbance, noise; on the simulated plant or, ``calibrate_on =
    "design_model"``, on the residual generator's design model), each with a seed
    derived from ``[run] seed`` (:func:`~ftavc.studies.runner.derive_seed`, never the
    run's own), give the thresholds of :func:`ftavc.evaluation.calibrate_thresholds` for
    ``false_alarm_per_hour`` (Rice tail of the onset counts, premise-tested), never below
    ``floor``. ``rule = "fixed"``: ``[supervisor] threshold``.

    Returns ``(thresholds, calibration facts or None)``.
    """
    th = s["thresholds"]
    if th["rule"] == "fixed":
        return s["supervisor"]["threshold"], None
    from ..evaluation import calibrate_thresholds
    from .runner import derive_seed

    key = build.design_key("calib-far", s["plant"], s["controller"], s["fdi"], s["supervisor"],
                           s["thresholds"], s["disturbance"], s["noise"],
                           build.identification_seed(s)
                           if s["plant"]["source"] in ("identified", "lab") else None,
                           s["identification"], s["run"])
    p = plant if calib_plant is None else calib_plant
    m = mon if calib_mon is None else calib_mon
    duration = th["calibration_duration"] or s["run"]["duration"]

    def calib():
        sup = build.supervisor_of(s, 1e30)
        arrays, dt = [], None
        for i in range(th["calibration_runs"]):
            res = _simulate(s, p, lib, m, sup, [], seed=derive_seed(s["run"]["seed"],
                                                                   "calibration", i),
                            noise_rms=noise_rms, duration=duration)
            keep = res.t >= s["run"]["settle"]
            r = np.abs(np.asarray(res.residual, float)[keep])
            if not np.all(np.isfinite(r)):  # a diverging loop: say so, not "NaN threshold"
                k = int(np.argmax(~np.all(np.isfinite(r), axis=1)))
                raise DesignError(
                    f"fault-free calibration run {i + 1} diverged: the residual is not finite "
                    f"from t = {float(res.t[keep][k]):.4g} s, so the loop (plant, fault-free "
                    "controller, filter) is unstable on the simulated plant; check the "
                    "controllers' stability on it (a design on fewer modes than the plant can "
                    "spill over: [controller] design_modes)")
            arrays.append(r)
            dt = float(res.t[1] - res.t[0])
        peak = np.max(np.vstack(arrays), axis=0)
        try:
            cal = calibrate_thresholds(arrays, dt, false_alarm_rate_per_hour=th[
                "false_alarm_per_hour"], window=min(th["window"], duration / 5),
                n_bootstrap=0)
        except ModelError as exc:  # e.g. a residual that is exactly constant (zero)
            return peak, peak, (f"no tail to fit ({exc}); the fault-free residual peaks "
                                "are used, never below the floor")
        return cal.thresholds, peak, cal.statement

    thr_fa, peak, statement = ctx.memo(key, calib)
    thr = np.maximum(np.asarray(thr_fa, float), max(th["floor"], 1e-300))
    facts = {"rule": "false_alarm_rate", "false_alarm_per_hour": th["false_alarm_per_hour"],
             "calibration_runs": th["calibration_runs"], "calibrate_on": th["calibrate_on"],
             "calibration_peak_residual": [float(x) for x in peak],
             "far_thresholds": [float(x) for x in thr_fa], "floor": th["floor"],
             "floor_active": [bool(x) for x in np.asarray(thr_fa) < th["floor"]],
             "statement": statement}
    return [float(x) for x in thr], facts


def _controller_stability(plant, lib) -> dict[str, bool]:
    out = {}
    p = plant
    K0 = next(iter(lib.values()))
    if K0.isdtime(strict=True) and not plant.isdtime(strict=True):
        p = discretize(plant, K0.dt)
    pu = build.select_io(p, [p.input_labels[i] for i in input_indices(p, "d")
                             + input_indices(p, "u")])
    for m, K in lib.items():
        out[m.name] = build.is_stable(build.closed_loop(pu, K))
    return out


def _frf_study(s: dict, plant, lib, out_dir, name: str) -> tuple[dict, list]:
    K0 = next(iter(lib.values()))
    p = plant
    if K0.isdtime(strict=True) and not plant.isdtime(strict=True):
        p = discretize(plant, K0.dt)
    pu = build.select_io(p, [p.input_labels[i] for i in input_indices(p, "d")
                             + input_indices(p, "u")])
    fmax = 1000.0
    if pu.isdtime(strict=True):
        fmax = min(fmax, 0.45 / pu.dt)
    f = np.linspace(1.0, fmax, 3000)
    H = build.frf_by_mode(pu, lib, f)
    lo, hi = s["disturbance"]["band_hz"]
    band = (f >= max(lo, 1.0)) & (f <= min(hi, fmax))
    rms = {k: float(np.sqrt(np.mean(np.abs(v[band]) ** 2))) for k, v in H.items()}
    fl = freq_grid(1.0, fmax, 2000)  # the figure: log-spaced, dense at low frequency
    paths = frf_modes_figure(fl, build.frf_by_mode(pu, lib, fl),
                             f"{name}: closed loop, disturbance -> sensor 1, per fault mode",
                             out_dir / "frf_modes", band_hz=(lo, hi),
                             natural_hz=natural_frequencies_of(plant))
    single = [k for k in rms if k not in ("none", "open loop") and "+" not in k]
    multi = [k for k in rms if "+" in k]
    order_ok = bool(single) and all(rms["none"] < rms[k] for k in single) and all(
        max(rms[k] for k in single) < rms[m] for m in multi) and all(
        rms[m] < rms["open loop"] for m in multi)
    metrics = {"frf_rms_d_y1": rms, "frf_order_ok": order_ok,
               "attenuation_db": {k: 20 * np.log10(rms["open loop"] / v)
                                  for k, v in rms.items() if k != "open loop"}}
    if "u1" in rms and "u2" in rms:
        metrics["u2_failure_worse_than_u1"] = bool(rms["u2"] > rms["u1"])
    metrics.update(_reconfiguration_gain(pu, lib, f[band]))
    return metrics, [(p_, "closed-loop frequency responses disturbance -> sensor 1 for every "
                          "fault mode and open loop (dissertation Figures 2-2 / 3-3 / 5-11)")
                     for p_ in paths]


def execute(sc, ctx: Context) -> StudyOutput:
    runs: list[RunData] = []
    study_metrics: dict[str, Any] = {}
    figures: list = []
    notes: list[str] = []
    steps = 5
    xf.check_run_names(sc)
    bar = ctx.bar(total=steps * len(sc.variants), desc=sc.name)
    try:
        for v in sc.variants:
            s = _design_view(v["settings"])
            bar.set_description(f"{sc.name} [{v['name']}]")
            ctx.stage("plant")
            plant, pinfo = build.simulated_plant(s, ctx)
            bar.update()
            ctx.stage("controllers")
            cmodel = build.design_models(s, ctx, "controller")
            lib, crec = build.controller_library(s, ctx, cmodel)
            bar.update()
            ctx.stage("residual generator")
            fmodel = build.design_models(s, ctx, "fdi")
            mon, finfo = build.residual_generator(s, ctx, fmodel, lib)
            bar.update()
            ctx.stage("calibration")
            noise_rms, thr, calib = calibrated_thresholds(s, plant, lib, mon, fmodel, ctx)
            sup = build.supervisor_of(s, thr, mon)  # with a bank's decode table
            faults = build.fault_events(s)
            bar.update()
            ctx.stage("simulation")
            res = _simulate(s, plant, loop_library(v["settings"], lib), mon, sup, faults,
                            seed=s["run"]["seed"], noise_rms=noise_rms)
            bar.update()
            mode = np.asarray(res.mode, np.int64)
            codes = sorted({m.code for m in all_modes(res.actuators)}
                           | {int(c) for c in np.unique(mode)})
            arrays = {
                "t": res.t, "mode": mode,
                "mode_codes": np.asarray(codes, np.int64),
                "mode_names": [str(res.mode_names[c]) for c in codes],
                "residual": res.residual, "residual_raw": res.residual_raw,
                "threshold": np.atleast_1d(res.threshold_on),
                "threshold_off": np.atleast_1d(res.threshold_off),
                "discrete": np.asarray(res.discrete).astype(bool),
                "fault_active": np.asarray(res.fault_active, bool),
                "fault_names": list(res.fault_names), "fault_bits": list(res.actuators),
                "y": res.y, "u_cmd": res.u_cmd, "u_applied": res.u_applied,
            }
            stab = _controller_stability(plant, lib)
            metrics: dict[str, Any] = {
                "simulator_bounded": bool(res.bounded),
                "max_spectral_radius": float(res.max_rho),
                "controllers_stable_on_plant": all(stab.values()),
                "thresholds": list(np.atleast_1d(res.threshold_on)),
            }
            if calib is not None:
                metrics["calibration_peak_residual"] = calib["calibration_peak_residual"]
                metrics["calibration_peak_max"] = max(calib["calibration_peak_residual"])
                metrics["threshold_floor_active"] = any(calib["floor_active"])
            if noise_rms is not None:
                metrics["sensor_noise_rms"] = list(np.atleast_1d(noise_rms))
            design = {"plant": pinfo, "controllers": crec, "controller_stable": stab,
                      "fdi": finfo, "monitor_states": _monitor_states(mon),
                      "thresholds": calib or {"rule": "fixed"}}
            runs.append(RunData(v["name"], arrays, metrics=metrics, design=design,
                                description=v["description"], settle=s["run"]["settle"],
                                bound=s["run"]["bound"],
                                title=f"{sc.name} [{v['name']}]"))
            if v is sc.primary:
                study_metrics.update(_model_facts(fmodel, finfo))
            if v is sc.primary:
                m, figs = _frf_study(s, plant, lib, ctx.out, sc.name)
                study_metrics.update(m)
                figures += figs
                figures.append(_automaton_figure(sup, res, ctx.out, sc.name, v["name"]))
                m, figs = xf.frf_sensor_figures(s, ctx, sc.settings["study"]["frf_sensors"])
                study_metrics.update(m)
                figures += figs
            figures += xf.draw_run_figures(sc.settings["study"], runs[-1], ctx.out)
    finally:
        bar.close()
    return StudyOutput(runs=runs, metrics=study_metrics, figures=figures, notes=notes)


def _design_view(settings: dict) -> dict:
    """The settings the designs and calibrations are keyed on: without ``[controller]
    reconfigure``, which changes only the simulated loop (:func:`loop_library`)."""
    c = settings["controller"]
    if "reconfigure" not in c:
        return settings
    s = dict(settings)
    s["controller"] = {k: v for k, v in c.items() if k != "reconfigure"}
    return s


def loop_library(settings: dict, lib: dict) -> dict:
    """The controller library the loop runs: ``lib``, or with ``[controller] reconfigure =
    false`` the nominal controller in every fault mode (:func:`_frozen`). The one place that
    reads the flag for studies, campaigns and deployments."""
    return lib if settings["controller"].get("reconfigure", True) else _frozen(lib)


def _frozen(lib: dict) -> dict:
    """``[controller] reconfigure = false``: every fault mode runs the nominal controller
    (the supervisor declares faults, the loop is not reconfigured: Chapter IV)."""
    K0 = lib[FaultMode()]
    return {m: K0 for m in lib}


def _automaton_figure(sup, res, out_dir, study: str, run: str) -> tuple:
    """``automaton.dot`` and ``automaton.svg`` of the run's supervisor, bound as the
    simulator bound it (:mod:`ftavc.supervisor.diagram`); returns the report figure."""
    from ..supervisor.diagram import write_automaton

    names = list(res.fault_names)
    bound = sup.bind(names, len(names))
    _, svg = write_automaton(bound, out_dir, dt=float(res.t[1] - res.t[0]),
                             title=f"{study} [{run}]: supervisor automaton")
    return (svg, f"hybrid automaton of run '{run}' generated from its supervisor: fault modes, "
                 "guards on the discrete residual vector d, resets (dissertation Figures 2-4 / "
                 "6-5); also automaton.dot")


def _band_rms_by_sensor(cl, f: np.ndarray) -> np.ndarray:
    """Band RMS of ``|H(f)|`` of the first disturbance input to every output of ``cl``
    (mean over the uniform grid ``f``: the RMS response to a flat-spectrum band-limited
    disturbance, up to one common factor)."""
    H = frequency_response(cl, f, inputs=[0])[:, :, 0]
    return np.sqrt(np.mean(np.abs(H) ** 2, axis=0))


def _reconfiguration_gain(pu, lib: dict, f: np.ndarray) -> dict:
    """What switching the controller buys, per fault mode, in dB (> 0: the reconfigured
    controller attenuates more): the band RMS of the closed loop with the nominal
    controller after the mode's actuators are lost (their commands go nowhere) over the
    band RMS with the mode's own controller. An unstable lost loop counts as ``inf`` dB.

    ``reconfiguration_gain_db`` takes the disturbance -> *all sensors* band RMS (root sum
    of squares over the sensors, the sensor term ``y^T W_s y`` of the Levine-Athans
    criterion, eq. 3-6, with the scalar ``W_s``); ``reconfiguration_gain_y1_db`` takes
    sensor 1 only (the frequency-response figure). The design trades the sensors against
    each other, so sensor 1 alone can get worse where the criterion improves (demo, u2
    failed: y1 -9.5 dB, all sensors +1.0 dB). Both are band figures on the simulated
    plant; the criterion with ``x0 = "disturbance"`` is the H2 norm for a *white*
    disturbance, which on strain-rate beams is mostly made above the band (demo: ~97 %),
    so even the all-sensor band gain can be < 0 where J is lower (demo, u1: -0.7 dB).
    """
    K0 = lib.get(FaultMode())
    if K0 is None or f.size == 0:
        return {}
    gains: dict[str, float] = {}
    gains_y1: dict[str, float] = {}
    iu = input_indices(pu, "u")
    for m, K in lib.items():
        if not m.failed:
            continue
        D = np.array(K0.D, float)
        C = np.array(K0.C, float).reshape(K0.noutputs, K0.nstates)
        for a in m.failed:
            if a < len(iu):
                D[a], C[a] = 0.0, 0.0
        import control

        lost = control.ss(K0.A, K0.B, C, D, K0.dt, inputs=list(K0.input_labels),
                          outputs=list(K0.output_labels))
        cl_lost = build.closed_loop(pu, lost)
        if not build.is_stable(cl_lost):
            gains[m.name] = gains_y1[m.name] = float("inf")
            continue
        r_lost, r_own = (_band_rms_by_sensor(cl, f)
                         for cl in (cl_lost, build.closed_loop(pu, K)))
        gains[m.name] = float(20 * np.log10(np.linalg.norm(r_lost) / np.linalg.norm(r_own)))
        gains_y1[m.name] = float(20 * np.log10(r_lost[0] / r_own[0]))
    if not gains:
        return {}
    return {"reconfiguration_gain_db": gains,
            "reconfiguration_gain_min_db": min(gains.values()),
            "reconfiguration_gain_y1_db": gains_y1,
            "reconfiguration_gain_y1_min_db": min(gains_y1.values())}


def _model_facts(model, finfo: dict) -> dict:
    iu = input_indices(model, "u")
    Du = np.asarray(model.D, float)[:, iu]
    out = {"model_states": int(model.nstates), "model_D_norm": float(np.linalg.norm(Du, 2)),
           "model_discrete": bool(model.isdtime(strict=True))}
    if finfo.get("method") == "beard_jones" and "filter_states" in finfo:
        out["filter_states"] = finfo["filter_states"]
        out["filter_augmented"] = bool(finfo["filter_states"] > model.nstates)
        for k in ("invariance_residual", "movable_max_real_part", "movable_spectral_radius"):
            if k in finfo:
                out[f"filter_{k}"] = finfo[k]
        if "fixed_eigenvalues" in finfo:
            out["filter_fixed_eigenvalues"] = finfo["fixed_eigenvalues"]
    return out


def _monitor_states(mon) -> int | dict:
    if isinstance(mon, dict):
        return {m.name: int(g.monitor.nstates) for m, g in mon.items()}
    return int(mon.monitor.nstates)
