"""The deployable loop of an ``ftc`` scenario: runtime, true plant, thresholds, faults.

:func:`build_deployment` turns a scenario (shipped name or TOML path) into the objects a
real-time target needs: the per-sample :class:`ftavc.runtime.FaultTolerantRuntime`
(controller library, residual generator, supervisor with the study's calibrated
thresholds) and the true plant sampled at the control rate (exact ZOH), for the C
exporter (:mod:`ftavc.export`) and the hardware-in-the-loop harness.

It follows the study's own design path (:mod:`ftavc.studies.build`,
:func:`ftavc.studies.ftc.calibrated_thresholds`): the deployed loop is the study's loop. A
scenario whose loop is continuous in time (no ``[controller] sample_rate_hz``, a
modal plant: the demo, ``m2-high-order``) is deployed as its **sampled-data version**:
``sample_rate_hz = 1 / [run] dt``, the controllers and the filter designed on the ZOH
design model, continuous detection eigenvalues ``lambda`` mapped to ``exp(lambda dt)``,
and the thresholds calibrated on that sampled-data loop
(``Deployment.sampled_from_continuous`` says so). Scenarios without such a loop (not
``ftc``, a parity observer library, a library that does not stabilise the sampled true
plant) are refused with a :class:`~ftavc.exceptions.ScenarioError` saying why.
"""

from __future__ import annotations

import copy
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import control
import numpy as np

from ..exceptions import ScenarioError

__all__ = ["Deployment", "build_deployment"]


@dataclass
class Deployment:
    """The deployable loop of one scenario run (see :func:`build_deployment`).

    Attributes
    ----------
    runtime : FaultTolerantRuntime
        Filter + supervisor + controller library, one ``step(y, d)`` per sample.
    plant : control.StateSpace
        True plant, discrete at ``dt`` (exact ZOH), labelled (inputs ``d*``, ``u*``;
        outputs ``y*``).
    dt : float
        Control period [s].
    settings : dict
        Scenario settings of the deployed run (with the sampled-data changes applied).
    thresholds : list of float
        Detection thresholds of the supervisor (calibrated as in the study).
    fault_events : list
        The scenario's fault events (:mod:`ftavc.simulation.faults`).
    seed, name : int, str
    """

    runtime: Any
    plant: control.StateSpace
    dt: float
    settings: dict
    thresholds: list
    fault_events: list
    seed: int
    name: str
    library: dict = field(default_factory=dict)
    monitor: Any = None
    supervisor: Any = None
    guard: Any = None
    noise_rms: Any = None
    sampled_from_continuous: bool = False
    notes: list = field(default_factory=list)

    def new_runtime(self):
        """A fresh runtime of the same loop (same library, monitor, supervisor, guard)."""
        from ..runtime import FaultTolerantRuntime

        return FaultTolerantRuntime(self.library, self.monitor, self.supervisor, dt=self.dt,
                                    guard=self.guard)


def _sampled_settings(s: dict, name: str) -> tuple[dict, bool, list[str]]:
    """Settings of the sampled-data loop; ``(settings, converted, notes)``."""
    from .ftc import _sampled

    s = copy.deepcopy(s)
    if _sampled(s):
        return s, False, []
    dt = float(s["run"]["dt"])
    if not (np.isfinite(dt) and dt > 0):
        raise ScenarioError(f"{name}: the loop is continuous in time and [run] dt = {dt!r} "
                            "gives no control rate to deploy it at")
    s["controller"]["sample_rate_hz"] = 1.0 / dt
    ev = s["fdi"].get("eigenvalues") or []
    if ev:
        ev = np.asarray(ev, float)
        if np.any(ev >= 0):
            raise ScenarioError(f"{name}: continuous detection eigenvalues {list(ev)} are not "
                                "all negative; cannot map them to z = exp(lambda dt)")
        s["fdi"]["eigenvalues"] = [float(z) for z in np.exp(ev * dt)]
    note = (f"{name}'s loop is continuous in time; deployed as its sampled-data version at "
            f"{1 / dt:g} Hz (controllers and filter designed on the ZOH model, detection "
            "eigenvalues exp(lambda dt), thresholds calibrated on the sampled loop)")
    return s, True, [note]


def _check_deployable(sc, s: dict) -> None:
    name = sc.name
    if sc.kind != "ftc":
        raise ScenarioError(f"{name}: a {sc.kind!r} study has no fault-tolerant loop to "
                            "deploy (only 'ftc' studies do)")
    if s["fdi"]["method"] == "parity":
        raise ScenarioError(f"{name}: [fdi] method = 'parity' is an observer library (one "
                            "residual generator per fault mode); the runtime deploys one "
                            "Beard-Jones filter or bank: use method = 'beard_jones'")


def _check_stable(name: str, pd: control.StateSpace, lib: dict, converted: bool) -> None:
    """Raise :class:`ScenarioError` unless every library controller stabilises the true
    plant sampled at the control rate (before the calibration runs would overflow)."""
    from ..models import input_indices
    from . import build

    pu = build.select_io(pd, [pd.input_labels[i] for i in input_indices(pd, "d")
                              + input_indices(pd, "u")])
    bad = {}
    for m, K in lib.items():
        cl = build.closed_loop(pu, K)
        rho = float(np.max(np.abs(np.linalg.eigvals(np.asarray(cl.A, float)))))
        if not rho < 1.0:
            bad[m.name] = rho
    if bad:
        why = (" (the continuous study's loop, sampled: the design model misses the plant's "
               "high modes that alias at this rate; add [controller] antialiasing_hz / "
               "design_modes, or a dynamic controller)" if converted else "")
        raise ScenarioError(
            f"{name}: at {1 / float(pd.dt):g} Hz the controller(s) of mode(s) "
            f"{', '.join(bad)} do not stabilise the true plant (closed-loop max |z| = "
            f"{max(bad.values()):.3g}){why}: nothing deployable")


def build_deployment(scenario: str | Path, *, seed: int = 0,
                     quick: bool = False) -> Deployment:
    """Design the deployable loop of ``scenario`` exactly as its study does.

    Parameters
    ----------
    scenario : str or Path
        Shipped study name (``"demo"``) or a scenario TOML file (``kind = "ftc"``).
    seed : int
        Run seed (``[run] seed``): calibration seeds are derived from it as in the study.
    quick : bool
        The ``--quick`` form of the scenario (shorter calibration runs, fault times
        scaled).

    Returns
    -------
    Deployment

    Raises
    ------
    ScenarioError
        Unknown scenario, a non-``ftc`` study, or a loop the runtime cannot run.
    """
    from ..models import discretize
    from ..runtime import FaultTolerantRuntime
    from ..supervisor.guard import Guard
    from . import build
    from .ftc import calibrated_thresholds, loop_library
    from .runner import Context, get_scenario

    sc = get_scenario(scenario)
    sc = sc.with_seed(int(seed))
    if quick:
        sc = sc.quick()
    _check_deployable(sc, sc.primary["settings"])
    s, converted, notes = _sampled_settings(sc.primary["settings"], sc.name)
    ctx = Context(Path(tempfile.gettempdir()) / "ftavc-deploy", progress=False)
    plant, _ = build.simulated_plant(s, ctx)
    lib, _ = build.controller_library(s, ctx, build.design_models(s, ctx, "controller"))
    fmodel = build.design_models(s, ctx, "fdi")
    mon, _ = build.residual_generator(s, ctx, fmodel, lib)
    dt = float(mon.monitor.dt)
    if plant.isdtime(strict=True):
        if abs(float(plant.dt) - dt) > 1e-12 * dt:
            raise ScenarioError(f"{sc.name}: the plant is sampled at {plant.dt} s, the loop "
                                f"at {dt} s")
        pd = plant
    else:
        pd = discretize(plant, dt)
    _check_stable(sc.name, pd, lib, converted)
    noise_rms, thr, _ = calibrated_thresholds(s, plant, lib, mon, fmodel, ctx)
    sup = build.supervisor_of(s, thr)
    guard = Guard()
    lib = loop_library(s, lib)  # [controller] reconfigure = false: nominal in every mode
    rt = FaultTolerantRuntime(lib, mon, sup, dt=dt, guard=guard)
    return Deployment(runtime=rt, plant=pd, dt=dt, settings=s,
                      thresholds=[float(x) for x in np.atleast_1d(thr)],
                      fault_events=build.fault_events(s), seed=int(s["run"]["seed"]),
                      name=sc.name, library=lib, monitor=mon, supervisor=sup, guard=guard,
                      noise_rms=noise_rms, sampled_from_continuous=converted, notes=notes)


def record_of(dep: Deployment, steps: int | None = None, *, max_steps: int = 10_000,
              glitches: bool = True) -> dict:
    """Closed-loop record of the deployed runtime against its true plant
    (:func:`ftavc.export.closed_loop_record`) for the self-test vectors: the scenario's
    disturbance, sensor noise and faults, plus guard events. Longer than ``max_steps``
    samples, the run is shortened and the fault times scaled alike."""
    import dataclasses

    from ..export import closed_loop_record

    s = dep.settings
    n_full = int(round(s["run"]["duration"] / dep.dt))
    n = int(steps) if steps else min(n_full, max_steps)
    scale = n / max(n_full, 1)
    faults = dep.fault_events
    if scale != 1.0:
        faults = [dataclasses.replace(e, start=e.start * scale,
                                      stop=None if e.stop is None else e.stop * scale)
                  for e in faults]
    dist = s["disturbance"]
    rms = 0.0 if dist.get("kind") == "none" else float(dist["rms"])
    return closed_loop_record(dep.runtime, dep.plant, n, faults=faults, seed=dep.seed,
                              disturbance_rms=rms, band_hz=dist["band_hz"],
                              noise_rms=dep.noise_rms, glitches=glitches)


def export_deployment(dep: Deployment, out: str | Path, *, precision: str = "double",
                      steps: int | None = None, check: bool = False):
    """Write the C library of ``dep`` into the existing directory ``out``
    (:func:`ftavc.export.generate`, with the self-test record of :func:`record_of`).

    With ``check`` the library is compiled in a temporary directory and replayed on the
    record against the Python runtime. Returns ``(ExportInfo, check facts or None)``.
    """
    from ..export import CRuntime, compile_shared, generate, replay

    rec = record_of(dep, steps)
    meta = {"notes": dep.notes, "thresholds": dep.thresholds,
            "sampled_from_continuous": dep.sampled_from_continuous,
            "record": {"steps": int(rec["y"].shape[0]), "switches": int(rec["switched"].sum()),
                       "mode_codes": sorted({int(m) for m in rec["mode"]})}}
    info = generate(dep.runtime, out, precision=precision, name=f"ftavc_{dep.name}"
                    .replace("-", "_"), scenario=dep.name, seed=dep.seed, vectors=rec,
                    meta=meta)
    facts = None
    if check:
        with tempfile.TemporaryDirectory(prefix="ftavc-check-") as tmp:
            c = CRuntime(compile_shared(out, Path(tmp) / "libftavc_loop.so"))
            got = replay(c, rec["y"], rec["d"])
            del c
        facts = {"steps": int(rec["y"].shape[0]),
                 "modes_equal": bool(np.array_equal(got["mode"], rec["mode"]))}
        for k in ("u", "residual"):
            scale = max(float(np.max(np.abs(rec[k]))), 1e-300)
            facts[k] = float(np.max(np.abs(got[k] - rec[k]))) / scale
    return info, facts
