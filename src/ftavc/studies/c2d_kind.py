"""Study kind ``c2d``: a continuous Beard-Jones filter converted to discrete time versus
the filter designed directly in discrete time (Chapter IV's claim; study
``m3-c2d-vs-direct``).

Chapter IV: "Conversion of continuous BJ filter for high order systems (from manuscript
2) to discrete-time creates unstable poles. Therefore, it is necessary to design BJ
filter in discrete-time." Both filters run at the control rate ``T = 1 / rate`` on the
sampled plant:

* **direct**: :func:`ftavc.fdi.design_beard_jones` on the exact ZOH model (eq. 4-10..4-13);
* **c2d**: the same design on the continuous model (eq. 3-17..3-20), its filter converted
  by ``zoh`` / ``tustin`` (:func:`control.c2d`) and by forward Euler
  (``I + T A_F, T B_F``).

Measured (frequency responses on the ZOH plant, ``f`` in the disturbance band):
``spectral_radius`` of each filter; ``nominal_leakage``: the largest gain from the
fault-free plant inputs ``(d, u)`` to the residual (0 for an exact detection filter: the
filter error does not see the plant state), relative to the largest ``d -> y`` gain;
``cross_ratio``: the largest ``|fault j -> residual i| / |fault i -> residual i|``
(0 for exact isolation). The runs simulate the closed loop with each filter (the ftc
pipeline: controller library, calibrated thresholds, supervisor).
"""

from __future__ import annotations

import copy
from typing import Any

import control
import numpy as np

from ..exceptions import ScenarioError
from ..models.signals import discretize, input_indices
from . import build
from .runner import Context, RunData, StudyOutput

__all__ = ["convert_filter", "detection_coupling", "execute"]

CONVERSIONS = ("zoh", "tustin", "euler")


def convert_filter(mon: control.StateSpace, dt: float, method: str) -> control.StateSpace:
    """Continuous filter ``mon`` at sample time ``dt`` by ``zoh``, ``tustin`` or ``euler``."""
    if method == "euler":
        A = np.eye(mon.nstates) + dt * np.asarray(mon.A, float)
        out = control.ss(A, dt * np.asarray(mon.B, float), mon.C, mon.D, dt)
    else:
        out = control.c2d(mon, dt, method=method)
    return control.ss(out.A, out.B, out.C, out.D, dt, inputs=list(mon.input_labels),
                      outputs=list(mon.output_labels))


def _fr(sys: control.StateSpace, f: np.ndarray, dt: float) -> np.ndarray:
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    eye = np.eye(A.shape[0])
    return np.stack([C @ np.linalg.solve(np.exp(2j * np.pi * x * dt) * eye - A, B) + D
                     for x in f])


def detection_coupling(plant_d: control.StateSpace, mon: control.StateSpace,
                       faults: list[int], f: np.ndarray) -> dict[str, float]:
    """``spectral_radius``, ``nominal_leakage``, ``cross_ratio`` (module docstring) of the
    discrete filter ``mon`` (inputs labelled like the plant's ``d, u`` and ``y``) on the
    discrete plant ``plant_d``; ``faults``: 0-based monitored actuators (residual order)."""
    dt = float(plant_d.dt)
    pin, pout = list(plant_d.input_labels), list(plant_d.output_labels)
    min_ = list(mon.input_labels)
    known = [i for i, lab in enumerate(min_) if lab in pin]
    ysel = [min_.index(lab) for lab in pout]
    Hp, Hm = _fr(plant_d, f, dt), _fr(mon, f, dt)
    Hy = Hm[:, :, ysel]
    cols = [pin.index(min_[i]) for i in known]
    nominal = Hm[:, :, known] + Hy @ Hp[:, :, cols]
    iu = input_indices(plant_d, "u")
    fault = Hy @ Hp[:, :, [iu[a] for a in faults]]
    k = len(faults)
    diag = np.abs(fault[:, range(k), range(k)])
    off = np.abs(fault) * (1 - np.eye(k))[None]
    idist = input_indices(plant_d, "d")
    ref = float(np.max(np.abs(Hp[:, :, idist])))
    rho = float(np.max(np.abs(np.linalg.eigvals(np.asarray(mon.A, float))))) if (
        mon.nstates) else 0.0
    return {"spectral_radius": rho,
            "nominal_leakage": float(np.max(np.abs(nominal)) / ref),
            "cross_ratio": float(np.max(off / np.maximum(diag[:, :, None], 1e-300)))}


def _arrays(res) -> dict[str, Any]:
    from ..modes import all_modes

    mode = np.asarray(res.mode, np.int64)
    codes = sorted({m.code for m in all_modes(res.actuators)} | {int(c) for c in np.unique(mode)})
    return {"t": res.t, "mode": mode, "mode_codes": np.asarray(codes, np.int64),
            "mode_names": [str(res.mode_names[c]) for c in codes],
            "residual": res.residual, "threshold": np.atleast_1d(res.threshold_on),
            "threshold_off": np.atleast_1d(res.threshold_off),
            "discrete": np.asarray(res.discrete).astype(bool),
            "fault_active": np.asarray(res.fault_active, bool),
            "fault_names": list(res.fault_names), "fault_bits": list(res.actuators),
            "y": res.y}


def _run(name: str, s: dict, plant, lib, mon, ctx: Context, description: str) -> RunData:
    from .ftc import _simulate, _thresholds

    thr, calib = _thresholds(s, plant, lib, mon, None, ctx)
    sup = build.supervisor_of(s, thr)
    res = _simulate(s, plant, lib, mon, sup, build.fault_events(s), seed=s["run"]["seed"])
    metrics = {"simulator_bounded": bool(res.bounded), "thresholds": [float(x) for x in thr]}
    return RunData(name, _arrays(res), metrics=metrics, design={"thresholds": calib or {}},
                   description=description, settle=s["run"]["settle"], bound=s["run"]["bound"],
                   title=f"m3-c2d-vs-direct [{name}]")


def execute(sc, ctx: Context) -> StudyOutput:
    """Both filters' metrics and closed-loop runs; the scenario's variants must be exactly
    ``direct`` and ``c2d`` (they name the two runs, both use the primary settings)."""
    names = sorted(v["name"] for v in sc.variants)
    if names != ["c2d", "direct"]:
        raise ScenarioError(f"a 'c2d' study has exactly the variants 'direct' and 'c2d', got "
                            f"{names}")
    s = sc.primary["settings"]
    rate = s["controller"]["sample_rate_hz"]
    if not rate or s["plant"]["source"] not in ("beam", "plate", "modal-file"):
        raise ScenarioError("a 'c2d' study needs [controller] sample_rate_hz > 0 and a "
                            "continuous plant (source = beam, plate or modal-file)")
    dt = 1.0 / rate
    monitored = [a - 1 for a in s["controller"]["monitored"]]
    ctx.stage("plant and controllers")
    plant, _ = build.simulated_plant(s, ctx)
    lib, _ = build.controller_library(s, ctx, build.design_models(s, ctx, "controller"))
    ctx.stage("filters")
    fmodel = build.design_models(s, ctx, "fdi")
    direct, _ = build.residual_generator(s, ctx, fmodel, lib)
    s_ct = copy.deepcopy(s)
    s_ct["controller"]["sample_rate_hz"] = 0.0
    ct_model = build.design_models(s_ct, ctx, "fdi")
    ct_mon, _ = build.residual_generator(s_ct, ctx, ct_model, lib)
    lo, hi = s["disturbance"]["band_hz"]
    f = np.linspace(max(lo, 2.0), min(hi, 0.45 * rate), 200)
    pd = build._du(discretize(ct_model, dt))  # the ZOH model the direct design used
    metrics: dict[str, Any] = {"sample_rate_hz": float(rate),
                               "continuous_filter_max_real_part": float(np.max(np.linalg.eigvals(
                                   np.asarray(ct_mon.monitor.A, float)).real))}
    for k, v in detection_coupling(pd, direct.monitor, monitored, f).items():
        metrics[f"direct_{k}"] = v
    converted = {}
    for m in CONVERSIONS:
        converted[m] = convert_filter(ct_mon.monitor, dt, m)
        vals = detection_coupling(pd, converted[m], monitored, f) if m != "euler" else {
            "spectral_radius": float(np.max(np.abs(np.linalg.eigvals(converted[m].A))))}
        for k, v in vals.items():
            metrics[f"c2d_{m}_{k}"] = v
    ctx.stage("simulation")
    runs = [_run("direct", s, plant, lib, direct, ctx,
                 "Beard-Jones filter designed on the ZOH model (eq. 4-10..4-13)")]
    s_c = copy.deepcopy(s)
    s_c["fdi"]["_conversion"] = "c2d-zoh"  # its own threshold calibration (memo key)
    runs.append(_run("c2d", s_c, plant, lib, build._Monitor(converted["zoh"],
                                                             ct_mon.fault_names), ctx,
                     "continuous Beard-Jones filter (eq. 3-17..3-20) converted by ZOH"))
    notes = [f"filter spectral radius: direct {metrics['direct_spectral_radius']:.6g}, "
             f"c2d zoh {metrics['c2d_zoh_spectral_radius']:.6g}, tustin "
             f"{metrics['c2d_tustin_spectral_radius']:.6g}, forward Euler "
             f"{metrics['c2d_euler_spectral_radius']:.6g}",
             f"nominal leakage (fault-free (d,u) -> residual / max |d -> y|): direct "
             f"{metrics['direct_nominal_leakage']:.3g}, c2d zoh "
             f"{metrics['c2d_zoh_nominal_leakage']:.3g}"]
    return StudyOutput(runs=runs, metrics=metrics, figures=[], notes=notes)
