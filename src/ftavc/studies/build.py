"""From scenario settings to models, controller libraries, residual generators, faults.

Each builder takes the validated settings of one run (``Scenario.variants[i]["settings"]``)
and calls the public APIs of the layers below (plain imports: the layers ship together).
"""

from __future__ import annotations

import hashlib
import json
import math
from types import SimpleNamespace
from typing import Any

import control
import numpy as np

from ..exceptions import ScenarioError
from ..lti.interconnect import closed_loop as lti_closed_loop
from ..models import (
    PRESETS,
    add_antialiasing,
    butterworth,
    discretize,
    frequency_response,
    input_indices,
    output_indices,
    preset,
)
from ..models.beam import PiezoBeam
from ..models.materials import Patch
from ..modes import FaultMode, all_modes

__all__ = ["beam_of", "design_key", "simulated_plant", "design_models",
           "controller_library", "residual_generator", "supervisor_of", "fault_events",
           "closed_loop", "frf_by_mode", "select_io"]


def design_key(*parts: Any) -> str:
    return json.dumps(parts, sort_keys=True, default=str)


# ------------------------------------------------------------------ models
def beam_of(plant: dict, n_modes: int) -> PiezoBeam:
    """The Rayleigh-Ritz beam of ``[plant]`` with ``n_modes`` assumed modes."""
    name = plant["preset"]
    pairs = plant["pairs"] or list(PRESETS[name]["pairs"])
    dist = plant["disturbance"] if plant["disturbance"] >= 0 else PRESETS[name]["disturbance"]
    if plant["pairs"] or plant["disturbance"] >= 0:
        patches = [Patch(dist, role="disturbance", name="disturbance")]
        patches += [Patch(c, role="pair", name=f"pair{i + 1}") for i, c in enumerate(pairs)]
        try:
            beam = PiezoBeam(patches=tuple(patches), n_modes=n_modes, sensing=plant["sensing"])
        except ValueError as exc:
            raise ScenarioError(f"[plant] pairs / disturbance: {exc}") from None
    else:
        beam = preset(name, n_modes=n_modes, sensing=plant["sensing"])
    return beam.with_damping(plant["damping"])


def _structure(s: dict, n_modes: int):
    """Beam, plate (``[plate]``) or modal file (``[plant] file``; all its modes) of ``s``."""
    from . import structures

    plant = s["plant"]
    if plant["source"] == "plate":
        return structures.plate_of(s, n_modes)
    if plant["source"] == "modal-file":
        return structures.modal_file_of(s)
    return beam_of(plant, n_modes)


def _mismatch(sys: control.StateSpace, beam: PiezoBeam, mode: int, factor: float):
    """Modal model of ``beam`` with one natural frequency scaled by ``factor``.

    Only the stiffness entry ``-omega_k^2`` of the modal ``A`` changes ("a change in one
    entry in the system A matrix", Figure 2-11), so mode k's frequency is ``factor``
    times the nominal one.
    """
    ms = beam.modal_statespace()
    A = np.array(ms.A, float)
    n = beam.n_modes
    A[n + mode - 1, mode - 1] *= factor ** 2
    return control.ss(A, ms.B, ms.C, ms.D, inputs=list(ms.input_labels),
                      outputs=list(ms.output_labels), states=list(ms.state_labels),
                      name=f"{ms.name}_mismatch")


def select_io(sys: control.StateSpace, inputs: list[str], outputs: list[str] | None = None,
              name: str | None = None) -> control.StateSpace:
    """Sub-system with the named inputs (and outputs), keeping labels and ``dt``."""
    il = list(sys.input_labels)
    ol = list(sys.output_labels)
    outputs = ol if outputs is None else outputs
    ii = [il.index(x) for x in inputs]
    oo = [ol.index(x) for x in outputs]
    B = np.asarray(sys.B)[:, ii]
    C = np.asarray(sys.C)[oo]
    D = np.asarray(sys.D)[np.ix_(oo, ii)]
    return control.ss(sys.A, B, C, D, sys.dt, inputs=list(inputs), outputs=list(outputs),
                      states=list(sys.state_labels), name=name or sys.name)


def identified(s: dict, ctx) -> SimpleNamespace:
    """Virtual laboratory -> identified discrete model (issue 7), memoised.

    Returns ``model`` (identified, restricted to the disturbance and ``[identification]
    pairs``, relabelled ``d, u1.., y1..``), ``lab_plant`` (the true continuous plant with
    its anti-aliasing filters, same channels), ``result`` (the full identification),
    ``dataset`` and ``setup``.
    """
    idn = s["identification"]
    if idn["quick"]:
        seconds, orders = idn["quick_seconds"], idn["quick_arx_orders"]
    else:
        seconds, orders = idn["seconds"] or 60.0, idn["arx_orders"] or [12, 16, 20]
    effective = {k: v for k, v in idn.items() if not k.startswith("quick")}
    effective["seed"] = identification_seed(s)
    key = design_key("identified", effective, seconds, orders)

    if idn["dataset"]:  # the user's own recording (issue 19)
        effective["dataset_stat"] = list(_file_stamp(idn["dataset"]))

    def make():
        from .. import sysid
        from ..sysid import pipeline
        setup = sysid.LabSetup(rate_hz=idn["rate_hz"], n_modes=idn["lab_modes"],
                               noise=idn["noise_fraction"])
        if idn["dataset"]:
            ds, setup = sysid.load_dataset(idn["dataset"]), None
            seconds_used = min(e.n_samples for e in ds.experiments) / ds.rate_hz
        else:
            ds = sysid.run_experiment(seed=effective["seed"], duration=seconds, setup=setup,
                                      progress=ctx.progress)
            seconds_used = seconds
        res = sysid.identify(ds, order=idn["order"], arx_orders=orders, progress=ctx.progress,
                             feedthrough="free")
        pairs = [p - 1 for p in idn["pairs"]]
        return SimpleNamespace(model=_pairs_of(pipeline, res.model, pairs, idn["dataset"]),
                               lab_plant=None if setup is None else
                               pipeline._subset(sysid.true_plant(setup), pairs),
                               result=res, dataset=ds, setup=setup, seconds=seconds_used,
                               arx_orders=orders)

    return ctx.memo(key, make)


def _file_stamp(path: str) -> tuple[str, int, int]:
    from pathlib import Path

    st = Path(path).stat()
    return str(path), int(st.st_size), int(st.st_mtime_ns)


def _pairs_of(pipeline, model, pairs: list[int], dataset: str):
    """The identified model restricted to ``d`` and the pairs (a user dataset: checked)."""
    ins, outs = list(model.input_labels), list(model.output_labels)
    need_io = ["d"] + [f"u{p + 1}" for p in pairs] + [f"y{p + 1}" for p in pairs]
    absent = [x for x in need_io if x not in ins + outs]
    if absent:
        raise ScenarioError(f"[identification] dataset {dataset!r}: the identified model has "
                            f"no channel(s) {absent} for [identification] pairs (inputs "
                            f"{ins}, outputs {outs})")
    return pipeline._subset(model, pairs)


def check_sysid_files(s: dict, where: str) -> int:
    """Resolve and check ``[plant] file`` (model-file) and ``[identification] dataset``.

    Paths are relative to the scenario file; returns the model file's number of
    actuators (0 without a model file).
    """
    from pathlib import Path

    def resolve(value: str, key: str) -> str:
        p = Path(value)
        if not p.is_absolute() and where and not where.startswith("<"):
            p = Path(where).parent / p
        if not p.is_file():
            raise ScenarioError(f"{key} = {value!r}: no such file ({p})")
        return str(p)

    n = 0
    idn = s["identification"]
    if idn["dataset"]:
        idn["dataset"] = resolve(idn["dataset"], "[identification] dataset")
    if s["plant"]["source"] == "model-file":
        if not s["plant"]["file"]:
            raise ScenarioError("[plant] source = 'model-file' needs file = \"...\" (a model "
                                "written by ftavc identify: model.npz or model.mat)")
        s["plant"]["file"] = resolve(s["plant"]["file"], "[plant] file")
        n = sysid_model_file(s)[1]
    return n


def sysid_model_file(s: dict):
    """``([plant] file`` model, its number of actuators); file errors as ScenarioError."""
    from ..exceptions import ModelError
    from ..sysid.modelfile import n_actuators, study_model

    try:
        sys = study_model(s["plant"]["file"])
    except ModelError as exc:
        raise ScenarioError(f"[plant] file: {exc}") from None
    return sys, n_actuators(sys)


def identification_seed(s: dict) -> int:
    """Seed of the identification experiments: ``[identification] seed``, or (``-1``, the
    default) derived from ``[run] seed`` so that ``--seed`` reseeds them too."""
    from .runner import derive_seed

    seed = s["identification"]["seed"]
    return int(seed) if seed >= 0 else derive_seed(s["run"]["seed"], "identification")


def simulated_plant(s: dict, ctx) -> tuple[control.StateSpace, dict]:
    """The plant the run simulates, and facts about it."""
    plant = s["plant"]
    info: dict[str, Any] = {"source": plant["source"]}
    if plant["source"] in ("beam", "plate", "modal-file"):
        beam = _structure(s, plant["n_modes"])
        sys = beam.statespace()
        if plant["mismatch_mode"]:
            sys = _mismatch(sys, beam, plant["mismatch_mode"], plant["mismatch_factor"])
            f0 = float(beam.natural_frequencies_hz[plant["mismatch_mode"] - 1])
            info["mismatch"] = {"mode": plant["mismatch_mode"], "nominal_hz": f0,
                                "plant_hz": f0 * plant["mismatch_factor"]}
        if plant["antialiasing_hz"]:
            sys = add_antialiasing(sys, plant["antialiasing_hz"], plant["antialiasing_order"])
        info["states"] = sys.nstates
        info["modes"] = int(beam.n_modes)
        info["natural_frequencies_hz"] = [round(float(f), 3)
                                          for f in beam.natural_frequencies_hz[:9]]
        return sys, info
    if plant["source"] == "model-file":
        sys = sysid_model_file(s)[0]
        info.update(states=sys.nstates, file=plant["file"])
        return sys, info
    ident = identified(s, ctx)
    if plant["source"] == "identified":
        sys = ident.model
    elif ident.lab_plant is None:
        raise ScenarioError("[plant] source = 'lab' simulates the virtual laboratory's true "
                            "plant: with [identification] dataset there is none (use source = "
                            "'identified')")
    else:
        sys = ident.lab_plant
    info["states"] = sys.nstates
    return sys, info


def design_models(s: dict, ctx, section: str) -> control.StateSpace:
    """Design model of ``[controller]`` or ``[fdi]`` (inputs d, u; outputs y)."""
    plant = s["plant"]
    sec = s[section]
    rate = s["controller"]["sample_rate_hz"]
    if plant["source"] in ("beam", "plate", "modal-file"):
        n = sec["design_modes"] or plant["n_modes"]
        sys = _structure(s, n).statespace()
        aa = s["controller"]["antialiasing_hz"]
        if aa:
            sys = add_antialiasing(sys, aa, plant["antialiasing_order"])
        if rate:
            sys = discretize(sys, 1.0 / rate)
        return sys
    if plant["source"] == "model-file":
        return sysid_model_file(s)[0]
    return identified(s, ctx).model


def _du(sys: control.StateSpace) -> control.StateSpace:
    labels = list(sys.input_labels)
    keep = [labels[i] for i in input_indices(sys, "d") + input_indices(sys, "u")]
    return select_io(sys, keep)


# ------------------------------------------------------------------ controllers
def controller_library(s: dict, ctx, model: control.StateSpace) -> tuple[dict, dict]:
    """One controller per fault mode of the monitored actuators: ``{FaultMode: StateSpace}``."""
    c = s["controller"]
    monitored = [a - 1 for a in c["monitored"]]
    key = design_key("ctrl", c, s["plant"], ctx_model_key(model))
    return ctx.memo(key, lambda: _design_library(c, model, monitored))


def ctx_model_key(model: control.StateSpace) -> str:
    """Exact fingerprint of a model (all matrices, dt, labels) for the design cache."""
    h = hashlib.sha256()
    for m in (model.A, model.B, model.C, model.D):
        a = np.ascontiguousarray(np.asarray(m, float))
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    h.update(repr((model.dt, list(model.input_labels), list(model.output_labels))).encode())
    return h.hexdigest()


def _design_library(c: dict, model: control.StateSpace, monitored: list[int]):
    from .. import controllers
    u_labels = [model.input_labels[i] for i in input_indices(model, "u")]
    y_labels = [model.output_labels[i] for i in output_indices(model, "y")]
    dt = model.dt if model.isdtime(strict=True) else None
    lib: dict[FaultMode, control.StateSpace] = {}
    records: dict[str, Any] = {}
    if c["type"] == "none":
        zero = np.zeros((len(u_labels), len(y_labels)))
        return controllers.static_library(zero, monitored, dt, y_labels, u_labels), records
    band = c.get("disturbance_band_hz") or None  # SOF band-limited criterion (0: white)
    if band and (c["type"] != "sof" or c["x0"] != "disturbance"):
        raise ScenarioError("[controller] disturbance_band_hz needs type = \"sof\" and x0 = "
                            "\"disturbance\"")
    noise = _sensor_noise_kw(c, model)  # SOF sensor-noise criterion ({}: noise-free)
    Lib = getattr(controllers, "ControllerLibrary", None)
    iu0 = input_indices(model, "u")
    has_du = bool(np.any(np.asarray(model.D, float)[:, iu0] != 0))
    if Lib is not None and not (c["type"] == "sof" and has_du):
        extra = {"structure": c["structure"]} if c["type"] == "sof" else {}
        if band:
            extra["disturbance_band_hz"] = float(band)
        extra.update(noise)
        built = Lib(model, monitored, c["type"], Ws=c["sensor_weight"],
                    Wm=c["modal_weight"] or None, R=c["control_weight"], X0=c["x0"],
                    noise=c["noise_weight"], **extra)
        for m in all_modes(monitored):
            lib[m] = built[m]
            records[m.name] = _short_record(built.record(m))
        records["library"] = "ftavc.controllers.ControllerLibrary"
        return lib, records
    if c["type"] == "h2":
        from ..controllers import h2_controller as h2
        for m in all_modes(monitored):
            working = [u_labels[i] for i in m.working(len(u_labels))]
            P = h2_plant(model, working, c)
            Kw = h2(P, len(y_labels), len(working))
            lib[m] = _expand(Kw, working, u_labels, y_labels, dt, f"h2_{m.name}")
            records[m.name] = {"states": int(Kw.nstates),
                               "closed_loop_h2_norm": _h2_norm(P, Kw, len(y_labels),
                                                               len(working))}
        return lib, records
    iu = input_indices(model, "u")
    Du = np.asarray(model.D, float)[:, iu]
    design_model = model
    if np.any(Du != 0):
        # Levine-Athans needs y = C x: design on the model without its (small) actuator
        # feed-through; the loop with the true D is checked for stability separately.
        D = np.array(model.D, float)
        D[:, iu] = 0.0
        design_model = control.ss(model.A, model.B, model.C, D, model.dt,
                                  inputs=list(model.input_labels),
                                  outputs=list(model.output_labels),
                                  states=list(model.state_labels))
        records["feedthrough_ignored_in_design"] = float(np.linalg.norm(Du, 2))
    for m in all_modes(monitored):
        working = [u_labels[i] for i in m.working(len(u_labels))]
        sub = select_io(design_model, working, y_labels)
        Q = controllers.state_weight(sub, Ws=c["sensor_weight"],
                                     Wm=c["modal_weight"] or None)
        X0 = None
        if c["x0"] == "disturbance":
            Bd = np.asarray(design_model.B, float)[
                :, input_indices(design_model, "d")]
            X0 = Bd @ Bd.T
        if band:  # the shaping filter needs the design model's d inputs
            d_in = [model.input_labels[i] for i in input_indices(model, "d")]
            sub = select_io(design_model, d_in + working, y_labels)
            res = controllers.output_feedback(sub, Q, c["control_weight"],
                                              disturbance_band_hz=float(band), **noise)
        else:
            res = controllers.output_feedback(sub, Q, c["control_weight"], X0=X0, **noise)
        K = np.zeros((len(u_labels), len(y_labels)))
        for r, lab in enumerate(working):
            K[u_labels.index(lab)] = res.gain[r]
        lib[m] = controllers.static_controller(K, dt, inputs=y_labels, outputs=u_labels,
                                               name=f"sof_{m.name}")
        records[m.name] = _short_record(res.record)
    return lib, records


def _sensor_noise_kw(c: dict, model: control.StateSpace) -> dict:
    """``[controller] sensor_noise / noise_band_hz`` as output_feedback keywords, checked."""
    from ..controllers._sof_noise import check_sensor_noise
    from ..exceptions import ModelError
    sn, band = c.get("sensor_noise", "auto"), c.get("noise_band_hz") or None
    sn = sn[0] if isinstance(sn, list) and len(sn) == 1 else sn  # [s]: every sensor
    off = sn == "none" or (not isinstance(sn, str) and not np.any(np.asarray(sn, float) > 0))
    if c["type"] != "sof":
        if (sn == "auto" or off) and band is None:
            return {}
        raise ScenarioError("[controller] sensor_noise / noise_band_hz need type = \"sof\"")
    if off:
        if band is not None:
            raise ScenarioError("[controller] noise_band_hz needs sensor_noise > 0 or \"auto\"")
        return {"sensor_noise": None}
    try:
        check_sensor_noise(1.0 if sn == "auto" else sn, len(output_indices(model, "y")),
                           band, model.isdtime(strict=True) or sn == "auto")
    except ModelError as exc:
        raise ScenarioError(f"[controller] sensor_noise / noise_band_hz: {exc}") from exc
    return {"sensor_noise": sn, "noise_band_hz": band}


def h2_plant(model: control.StateSpace, working: list[str], c: dict) -> control.StateSpace:
    """Generalized plant of the H2 design (Chapter V, Figure 5-6).

    Exogenous ``w = [d, n_1..n_p]`` (disturbance, unit sensor-noise channels scaled by
    ``noise_weight``), controls ``u`` = the working actuators; performance ``z =
    [sqrt(W_s) y, sqrt(R) u]``; measurements ``y + noise_weight n``. The model's own
    feed-through (identified models) is kept in every path.
    """
    il = list(model.input_labels)
    idd = input_indices(model, "d")
    iu = [il.index(w) for w in working]
    A, B, C, D = (np.asarray(x, float) for x in (model.A, model.B, model.C, model.D))
    p, m = C.shape[0], len(iu)
    Bd, Bu, Dd, Du = B[:, idd], B[:, iu], D[:, idd], D[:, iu]
    nd = len(idd)
    ws, r, nw = np.sqrt(c["sensor_weight"]), np.sqrt(c["control_weight"]), c["noise_weight"]
    Bp = np.hstack([Bd, np.zeros((A.shape[0], p)), Bu])
    Cp = np.vstack([ws * C, np.zeros((m, A.shape[0])), C])
    Dp = np.block([
        [ws * Dd, np.zeros((p, p)), ws * Du],
        [np.zeros((m, nd + p)), r * np.eye(m)],
        [Dd, nw * np.eye(p), Du],
    ])
    return control.ss(A, Bp, Cp, Dp, model.dt)


def _h2_norm(P, K, nmeas: int, ncon: int) -> float | None:
    try:
        cl = control.lft(P, K, ncon, nmeas)
        return float(control.norm(cl, 2))
    except Exception:  # pragma: no cover - diagnostics only
        return None


def _expand(K: control.StateSpace, working: list[str], u_labels: list[str],
            y_labels: list[str], dt, name: str) -> control.StateSpace:
    """Controller ``y -> u_working`` as ``y -> all actuators`` (zero rows for failed ones)."""
    n = K.nstates
    Ck = np.zeros((len(u_labels), n))
    Dk = np.zeros((len(u_labels), len(y_labels)))
    Cw = np.asarray(K.C, float).reshape(len(working), n)
    Dw = np.asarray(K.D, float).reshape(len(working), len(y_labels))
    for r, lab in enumerate(working):
        Ck[u_labels.index(lab)] = Cw[r]
        Dk[u_labels.index(lab)] = Dw[r]
    A = np.asarray(K.A, float).reshape(n, n)
    B = np.asarray(K.B, float).reshape(n, len(y_labels))
    args = (A, B, Ck, Dk) if dt is None else (A, B, Ck, Dk, dt)
    return control.ss(*args, inputs=y_labels, outputs=u_labels, name=name)


def _short_record(rec: Any) -> dict:
    if not isinstance(rec, dict):
        return {}
    keep = ("iterations", "converged", "rel_gradient", "cost", "stop_reason", "max_real_part",
            "spectral_radius", "time_s", "h2_norm", "method", "working")
    return {k: rec[k] for k in keep if k in rec}


# ------------------------------------------------------------------ FDI
def _lowpass_inputs(monitor: control.StateSpace, hz: float, order: int = 4):
    """``monitor`` fed through a Butterworth low-pass on every input.

    The same filter on the commands and the sensors commutes with the (linear) plant, so
    the residual directions are kept; the unmodelled high modes are attenuated.
    """
    A, B, C, D = butterworth(order, hz)
    lp = control.ss(A, B, C, D)
    if monitor.isdtime(strict=True):
        lp = control.sample_system(lp, monitor.dt, method="zoh")
    k = monitor.ninputs
    blk = control.append(*([lp] * k))
    blk = control.ss(blk.A, blk.B, blk.C, blk.D, monitor.dt if monitor.isdtime(strict=True)
                     else 0)
    ser = control.series(blk, control.ss(monitor.A, monitor.B, monitor.C, monitor.D,
                                          monitor.dt if monitor.isdtime(strict=True) else 0))
    return control.ss(ser.A, ser.B, ser.C, ser.D, ser.dt, inputs=list(monitor.input_labels),
                      outputs=list(monitor.output_labels), name=f"{monitor.name}_lp")


class _Monitor:
    """A monitor StateSpace with the fault names the simulator expects, and for a bank
    its decode table (``decoder``: the supervisor's isolation logic over the bank's
    residuals; the simulator and the runtime bind the supervisor with it)."""

    def __init__(self, monitor: control.StateSpace, fault_names: list[str], decoder=None):
        self.monitor = monitor
        self.fault_names = list(fault_names)
        self.decoder = decoder


def residual_generator(s: dict, ctx, model: control.StateSpace, controllers: dict):
    """The residual generator of ``[fdi]`` and its design diagnostics.

    Returns ``(monitor_for_simulator, design_info)``.
    """
    f = s["fdi"]
    monitored = [a - 1 for a in s["controller"]["monitored"]]
    info: dict[str, Any] = {"method": f["method"]}
    if f["method"] in ("beard_jones", "beard_jones_bank"):
        if f["method"] == "beard_jones":
            from ..fdi.beard_jones import design_beard_jones as design
        elif f["bank"] == "auto":
            from ..fdi.beard_jones import design_filter_bank as design
        else:
            from ..fdi.beard_jones import design_dedicated_bank as design
        unknown = "fault" if f["unknown_disturbance"] == "decouple" else "ignore"
        kw: dict[str, Any] = {"disturbance": "known" if f["disturbance_known"] else unknown,
                              "q": f["completion_q"], "r": f["completion_r"]}
        kw["augment"] = {"auto": "auto", "always": True, "never": False}[f["augment"]]
        if f["higher_order"]:
            kw["higher_order"] = True
        if f["detection_hz"]:
            kw["detection_hz"] = f["detection_hz"]
        if f["feedthrough_alpha"]:
            kw["alpha"] = f["feedthrough_alpha"]
        eig = f["eigenvalues"] or None
        key = design_key("bj", f, monitored, ctx_model_key(model))
        bj = ctx.memo(key, lambda: design(_du(model), monitored, eig, **kw))
        mon = bj.monitor
        names = list(bj.fault_names)
        decoder = None
        if hasattr(bj, "design_model"):
            info.update(_bj_info(bj, np.asarray(bj.design_model.A)))
            info.update(_order_info(bj))
        elif hasattr(bj, "incidence"):  # automatic bank (ftavc.fdi.design_filter_bank)
            decoder = bj.decode_table(list(monitored))
            info.update(_filter_bank_info(bj, decoder))
        else:  # dedicated bank: one filter per fault
            info["filter_states"] = int(bj.monitor.nstates)
            info["bank_filters"] = len(bj.filters)
            for k in ("snr", "noise_h2", "fault_h2"):
                if getattr(bj, k, None) is not None:
                    info[f"bank_{k}"] = [float(x) for x in np.ravel(getattr(bj, k))]
    elif f["method"] == "parity":
        from ..fdi.parity import ObserverLibrary as Lib
        kw = {"closed_loop": f["observer_library"]}
        if f["time_constant"]:
            kw["time_constant"] = f["time_constant"]
        key = design_key("parity", f, monitored, ctx_model_key(model),
                         [ctx_model_key(k) for k in controllers.values()])
        lib = ctx.memo(key, lambda: Lib(_du(model), controllers, monitored, **kw))
        modes = lib.modes() if callable(lib.modes) else lib.modes
        gens = {m: lib[m] for m in modes}
        if f["lowpass_hz"]:
            gens = {m: _Monitor(_lowpass_inputs(g.monitor, f["lowpass_hz"]),
                                list(g.fault_names)) for m, g in gens.items()}
        info["observers"] = len(gens)
        if hasattr(lib, "summary"):
            try:
                info["library"] = lib.summary()
            except Exception:  # pragma: no cover - diagnostics only
                pass
        return gens, info
    else:
        raise ScenarioError(f"[fdi] method = {f['method']!r} is not available in an 'ftc' "
                            "study; use 'beard_jones' or 'parity'")
    if f["lowpass_hz"]:
        mon = _lowpass_inputs(mon, f["lowpass_hz"])
        info["input_lowpass_hz"] = f["lowpass_hz"]
    return _Monitor(mon, names, decoder), info


def _bj_info(bj, A) -> dict:
    out: dict[str, Any] = {}
    try:
        F = np.asarray(bj.fault_directions)
        G = A - np.asarray(bj.gain) @ np.asarray(bj.design_model.C)
        Dl = np.diag(np.asarray(bj.detection_eigenvalues, float).ravel()[:F.shape[1]])
        out["invariance_residual"] = float(np.linalg.norm(G @ F - F @ Dl) /
                                           max(np.linalg.norm(F), 1e-300))
    except Exception:  # pragma: no cover - diagnostics only
        pass
    for k in ("detection_eigenvalues", "fixed_eigenvalues"):
        v = getattr(bj, k, None)
        if v is not None:
            out[k] = [complex(z) if np.iscomplexobj(z) else float(z) for z in np.ravel(v)][:12]
    mv = getattr(bj, "movable_eigenvalues", None)
    if mv is not None and np.size(mv):
        mv = np.asarray(mv)
        if bj.dt:
            out["movable_spectral_radius"] = float(np.max(np.abs(mv)))
        else:
            out["movable_max_real_part"] = float(np.max(mv.real))
    out["filter_states"] = int(bj.monitor.nstates)
    return out


def _order_info(bj) -> dict:
    """Detection order > 1 (ftavc.fdi.bj_order): the record of the full detection space."""
    rec = bj.info.get("detection_order")
    if not rec:
        return {"detection_orders": list(bj.analysis.detection_orders)}
    return {"detection_orders": rec["detection_orders"],
            "invariance_residual": float(bj.info["invariance_residual"]),
            "invariance_full_detection_space": rec["invariance_full"],
            "invariance_eigenvectors": rec["invariance_eigen"],
            "detection_eigenvalue_error": rec["eigenvalue_error"],
            "chain_condition_max": max(rec["chain_condition"]),
            "eigenvalue_bookkeeping": bj.info.get("eigenvalue_bookkeeping"),
            "fixed_classification": list(bj.fixed_classification)}


def _filter_bank_info(bank, decoder) -> dict:
    """Design facts of an automatic bank and of its decode table (the supervisor's
    isolation logic over the bank's residuals: identity for a diagonal incidence, the
    incidence decode table of a structured residual set)."""
    sf = bank.single_filter
    return {"bank_scheme": bank.scheme, "bank_filters": len(bank.filters),
            "filter_states": int(bank.monitor.nstates),
            "single_filter_possible": bool(sf["possible"]),
            "single_filter_condition": sf["condition"] or "none",
            "single_filter_error": sf["error"] or "none",
            "single_filter_message": sf["message"],
            "single_filter_unstable_fixed": sf["n_unstable_fixed"],
            "mutually_detectable": sf["mutually_detectable"],
            "groups": bank.groups, "blind_to": bank.blind_to,
            "incidence": bank.incidence.tolist(), "incidence_diagonal": bank.diagonal,
            "max_decoupled_gain": bank.info["max_decoupled_gain"],
            "min_coupled_gain": bank.info["min_coupled_gain"],
            "invariance_residual_max": max(bank.info["invariance_residual"]),
            "isolable_modes_all": all(bank.info["isolable_modes"].values()),
            "unmonitored_directions": bank.info["unmonitored_directions"],
            "monitor_inputs": list(bank.monitor.input_labels),
            "detection_orders_max": max(max(f.analysis.detection_orders)
                                        for f in bank.filters),
            "residual_names": list(bank.residual_names),
            "isolable_single_faults": all(v for nm, v in bank.isolable_modes(1).items()
                                          if nm != "none"),
            "decode": decoder.summary(),
            "decode_ambiguous_patterns": int(np.sum(decoder.status == 1)),
            "decode_unexplained_patterns": int(np.sum(decoder.status == 2))}


# ------------------------------------------------------------------ supervisor, faults
def supervisor_of(s: dict, threshold: Any, monitor: Any = None):
    """The ``[supervisor]`` of ``s`` with ``threshold``; ``monitor`` (a
    :func:`residual_generator` result) gives its decode table (a bank's isolation logic;
    the simulator would also take it from the monitor)."""
    from ..supervisor import core
    v = s["supervisor"]
    probing = core.Probing(amplitude=v["probe_amplitude"] or None,
                           frequency_hz=v["probe_frequency_hz"], dwell=v["probe_dwell"])
    cond = core.Conditioning(dc_block_hz=v["dc_block_hz"] or None,
                             lowpass_hz=v["lowpass_hz"] or None, rms_time=v["rms_time"])
    return core.Supervisor(threshold=threshold, hysteresis=v["hysteresis"],
                           debounce=v["debounce"], clear_debounce=v["clear_debounce"],
                           policy=v["policy"], probing=probing, conditioning=cond,
                           actuators=[a - 1 for a in s["controller"]["monitored"]],
                           fault_names=[f"u{a}" for a in s["controller"]["monitored"]],
                           decode=getattr(monitor, "decoder", None))


def fault_events(s: dict) -> list:
    from ..simulation import faults as fl
    out = []
    for e in s["faults"]["events"]:
        a = e["actuator"] - 1
        stop = None if math.isinf(e["clear"]) else e["clear"]
        kind = e["kind"]
        if kind == "additive":
            out.append(fl.AdditiveFault(actuator=a, magnitude=e["magnitude"], start=e["onset"],
                                        stop=stop))
        elif kind == "disconnect":
            out.append(fl.Disconnect(actuator=a, start=e["onset"], stop=stop))
        elif kind == "stuck":
            out.append(fl.Stuck(actuator=a, value=e["magnitude"], start=e["onset"], stop=stop))
        else:
            out.append(fl.GainLoss(actuator=a, gain=e["magnitude"], start=e["onset"],
                                   stop=stop))
    return out


# ------------------------------------------------------------------ frequency responses
def closed_loop(plant: control.StateSpace, K: control.StateSpace) -> control.StateSpace:
    """Closed loop ``d -> y`` of ``plant`` (inputs d, u; outputs y) with ``u = K y``
    (:func:`ftavc.lti.interconnect.closed_loop`, restricted to the disturbance inputs)."""
    cl = lti_closed_loop(plant, K, command_outputs=False)
    return cl[:, input_indices(cl, "d")]


def frf_by_mode(plant: control.StateSpace, library: dict, freqs: np.ndarray,
                sensor: int = 0) -> dict[str, np.ndarray]:
    """``d -> y_sensor`` frequency response, open loop and per fault mode."""
    idd = input_indices(plant, "d")[:1]
    out = {"open loop": frequency_response(plant, freqs, inputs=idd, outputs=[sensor])[:, 0, 0]}
    for m, K in library.items():
        cl = closed_loop(plant, K)
        out[m.name] = frequency_response(cl, freqs, inputs=[0], outputs=[sensor])[:, 0, 0]
    return out


def is_stable(sys: control.StateSpace) -> bool:
    ev = np.linalg.eigvals(np.asarray(sys.A, float)) if sys.nstates else np.zeros(0)
    if sys.isdtime(strict=True):
        return bool(np.all(np.abs(ev) < 1.0))
    return bool(np.all(ev.real < 0.0))
