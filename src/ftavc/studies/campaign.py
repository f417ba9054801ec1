"""Campaigns of an ftc scenario: many seeded runs, frozen thresholds, in parallel.

``run_campaign`` (``ftavc campaign``):

1. **Design once** (:func:`design`): plant, controller library, residual generator and
   sensor-noise level of the scenario's variant, exactly as the ``ftc`` study kind
   builds them. The design travels to the workers pickled once; each worker keeps one
   :class:`~ftavc.simulation.Simulator` per threshold set, so configurations (and the
   disturbance filter) are built once per worker, not per run.
2. **Calibrate**: ``calibration_runs`` fault-free runs (supervisor thresholds at
   ``1e30``: it never declares); each worker returns a
   :class:`~ftavc.evaluation.ResidualSummary` (block maxima and up-crossings after
   ``[run] settle``), and :func:`~ftavc.evaluation.calibrate_thresholds` gives the
   thresholds for the false-alarm target. They are then frozen.
3. **Faulty runs**: ``runs`` runs with the frozen thresholds, each evaluated in the
   worker (:func:`ftavc.evaluation.campaign.evaluate_faulty_run`) into one small row.

Seeds: run ``i`` of stream ``p`` (``"campaign"`` for faulty runs,
``"campaign-calibration"`` for calibration runs) simulates with
``derive_seed(S, p, i)`` (:func:`ftavc.studies.runner.derive_seed`: ``SeedSequence(S,
spawn_key=(tag(p), i))``) and draws its random fault times / magnitudes / actuator
from ``default_rng(derive_seed(S, p + "-draws", i))``. A run depends only on ``S``, the
stream and ``i`` -- never on the worker, the order or the number of workers -- so any
run can be replayed alone (:func:`replay`), and results are bit-identical for any
``--jobs`` or ``--scheduler``.

Executors: in-process (``jobs = 1``), a local process pool (``jobs > 1``; a worker that
dies is replaced and its unfinished runs are resubmitted), or a ``dask.distributed``
cluster (``scheduler``; tasks are retried on other workers when one dies).
"""

from __future__ import annotations

import copy
import hashlib
import os
import pickle
import threading
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import CancelledError
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import ScenarioError
from .schema import Scenario

__all__ = ["CampaignDesign", "CampaignSpec", "design", "execute_tasks", "replay",
           "run_task", "spec_of"]

FAULTY, CALIBRATION = "campaign", "campaign-calibration"
CHUNK = 8  # runs per task


@dataclass
class CampaignSpec:
    """Everything that defines a campaign's runs (hashable for ``--resume``)."""

    scenario: Scenario
    variant: str
    seed: int
    runs: int
    calibration_runs: int
    target_per_hour: float
    window: float
    duration: float
    calibration_duration: float
    onset_shift: list[float] = field(default_factory=list)
    magnitude: list[float] = field(default_factory=list)
    actuators: list[int] = field(default_factory=list)
    scales: list[float] = field(default_factory=list)
    checks: list[dict] = field(default_factory=list)
    text: str = ""

    @property
    def settings(self) -> dict:
        for v in self.scenario.variants:
            if v["name"] == self.variant:
                return v["settings"]
        raise ScenarioError(f"unknown variant {self.variant!r}")

    def digest(self) -> str:
        """Identity of the runs (not of ``runs``: more runs extend a campaign)."""
        key = repr((self.scenario.text, self.variant, self.seed, self.calibration_runs,
                    self.target_per_hour, self.window, self.duration,
                    self.calibration_duration, self.onset_shift, self.magnitude,
                    self.actuators, self.scales))
        return hashlib.sha256(key.encode()).hexdigest()[:16]


def spec_of(sc: Scenario, runs: int | None = None, seed: int | None = None,
            calibration_runs: int | None = None, variant: str | None = None) -> CampaignSpec:
    """The campaign of scenario ``sc`` (``[campaign]``, defaults from ``[thresholds]``;
    ``variant`` overrides ``[campaign] variant``)."""
    if sc.kind != "ftc":
        raise ScenarioError(f"ftavc campaign needs an ftc scenario; {sc.name!r} is "
                            f"kind {sc.kind!r}")
    c = sc.settings["campaign"]
    names = [v["name"] for v in sc.variants]
    variant = variant or c["variant"] or sc.primary["name"]
    if variant not in names:
        raise ScenarioError(f"campaign variant {variant!r} is not a variant of {sc.name!r}: "
                            f"{', '.join(names)}")
    s = next(v["settings"] for v in sc.variants if v["name"] == variant)
    th = s.get("thresholds", {})
    for key, v in (("onset_shift", c["onset_shift"]), ("magnitude", c["magnitude"]),
                   ("scales", c["scales"])):
        if v and (len(v) != 2 or not v[0] <= v[1]):
            raise ScenarioError(f"[campaign] {key} = {v}: must be [lo, hi] with lo <= hi")
    if c["scales"][0] <= 0:
        raise ScenarioError(f"[campaign] scales = {c['scales']}: must be > 0")
    nact = len(s["plant"]["pairs"]) or {"m1": 3, "m4": 3, "sysid6": 6}.get(
        s["plant"]["preset"], 3)
    for a in c["actuators"]:
        if not 1 <= a <= nact:
            raise ScenarioError(f"[campaign] actuators: {a} is not 1..{nact}")
    if c["actuators"] and not s["faults"]["events"]:
        raise ScenarioError("[campaign] actuators needs a [faults] event to copy")
    duration = c["duration"] or s["run"]["duration"]
    target = c["false_alarm_per_hour"] or th.get("false_alarm_per_hour", 1.0)
    window = c["window"] or th.get("window", 0.1)
    cal_dur = th.get("calibration_duration", 0.0) or duration
    return CampaignSpec(
        scenario=sc, variant=variant, seed=int(s["run"]["seed"] if seed is None else seed),
        runs=int(runs if runs is not None else c["runs"]),
        calibration_runs=int(calibration_runs or c["calibration_runs"]),
        target_per_hour=float(target),
        window=float(min(window, cal_dur / 5)), duration=float(duration),
        calibration_duration=float(cal_dur), onset_shift=list(c["onset_shift"]),
        magnitude=list(c["magnitude"]), actuators=list(c["actuators"]),
        scales=[float(x) for x in np.geomspace(c["scales"][0], c["scales"][1],
                                               c["n_scales"])],
        checks=list(c["checks"]), text=c["text"])


# ---------------------------------------------------------------------- the design
def _rebuild_statespace(state: dict):
    import control

    obj = control.StateSpace.__new__(control.StateSpace)
    obj.__dict__.update(state)
    obj.updfcn = lambda t, x, u, params: obj.A @ np.atleast_1d(x) + obj.B @ np.atleast_1d(u)
    obj.outfcn = lambda t, x, u, params: obj.C @ np.atleast_1d(x) + obj.D @ np.atleast_1d(u)
    return obj


def _reduce_statespace(sys):
    """Pickle a python-control StateSpace by its attributes (its update/output functions
    are lambdas, which pickle refuses; they are rebuilt the way StateSpace builds them)."""
    return _rebuild_statespace, ({k: v for k, v in sys.__dict__.items()
                                  if k not in ("updfcn", "outfcn")},)


def _pickle_design(d: CampaignDesign) -> bytes:
    import copyreg
    import io

    import control

    buf = io.BytesIO()
    p = pickle.Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL)
    p.dispatch_table = copyreg.dispatch_table.copy()
    p.dispatch_table[control.StateSpace] = _reduce_statespace
    p.dump(d)
    return buf.getvalue()


@dataclass
class CampaignDesign:
    """What every run of a campaign shares (designed once, pickled to the workers)."""

    spec: CampaignSpec
    plant: Any
    lib: Any
    mon: Any
    noise_rms: Any
    cal_plant: Any
    cal_mon: Any
    fault_names: list[str]
    info: dict = field(default_factory=dict)


def design(spec: CampaignSpec, progress: Callable[[str], None] | None = None
           ) -> CampaignDesign:
    """Plant, library, residual generator and noise level, as the ``ftc`` kind builds them."""
    import tempfile
    from pathlib import Path

    from . import build, ftc
    from .runner import Context

    s = spec.settings
    say = progress or (lambda _text: None)
    ctx = Context(Path(tempfile.gettempdir()), progress=False)
    say("plant")
    plant, pinfo = build.simulated_plant(s, ctx)
    say("controllers")
    lib, _ = build.controller_library(s, ctx, build.design_models(s, ctx, "controller"))
    say("residual generator")
    fmodel = build.design_models(s, ctx, "fdi")
    mon, finfo = build.residual_generator(s, ctx, fmodel, lib)
    noise_rms = ftc._noise_rms(s, plant, lib, mon, ctx)
    lib = ftc.loop_library(s, lib)
    cal_plant, cal_mon = plant, mon
    if s.get("thresholds", {}).get("calibrate_on") == "design_model":
        cal_plant = fmodel
        cal_mon, _ = build.residual_generator(s, ctx, fmodel, lib)
    names = [f"u{a}" for a in s["controller"]["monitored"]]
    return CampaignDesign(spec, plant, lib, mon, noise_rms, cal_plant, cal_mon, names,
                          {"fdi": finfo.get("method") if isinstance(finfo, dict) else None})


# ---------------------------------------------------------------------- one run
_SIMS: dict[tuple, Any] = {}
_DESIGNS: dict[str, CampaignDesign] = {}


def _simulator(d: CampaignDesign, thresholds: tuple | None):
    """The worker's simulator for a threshold set (built once, configurations cached)."""
    key = (d.spec.digest(), thresholds, threading.get_ident())  # one per worker thread
    sim = _SIMS.get(key)
    if sim is None:
        from ..simulation import Simulator
        from . import build, ftc

        s = d.spec.settings
        if thresholds is None:
            sup = build.supervisor_of(s, 1e30)
            plant, mon = d.cal_plant, d.cal_mon
        else:
            sup = build.supervisor_of(s, list(thresholds))
            plant, mon = d.plant, d.mon
        dt = None if ftc._sampled(s) else s["run"]["dt"]
        sim = Simulator(plant, d.lib, mon, sup, dt=dt)
        if len(_SIMS) > 16:
            _SIMS.clear()
        _SIMS[key] = sim
    return sim


def _signals(s: dict, noise_rms):
    from ..simulation import Disturbance, SensorNoise

    dd = s["disturbance"]
    dist = None if dd["kind"] == "none" or dd["rms"] == 0 else Disturbance(
        rms=dd["rms"], band=tuple(dd["band_hz"]))
    noise = None
    if noise_rms is not None and np.any(np.asarray(noise_rms) > 0):
        noise = SensorNoise(rms=noise_rms)
    return dist, noise


def draw_events(spec: CampaignSpec, index: int) -> list[dict]:
    """The fault events of faulty run ``index`` (``[faults]`` with the random draws)."""
    from .runner import derive_seed

    s = spec.settings
    rng = np.random.default_rng(derive_seed(spec.seed, FAULTY + "-draws", index))
    events = copy.deepcopy(s["faults"]["events"])
    if spec.actuators:
        events = events[:1]
        events[0]["actuator"] = int(spec.actuators[int(rng.integers(len(spec.actuators)))])
    if spec.onset_shift:
        shift = float(rng.uniform(*spec.onset_shift))
        for e in events:
            e["onset"] = float(min(max(e["onset"] + shift, 0.0), 0.999 * spec.duration))
            if np.isfinite(e["clear"]):
                e["clear"] = float(max(e["clear"] + shift, e["onset"] + 1e-9))
    if spec.magnitude:
        for e in events:
            e["magnitude"] = float(rng.uniform(*spec.magnitude))
    return events


def run_task(d: CampaignDesign, stream: str, index: int,
             thresholds: Sequence[float] | None = None) -> tuple[int, Any, dict]:
    """Simulate run ``index`` of ``stream`` and reduce it to its row (faulty) or its
    :class:`~ftavc.evaluation.ResidualSummary` (calibration); with the wall times of
    the simulation and of the evaluation (CPU seconds of the calling thread; kept out of
    the row)."""
    import time

    from ..evaluation import ResidualSummary
    from ..evaluation.campaign import evaluate_faulty_run
    from ..modes import all_modes
    from . import build
    from .runner import derive_seed

    _maybe_die()
    spec = d.spec
    s = spec.settings
    dist, noise = _signals(s, d.noise_rms)
    seed = derive_seed(spec.seed, stream, index)
    settle = s["run"]["settle"]
    t0 = time.thread_time()
    if stream == CALIBRATION:
        sim = _simulator(d, None)
        t1 = time.thread_time()
        res = sim.run(spec.calibration_duration, [], disturbance=dist, sensor_noise=noise,
                      seed=seed)
        t2 = time.thread_time()
        keep = res.t >= settle
        summ = ResidualSummary.from_residuals(np.asarray(res.residual)[keep],
                                              float(res.t[1] - res.t[0]), spec.window)
        return index, summ, {"setup_s": t1 - t0, "sim_s": t2 - t1,
                             "eval_s": time.thread_time() - t2, "steps": int(res.t.size)}
    events = draw_events(spec, index)
    sim = _simulator(d, tuple(float(x) for x in thresholds))
    t1 = time.thread_time()
    res = sim.run(spec.duration, build.fault_events({"faults": {"events": events}}),
                  disturbance=dist, sensor_noise=noise, seed=seed)
    t2 = time.thread_time()
    mode = np.asarray(res.mode, np.int64)
    present = mode[np.r_[0, np.flatnonzero(mode[1:] != mode[:-1]) + 1]]
    codes = sorted({m.code for m in all_modes(res.actuators)} | {int(c) for c in present})
    arrays = {"t": res.t, "mode": mode, "mode_codes": codes,
              "mode_names": [str(res.mode_names[c]) for c in codes],
              "fault_active": np.asarray(res.fault_active, bool),
              "fault_names": list(res.fault_names), "fault_bits": list(res.actuators),
              "residual": res.residual, "threshold": np.atleast_1d(res.threshold_on),
              "bounded": bool(res.bounded)}
    row = evaluate_faulty_run(arrays, spec.scales, settle=settle,
                              min_duration=s["supervisor"]["debounce"])
    row["seed"] = int(seed)
    row["index"] = int(index)
    row["events"] = [{"fault": f"u{e['actuator']}", "kind": e["kind"], "onset": e["onset"],
                      "magnitude": e["magnitude"]} for e in events]
    return index, row, {"setup_s": t1 - t0, "sim_s": t2 - t1,
                        "eval_s": time.thread_time() - t2, "steps": int(res.t.size)}


def replay(spec: CampaignSpec, index: int, thresholds: Sequence[float]):
    """Re-simulate faulty run ``index`` alone: its :class:`SimulationResult`."""
    from . import build
    from .runner import derive_seed

    d = design(spec)
    dist, noise = _signals(spec.settings, d.noise_rms)
    sim = _simulator(d, tuple(float(x) for x in thresholds))
    return sim.run(spec.duration, build.fault_events({"faults": {"events": draw_events(
        spec, index)}}), disturbance=dist, sensor_noise=noise,
        seed=derive_seed(spec.seed, FAULTY, index))


def _maybe_die() -> None:
    """Test hook: ``FTAVC_TEST_KILL_WORKER_ONCE=<file>`` kills the first worker process
    that finds ``<file>`` absent (it creates it), to test lost-run resubmission."""
    path = os.environ.get("FTAVC_TEST_KILL_WORKER_ONCE")
    if path and os.getpid() != int(os.environ.get("FTAVC_TEST_PARENT_PID", "-1")):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return
        os.close(fd)
        os._exit(17)


def _run_chunk(blob: bytes, key: str, stream: str, indices: Sequence[int],
               thresholds) -> list[tuple[int, Any, dict]]:
    d = _DESIGNS.get(key)
    if d is None:
        _DESIGNS.clear()
        d = _DESIGNS[key] = pickle.loads(blob)
    from ..simulation._blas import single_thread_blas

    with single_thread_blas():
        return [run_task(d, stream, i, thresholds) for i in indices]


# ---------------------------------------------------------------------- executors
def _chunks(indices: Sequence[int], size: int) -> list[list[int]]:
    return [list(indices[i:i + size]) for i in range(0, len(indices), size)]


def execute_tasks(d: CampaignDesign, stream: str, indices: Sequence[int], thresholds,
                  *, jobs: int = 1, scheduler: str | None = None,
                  on_result: Callable[[int, Any, dict], None] | None = None,
                  chunk: int = CHUNK) -> dict[int, Any]:
    """Run ``indices`` of ``stream``; ``on_result(index, result, timing)`` as each
    finishes (in completion order; the returned mapping is keyed by index)."""
    out: dict[int, Any] = {}

    def take(items: Iterable[tuple[int, Any, dict]]) -> None:
        for i, r, tm in items:
            if i in out:  # a resubmitted chunk may come back twice
                continue
            out[i] = r
            if on_result is not None:
                on_result(i, r, tm)

    if not indices:
        return out
    blob = _pickle_design(d)
    key = hashlib.sha256(blob).hexdigest()
    thr = None if thresholds is None else [float(x) for x in thresholds]
    if scheduler:
        _run_dask(blob, key, stream, indices, thr, scheduler, take, chunk)
    elif jobs <= 1:
        _DESIGNS.clear()
        _DESIGNS[key] = d
        for c in _chunks(indices, 1):
            take(_run_chunk(blob, key, stream, c, thr))
    else:
        _run_pool(blob, key, stream, indices, thr, jobs, take, chunk)
    return out


def _pool(jobs: int):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    method = os.environ.get("FTAVC_MP_START") or (
        "fork" if "fork" in mp.get_all_start_methods() else "spawn")
    from ..simulation._alloc import keep_freed_memory

    # workers are processes we own: keep freed run records in the heap (no page faults
    # per run; ftavc.simulation._alloc)
    return ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context(method),
                               initializer=keep_freed_memory)


def _run_pool(blob, key, stream, indices, thr, jobs, take, chunk) -> None:
    """Local process pool; a dead worker breaks the pool: rebuild it and resubmit the
    chunks that had not come back (at most 3 times)."""
    from concurrent.futures import as_completed
    from concurrent.futures.process import BrokenProcessPool

    pending = _chunks(indices, max(1, min(chunk, -(-len(indices) // (2 * jobs)))))
    for _attempt in range(4):
        lost: list[list[int]] = []
        with _pool(jobs) as ex:
            futs = {ex.submit(_run_chunk, blob, key, stream, c, thr): c for c in pending}
            for f in as_completed(futs):
                try:
                    take(f.result())
                except BrokenProcessPool:
                    lost.append(futs[f])
        if not lost:
            return
        pending = lost
    raise RuntimeError(f"campaign workers kept dying; {sum(map(len, pending))} runs lost")


def _run_dask(blob, key, stream, indices, thr, scheduler, take, chunk) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:  # pragma: no cover - optional extra
        raise ScenarioError("--scheduler needs dask.distributed: pip install "
                            "'ftavc[distributed]'") from None
    client = scheduler if hasattr(scheduler, "submit") else None
    own = client is None
    if own:
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise ScenarioError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    try:
        nw = max(1, len(client.scheduler_info().get("workers", {})))
        size = max(1, min(chunk, -(-len(indices) // (2 * nw))))
        pending = _chunks(indices, size)
        for _attempt in range(4):
            # hash=False: a fresh key per phase and attempt. With the default content hash,
            # the calibration and faulty phases scatter the same blob under the same key, and
            # the release of one phase's future can race with the next scatter ("lost
            # dependencies"). A chunk cancelled for any reason (lost worker or data) is
            # resubmitted: it is deterministic in its seeds, so the result is the same.
            blob_f = client.scatter(blob, broadcast=True, hash=False)
            futs = {client.submit(_run_chunk, blob_f, key, stream, c, thr, pure=False,
                                  retries=3): i for i, c in enumerate(pending)}
            lost: list[list[int]] = []
            for f in as_completed(list(futs)):
                try:
                    take(f.result())
                except CancelledError:
                    lost.append(pending[futs[f]])
            if not lost:
                return
            pending = lost
        raise RuntimeError(f"dask kept cancelling campaign chunks; {sum(map(len, pending))} "
                           "runs lost")
    finally:
        if own:
            client.close()
