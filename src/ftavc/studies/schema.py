"""Scenario files: the TOML schema, validation and variants.

A scenario is a TOML file with the sections below (every key optional unless noted;
defaults are filled in). Unknown sections or keys, wrong types and out-of-range
values raise :class:`ftavc.exceptions.ScenarioError` naming the key and what is
allowed, so that a user who copies a shipped scenario and edits one line gets a
precise message when the line is wrong.

Sections
--------
``[study]``        name, title, description, kind, figures (dissertation figures reproduced)
``[plant]``        the simulated structure (beam preset, modes, patch positions, damping,
                   mismatch, or the identified model)
``[plate]``        geometry and patches of the plate (``[plant] source = "plate"``)
``[identification]`` virtual laboratory and ARX settings (identified plants, ``sysid``)
``[controller]``   controller library: SOF (Levine-Athans) or H2, weights, design model
``[fdi]``          residual generator: Beard-Jones or parity, design model, eigenvalues
``[supervisor]``   hysteresis, debounce, latching/probing (a fixed threshold)
``[thresholds]``   the one threshold rule: a false-alarm target on fault-free runs
``[faults]``       the injected fault events (actuator, kind, onset, clearance)
``[parametric]``   a plant change (added mass) for parametric-fault studies
``[disturbance]``  band-limited white noise on the disturbance patch
``[noise]``        sensor noise
``[run]``          duration, simulation step, seed, the ``--quick`` duration
``[[variant]]``    named runs, each a set of overrides of the keys above
``[claim]``        what the study asserts, as checks on the metrics it writes
``[campaign]``     many-seed campaign (``ftavc campaign``): runs, random fault times /
                   magnitudes / actuators, calibration, the statistical claim

Actuators are numbered from 1 in scenario files (``actuator = 1`` is ``u1``), as in
the dissertation; the library uses 0-based indices internally.
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..exceptions import ScenarioError
from .metric_names import KNOWN_METRICS, check_metric_names  # noqa: F401

__all__ = ["SCHEMA", "Key", "Scenario", "load_scenario", "parse_scenario", "merge"]


@dataclass(frozen=True)
class Key:
    """One scenario key: its type, default, allowed values and meaning."""

    kind: str  # "float", "int", "str", "bool", "floats", "ints", "strs", "float|floats"
    default: Any
    doc: str
    choices: tuple | None = None
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    nullable: bool = False


INF = math.inf

SCHEMA: dict[str, dict[str, Key]] = {
    "study": {
        "name": Key("str", "", "study name (used in summary.json)"),
        "title": Key("str", "", "one-line title"),
        "description": Key("str", "", "what the study shows"),
        "kind": Key("str", "ftc", "which runner executes it",
                    choices=("ftc", "sysid", "parametric", "c2d")),
        "figures": Key("strs", [], "dissertation figures this study reproduces"),
        "chapter": Key("str", "", "dissertation chapter / manuscript"),
        "signed_residual_runs": Key("strs", [], "ftc: runs drawn with their signed residuals "
                                    "and cross-residual gains (Figure 4-6)"),
        "fsm_figure_runs": Key("strs", [], "ftc: runs drawn with continuous / discrete "
                               "residuals, finite state and one sensor (Figure 5-7)"),
        "fsm_figure_sensor": Key("int", 1, "the sensor (1-based) of those figures", min=1),
        "sensor_figure_runs": Key("strs", [], "ftc: runs drawn with every sensor signal "
                                  "(Figure 5-10)"),
        "frf_sensors": Key("ints", [], "ftc on an identified model: sensors (1-based) whose "
                           "measured and identified disturbance FRFs are drawn (Figs 5-3 / "
                           "5-4)"),
    },
    "plant": {
        "source": Key("str", "beam", "simulated plant: the Rayleigh-Ritz beam, the identified "
                      "model, the virtual laboratory (high-order beam with anti-aliasing), the "
                      "Rayleigh-Ritz plate of [plate], or a modal-data file (docs/modal-"
                      "structure.md), or an identified model file (model-file: ftavc "
                      "identify's model.npz/.mat)", choices=("beam", "identified", "lab",
                                                             "plate", "modal-file",
                                                             "model-file")),
        "file": Key("str", "", "source = 'modal-file': the modal data (.npz/.mat/.json/.csv); "
                    "source = 'model-file': the identified model (.npz/.mat); "
                    "path relative to the scenario file"),
        "preset": Key("str", "m1", "transducer layout", choices=("m1", "m4", "sysid6")),
        "n_modes": Key("int", 20, "assumed modes of the simulated beam", min=1, max=200),
        "pairs": Key("floats", [], "override the collocated pair centres (m); empty = preset"),
        "disturbance": Key("float", -1.0, "override the disturbance patch centre (m); "
                           "negative = preset"),
        "sensing": Key("str", "strain_rate", "sensor read-out",
                       choices=("strain_rate", "strain")),
        "damping": Key("float", 0.05, "modal damping ratio (Table 3-1: 0.05)", min=0.0,
                       max=1.0, min_exclusive=True),
        "mismatch_mode": Key("int", 0, "beam mode whose natural frequency is changed in the "
                             "simulated plant only (0 = none; Figure 2-11)", min=0),
        "mismatch_factor": Key("float", 1.0, "factor applied to that mode's natural "
                               "frequency (1.5 = 50% off)", min=0.0, min_exclusive=True),
        "antialiasing_hz": Key("float", 0.0, "sensor Butterworth cut-off in the plant "
                               "(0 = none)", min=0.0),
        "antialiasing_order": Key("int", 4, "Butterworth order", min=1, max=10),
    },
    "plate": {  # [plant] source = "plate" (docs/plate.md)
        "preset": Key("str", "plate4", "plate layout (geometry and patches) the keys below "
                      "override", choices=("plate4",)),
        "size": Key("floats", [], "plate [a, b] along x and y (m); empty = preset"),
        "thickness": Key("float", 0.0, "plate thickness (m; 0 = preset)", min=0.0),
        "pairs_x": Key("floats", [], "x of the collocated pair centres (m); empty = preset"),
        "pairs_y": Key("floats", [], "y of the pair centres (m), one per pairs_x"),
        "disturbance": Key("floats", [], "[x, y] of the disturbance patch centre (m)"),
        "patch_size": Key("floats", [], "[along x, along y] of every patch (m); empty = "
                          "0.055 x 0.027"),
    },
    "identification": {
        "pairs": Key("ints", [1, 3, 5], "which of the six identification pairs (1-based) "
                     "form the control/FDI model (0.25/0.54/0.87 m by default)"),
        "order": Key("int", 36, "state dimension of the identified model", min=2, max=400),
        "arx_orders": Key("ints", [], "candidate ARX orders (empty = 12, 16, 20; quick: 10)"),
        "lab_modes": Key("int", 30, "assumed modes of the virtual laboratory beam", min=3,
                         max=200),
        "noise_fraction": Key("float", 0.01, "sensor noise RMS / sensor RMS in the "
                              "experiments", min=0.0),
        "rate_hz": Key("float", 2500.0, "sample rate of the experiments and of the "
                       "identified model (Hz)", min=0.0, min_exclusive=True),
        "seconds": Key("float", 0.0, "record length per experiment (s; 0 = 60, quick: 6)",
                       min=0.0),
        "seed": Key("int", -1, "seed of the virtual laboratory's experiments (-1 = derived "
                    "from [run] seed, so that --seed reseeds them too)", min=-1),
        "quick_seconds": Key("float", 6.0, "record length per experiment with --quick (s)",
                             min=0.0, min_exclusive=True),
        "quick_arx_orders": Key("ints", [10], "candidate ARX orders with --quick"),
        "quick": Key("bool", False, "use the quick_* settings (set by --quick)"),
        "dataset": Key("str", "", "identify from this recording (.npz/.mat/.csv/.h5, path "
                       "relative to the scenario file) instead of the virtual laboratory "
                       "(docs/sysid.md)"),
    },
    "controller": {
        "type": Key("str", "sof", "controller family",
                    choices=("sof", "h2", "h2-decentralised", "none")),
        "design_modes": Key("int", 0, "modes of the design model (0 = the plant's)", min=0),
        "sensor_weight": Key("float", 1.0, "W_s of eq. 2-5 / W of eq. 3-6", min=0.0),
        "modal_weight": Key("float", 0.0, "W_m of eq. 2-5", min=0.0),
        "control_weight": Key("float", 1.0, "R of eq. 2-5 / 3-6", min=0.0,
                              min_exclusive=True),
        "x0": Key("str", "identity", "SOF initial-state covariance of the cost: identity "
                  "(Levine-Athans) or the disturbance input's B_d B_d^T",
                  choices=("identity", "disturbance")),
        "noise_weight": Key("float", 0.01, "H2: sensor-noise level in the generalized plant",
                            min=0.0),
        "sample_rate_hz": Key("float", 0.0, "sampled-data control rate (0 = continuous)",
                              min=0.0),
        "antialiasing_hz": Key("float", 0.0, "anti-aliasing filters in the design model "
                               "(0 = none)", min=0.0),
        "monitored": Key("ints", [1, 2], "actuators that may fail (1-based); one controller "
                         "per subset"),
        "structure": Key("str", "full", "SOF gain structure: full, or diagonal (u_k from "
                         "y_k only; collocated pairs stay stable when an actuator fails "
                         "before it is detected)", choices=("full", "diagonal")),
        "reconfigure": Key("bool", True, "switch the controller to the declared fault mode's "
                           "(false: detection only, the nominal controller stays, as in "
                           "Chapter IV's experiments)"),
    },
    "fdi": {
        "method": Key("str", "beard_jones", "residual generator",
                      choices=("beard_jones", "beard_jones_bank", "parity")),
        "design_modes": Key("int", 0, "modes of the filter's design model (0 = the plant's)",
                            min=0),
        "eigenvalues": Key("floats", [], "detection-space eigenvalues, one per fault "
                           "(continuous: rad/s < 0; discrete: |z| < 1); empty = default"),
        "detection_hz": Key("float", 0.0, "Beard-Jones: bandwidth of the default detection "
                            "eigenvalues (Hz; 0 = the module's default; ignored when "
                            "eigenvalues are given)", min=0.0),
        "time_constant": Key("float", 0.0, "parity: time constant of the first-order target "
                             "Z = 1/(tau s + 1) (s; 0 = the module's default)", min=0.0),
        "observer_library": Key("bool", True, "parity: one generator per fault mode designed "
                                "on that mode's closed loop (the dissertation), or one "
                                "open-loop generator for all modes"),
        "lowpass_hz": Key("float", 0.0, "low-pass (4-pole Butterworth) on the sensor signals "
                          "sent to the FDI filter (0 = none; Ch. II / III)", min=0.0),
        "disturbance_known": Key("bool", True, "feed the disturbance signal to the filter "
                                 "(the dissertation's set-up)"),
        "completion_q": Key("float", 1.0, "LQR completion state weight (eq. 3-20)",
                            min=0.0, min_exclusive=True),
        "completion_r": Key("float", 1.0, "LQR completion input weight (eq. 3-20)",
                            min=0.0, min_exclusive=True),
        "feedthrough_alpha": Key("float", 0.0, "first-order fault dynamics alpha of eq. 3-15 "
                                 "(0 = the module's default)"),
        "higher_order": Key("bool", True, "Beard-Jones: detection space span{f, A f, ..} for "
                            "faults with C f = 0 (strain sensing, anti-aliasing filters: "
                            "detection order > 1; false = refuse such faults)"),
        "unknown_disturbance": Key("str", "ignore", "with disturbance_known = false: leave "
                                   "the disturbance out of the filter (ignore), or confine it "
                                   "to its own output direction as an unmonitored Beard-Jones "
                                   "direction (decouple)", choices=("ignore", "decouple")),
        "bank": Key("str", "dedicated", "method = 'beard_jones_bank': the dedicated bank "
                    "(one filter per fault, blind to the others), or auto (one filter when the "
                    "fault set is mutually detectable, else the bank; ftavc.fdi."
                    "design_filter_bank)", choices=("dedicated", "auto")),
        "augment": Key("str", "auto", "append a fault state mu per actuator (eq. 3-16): "
                       "when the model has feed-through D (auto), always, or never (d_i "
                       "ignored)", choices=("auto", "always", "never")),
    },
    "supervisor": {
        "threshold": Key("float|floats", 0.5, "continuous-residual threshold(s), in the "
                         "residual's units (fault units for Beard-Jones); used only with "
                         "[thresholds] rule = 'fixed'", min=0.0, min_exclusive=True),
        "hysteresis": Key("float", 0.5, "release level as a fraction of the threshold",
                          min=0.0, max=1.0, min_exclusive=True),
        "debounce": Key("float", 0.002, "time over the threshold before a fault is declared "
                        "(s)", min=0.0),
        "clear_debounce": Key("float", 0.05, "time under the release level before a fault is "
                              "cleared (s; policy 'follow')", min=0.0),
        "policy": Key("str", "follow", "what clears a declared fault: the residual falling "
                      "(follow), nothing (latch), or a clean probing dwell (probe)",
                      choices=("follow", "latch", "probe")),
        "dc_block_hz": Key("float", 0.1, "DC block on the residual (0 = none)", min=0.0),
        "lowpass_hz": Key("float", 200.0, "first-order low-pass on the residual (0 = none)",
                          min=0.0),
        "rms_time": Key("float", 0.02, "time constant of the RMS envelope (s)", min=0.0,
                        min_exclusive=True),
        "probe_frequency_hz": Key("float", 25.0, "probing dither frequency (Hz)", min=0.0,
                                  min_exclusive=True),
        "probe_dwell": Key("float", 0.3, "clean dwell before a probed actuator is released "
                           "(s)", min=0.0),
        "probe_amplitude": Key("float", 0.0, "dither amplitude (V; 0 = the supervisor's "
                               "default)", min=0.0),
    },
    "thresholds": {
        "rule": Key("str", "false_alarm_rate", "how the residual thresholds are set: from a "
                    "false-alarm target on fault-free calibration runs (every shipped "
                    "study), or [supervisor] threshold as given",
                    choices=("false_alarm_rate", "fixed")),
        "false_alarm_per_hour": Key("float", 1.0, "target false-alarm rate (alarm onsets per "
                                    "hour of fault-free operation, all residuals together)",
                                    min=0.0, min_exclusive=True),
        "calibration_runs": Key("int", 8, "fault-free calibration runs, each with its own seed "
                                "derived from [run] seed (never equal to it)", min=2, max=200),
        "calibration_duration": Key("float", 0.0, "length of each calibration run (s; 0 = "
                                    "[run] duration)", min=0.0),
        "window": Key("float", 0.1, "block length of the block maxima (s) of the GEV fit",
                      min=0.0, min_exclusive=True),
        "floor": Key("float", 1e-6, "resolution: thresholds never go below it (a noise-free, "
                     "model-exact calibration run gives round-off residuals)", min=0.0),
        "calibrate_on": Key("str", "plant", "calibration runs on the simulated plant, or on "
                            "the residual generator's design model (what the designer of a "
                            "truncated filter has)", choices=("plant", "design_model")),
    },
    "faults": {
        "kind": Key("str", "additive", "default kind of every event",
                    choices=("additive", "disconnect", "stuck", "gain")),
        "events": Key("events", [], "list of {actuator, onset, clear, kind, magnitude}"),
    },
    "parametric": {
        "mass_fraction": Key("float", 0.0, "added point mass as a fraction of the beam mass "
                             "(0 = none)", min=0.0),
        "position": Key("float", 0.5325, "position of the added mass (m; midspan 0.5325)",
                        min=0.0),
        "onset": Key("float", 2.0, "time the mass is added (s)", min=0.0),
        "clear": Key("float", INF, "time the plant change ends (s; omit = never): the RLS "
                     "automaton in the loop then switches back to nominal", min=0.0),
        "rls_alpha": Key("float", 0.0, "RLS alpha of eq. 6-8 (0 = default)", min=0.0),
        "threshold": Key("float", 0.0, "parameter-change threshold (0 = default)", min=0.0),
        "fault": Key("str", "added_mass", "which case the plant becomes at onset: the added "
                     "mass, or a stiffness change (EI x stiffness_factor over stiffness_span; "
                     "the library then holds nominal, added_mass and stiffness)",
                     choices=("added_mass", "stiffness")),
        "stiffness_factor": Key("float", 0.5, "fault = 'stiffness': EI factor", min=0.0,
                                min_exclusive=True),
        "stiffness_span": Key("floats", [0.2, 0.35], "fault = 'stiffness': [x1, x2] (m) of "
                              "the changed section"),
        "compare_modal_weight": Key("float", 0.0, "W_m of eq. 6-13 for a second loop: the "
                                    "controllers designed with it instead of [controller] "
                                    "modal_weight, the same faults and detectors re-run; "
                                    "its effect on attenuation and detection is measured "
                                    "(0 = no second loop)", min=0.0),
        "rls_alpha_sweep": Key("floats", [], "forgetting rates alpha (1/s) of eq. 6-8 to "
                               "re-run RLS with on the record (convergence time, estimate "
                               "noise); empty = none"),
    },
    "disturbance": {
        "kind": Key("str", "band_limited", "disturbance signal",
                    choices=("band_limited", "none")),
        "rms": Key("float", 1.0, "RMS of the disturbance voltage (V)", min=0.0),
        "band_hz": Key("floats", [0.0, 600.0], "pass band (Hz)"),
    },
    "noise": {
        "sensor_rms": Key("float|floats", 0.0, "sensor noise RMS per channel (V)", min=0.0),
        "relative": Key("bool", False, "sensor_rms is a fraction of each sensor's nominal "
                        "closed-loop RMS"),
    },
    "run": {
        "duration": Key("float", 1.0, "simulated time (s)", min=0.0, min_exclusive=True),
        "dt": Key("float", 2e-4, "simulation step (s)", min=0.0, min_exclusive=True),
        "seed": Key("int", 0, "seed of every random signal (--seed overrides)", min=0),
        "quick_duration": Key("float", 0.0, "duration with --quick (0 = same); fault times "
                              "are scaled by quick_duration / duration", min=0.0),
        "quick_scale": Key("bool", True, "scale fault times with --quick"),
        "settle": Key("float", 0.0, "start-up time excluded from false-alarm counting (s)",
                      min=0.0),
        "bound": Key("float", 1e3, "a sensor signal above this (V) counts as unbounded",
                     min=0.0, min_exclusive=True),
    },
    "claim": {
        "text": Key("str", "", "the claim, in words"),
        "checks": Key("checks", [], "list of {metric, op, value | ref, factor, why}"),
    },
    "campaign": {  # ftavc campaign (docs/campaign.md)
        "variant": Key("str", "", "the variant a campaign runs (empty = the primary one)"),
        "runs": Key("int", 200, "faulty runs (--runs overrides)", min=1,
                    max=10_000_000),
        "calibration_runs": Key("int", 50, "fault-free calibration runs (own seeds)", min=3,
                                max=10_000_000),
        "false_alarm_per_hour": Key("float", 0.0, "false-alarm target of the frozen "
                                    "thresholds (0 = [thresholds] false_alarm_per_hour)",
                                    min=0.0),
        "window": Key("float", 0.0, "block length of the calibration's block maxima (s; 0 "
                      "= [thresholds] window)", min=0.0),
        "duration": Key("float", 0.0, "length of every run (s; 0 = [run] duration)",
                        min=0.0),
        "onset_shift": Key("floats", [], "[lo, hi]: every run shifts all fault times by one "
                           "uniform draw in [lo, hi] s (empty = as in [faults])"),
        "magnitude": Key("floats", [], "[lo, hi]: every event's magnitude is a uniform draw "
                         "(empty = as in [faults])"),
        "actuators": Key("ints", [], "if given: every run injects only the first [faults] "
                         "event, on an actuator drawn uniformly from this list (1-based)"),
        "scales": Key("floats", [0.25, 4.0], "ROC: threshold scales from .. to (log-spaced)"),
        "n_scales": Key("int", 25, "ROC: number of threshold scales", min=2, max=200),
        "text": Key("str", "", "the statistical claim, in words"),
        "checks": Key("checks", [], "checks on campaign.json (metric = a dotted path, "
                      "e.g. 'faults.u1.isolation_rate_ci.0')"),
    },
}

EVENT_KEYS = {
    "actuator": Key("int", None, "failed actuator, 1-based (u1 = 1)", min=1),
    "onset": Key("float", None, "time the fault starts (s)", min=0.0),
    "clear": Key("float", INF, "time it goes away (s; omit = never)", min=0.0),
    "kind": Key("str", None, "fault kind", choices=("additive", "disconnect", "stuck", "gain")),
    "magnitude": Key("float", 1.0, "additive: step size; stuck: value; gain: remaining gain"),
}

CHECK_KEYS = {
    "metric": Key("str", None, "metric path: '<variant>.<metric>' or '<metric>'"),
    "op": Key("str", "==", "comparison", choices=("==", "!=", "<", "<=", ">", ">=")),
    "value": Key("any", None, "number or boolean to compare with", nullable=True),
    "ref": Key("str", "", "another metric path to compare with (instead of value)"),
    "factor": Key("float", 1.0, "multiplies ref"),
    "why": Key("str", "", "what the check means"),
    "deviation": Key("str", "", "known deviation from the dissertation: why this check "
                     "fails in ftavc (the check still runs and is reported)"),
}

VARIANT_KEYS = ("name", "description", "set", "primary")
TOP_LEVEL = tuple(SCHEMA) + ("variant",)


def _type_name(kind: str) -> str:
    return {
        "float": "a number", "int": "an integer", "str": "a string", "bool": "true or false",
        "floats": "a list of numbers", "ints": "a list of integers", "strs": "a list of strings",
        "float|floats": "a number or a list of numbers",
    }.get(kind, kind)


def _range_text(key: Key) -> str:
    parts = []
    if key.min is not None:
        parts.append(f"{'>' if key.min_exclusive else '>='} {key.min:g}")
    if key.max is not None:
        parts.append(f"<= {key.max:g}")
    return " and ".join(parts)


def _check_number(where: str, v: Any, key: Key) -> None:
    if not math.isfinite(v) and not (v == INF and key.default == INF):
        raise ScenarioError(f"{where} = {v!r}: must be finite")
    if key.min is not None and (v < key.min or (key.min_exclusive and v == key.min)):
        raise ScenarioError(f"{where} = {v!r}: must be {_range_text(key)}")
    if key.max is not None and v > key.max:
        raise ScenarioError(f"{where} = {v!r}: must be {_range_text(key)}")


def _coerce(where: str, v: Any, key: Key) -> Any:
    kind = key.kind
    if v is None and key.nullable:
        return None
    if kind == "any":
        ok = (bool, int, float, str)
        if not (isinstance(v, ok) or (isinstance(v, list) and all(isinstance(x, ok)
                                                                   for x in v))):
            raise ScenarioError(f"{where} = {v!r}: must be a number, boolean, string or a "
                                "list of them")
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise ScenarioError(f"{where} = {v!r}: must be true or false")
        return v
    if kind == "str":
        if not isinstance(v, str):
            raise ScenarioError(f"{where} = {v!r}: must be a string")
        if key.choices and v not in key.choices:
            allowed = ", ".join(repr(c) for c in key.choices)
            raise ScenarioError(f"{where} = {v!r}: must be one of {allowed}")
        return v
    if kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise ScenarioError(f"{where} = {v!r}: must be an integer")
        _check_number(where, v, key)
        return v
    if kind == "float":
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ScenarioError(f"{where} = {v!r}: must be a number")
        v = float(v)
        _check_number(where, v, key)
        return v
    if kind in ("floats", "ints", "strs"):
        if not isinstance(v, list):
            raise ScenarioError(f"{where} = {v!r}: must be {_type_name(kind)}")
        item = Key(kind[:-1], None, "", key.choices, key.min, key.max, key.min_exclusive)
        return [_coerce(f"{where}[{i}]", x, item) for i, x in enumerate(v)]
    if kind == "float|floats":
        if isinstance(v, list):
            return _coerce(where, v, Key("floats", None, "", None, key.min, key.max,
                                         key.min_exclusive))
        return _coerce(where, v, Key("float", None, "", None, key.min, key.max,
                                     key.min_exclusive))
    raise AssertionError(kind)  # pragma: no cover


def _unknown(where: str, what: str, name: str, allowed: Any) -> str:
    """The message for an unknown section / key: the close match first, then all allowed."""
    import difflib

    names = [str(a) for a in allowed]
    close = difflib.get_close_matches(str(name), names, n=1, cutoff=0.6)
    shown = f"[{name}]" if what == "section" else repr(name)
    hint = (f"; did you mean {'[' + close[0] + ']' if what == 'section' else repr(close[0])}?"
            if close else "")
    return f"{where}: unknown {what} {shown}{hint} (allowed {what}s: {', '.join(names)})"


def _table(where: str, data: Any, keys: Mapping[str, Key], required: tuple = ()) -> dict:
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{where} must be a table, got {data!r}")
    for k in data:
        if k not in keys:
            raise ScenarioError(_unknown(where, "key", k, keys))
    out = {}
    for k, spec in keys.items():
        if k in data:
            out[k] = _coerce(f"{where} {k}", data[k], spec)
        elif k in required:
            raise ScenarioError(f"{where}: missing required key {k!r} ({spec.doc})")
        else:
            out[k] = copy.deepcopy(spec.default)
    return out


def _events(where: str, data: Any, default_kind: str) -> list[dict]:
    if not isinstance(data, list):
        raise ScenarioError(f"{where} must be a list of tables like "
                            "{{ actuator = 1, onset = 0.2 }}")
    out = []
    for i, ev in enumerate(data):
        e = _table(f"{where}[{i}]", ev, EVENT_KEYS, required=("actuator", "onset"))
        if e["kind"] is None:
            e["kind"] = default_kind
        if e["clear"] <= e["onset"]:
            raise ScenarioError(f"{where}[{i}] clear = {e['clear']}: must be after onset = "
                                f"{e['onset']}")
        out.append(e)
    return out


def _checks(where: str, data: Any) -> list[dict]:
    if not isinstance(data, list):
        raise ScenarioError(f"{where} must be a list of tables like "
                            "{{ metric = 'main.detected', op = '==', value = true }}")
    out = []
    for i, c in enumerate(data):
        chk = _table(f"{where}[{i}]", c, CHECK_KEYS, required=("metric",))
        if chk["value"] is None and not chk["ref"]:
            raise ScenarioError(f"{where}[{i}]: give either 'value' or 'ref'")
        out.append(chk)
    return out


def _validate_body(data: Mapping[str, Any], where: str) -> dict:
    out: dict[str, Any] = {}
    for sec in data:
        if sec not in TOP_LEVEL:
            raise ScenarioError(_unknown(where, "section", sec, TOP_LEVEL))
    for sec, keys in SCHEMA.items():
        raw = data.get(sec, {})
        if not isinstance(raw, Mapping):
            raise ScenarioError(f"[{sec}] must be a table, got {raw!r}")
        plain = {k: s for k, s in keys.items() if s.kind not in ("events", "checks")}
        for k in raw:
            if k not in keys:
                raise ScenarioError(_unknown(f"[{sec}]", "key", k, keys))
        table = _table(f"[{sec}]", {k: v for k, v in raw.items() if k in plain}, plain)
        for k, s in keys.items():
            if s.kind == "events":
                table[k] = _events(f"[{sec}] {k}", raw.get(k, []), table["kind"])
            elif s.kind == "checks":
                table[k] = _checks(f"[{sec}] {k}", raw.get(k, []))
        out[sec] = table
    _cross_checks(out, where)
    _check_record_size(out)
    if "threshold" in data.get("supervisor", {}) and out["thresholds"]["rule"] != "fixed":
        raise ScenarioError("[supervisor] threshold is used only with [thresholds] rule = "
                            "'fixed' (the default rule sets the thresholds from "
                            "false_alarm_per_hour on fault-free runs); add [thresholds] "
                            "rule = 'fixed' or remove the threshold")
    return out


RECORD_BYTES_PER_SAMPLE = 512
"""Memory per simulated sample of a run (time series of ~20 channels, the engine's
buffers and the saved copies: 64 float64 values), for the size guard."""


def _check_record_size(s: dict) -> None:
    """Refuse a run whose record cannot fit in memory (``[run] duration / dt`` samples)."""
    from .._validation import check_memory

    run = s["run"]
    n = run["duration"] / run["dt"]
    check_memory(int(n * RECORD_BYTES_PER_SAMPLE),
                 f"[run] duration = {run['duration']:g} s at dt = {run['dt']:g} s "
                 f"({n:.3g} samples)")


def _cross_checks(s: dict, where: str) -> None:
    plant, ctrl, fdi = s["plant"], s["controller"], s["fdi"]
    npairs = len(plant["pairs"]) or {"m1": 3, "m4": 3, "sysid6": 6}[plant["preset"]]
    if plant["source"] in ("plate", "modal-file"):
        from .structures import check_structure

        npairs = check_structure(s, where)
    if plant["source"] == "model-file" or s["identification"]["dataset"]:
        from .build import check_sysid_files  # identified model / recording of the user's

        npairs = check_sysid_files(s, where) or npairs
    if plant["source"] in ("identified", "lab"):
        npairs = len(s["identification"]["pairs"])
        for i, p in enumerate(s["identification"]["pairs"]):
            if not 1 <= p <= 6:
                raise ScenarioError(f"[identification] pairs[{i}] = {p}: must be 1..6 (the "
                                    "six identification pairs)")
    for i, a in enumerate(ctrl["monitored"]):
        if not 1 <= a <= npairs:
            raise ScenarioError(f"[controller] monitored[{i}] = {a}: must be 1..{npairs} "
                                f"(the plant has {npairs} actuators)")
    for i, e in enumerate(s["faults"]["events"]):
        if e["actuator"] > npairs:
            raise ScenarioError(f"[faults] events[{i}] actuator = {e['actuator']}: must be "
                                f"1..{npairs} (the plant has {npairs} actuators)")
    if plant["mismatch_mode"] > plant["n_modes"]:
        raise ScenarioError(f"[plant] mismatch_mode = {plant['mismatch_mode']}: must be "
                            f"0..n_modes = {plant['n_modes']}")
    for sec, d in (("controller", ctrl), ("fdi", fdi)):
        if d["design_modes"] > plant["n_modes"] and plant["source"] in ("beam", "plate"):
            raise ScenarioError(f"[{sec}] design_modes = {d['design_modes']}: must be 0..n_modes"
                                f" = {plant['n_modes']} (0 = same as the plant)")
    band = s["disturbance"]["band_hz"]
    if len(band) != 2 or not 0 <= band[0] < band[1]:
        raise ScenarioError(f"[disturbance] band_hz = {band}: must be [low, high] with "
                            "0 <= low < high")
    thr = s["supervisor"]["threshold"]
    if isinstance(thr, list) and len(thr) not in (1, len(ctrl["monitored"])):
        raise ScenarioError(f"[supervisor] threshold has {len(thr)} values: give one, or one "
                            f"per monitored actuator ({len(ctrl['monitored'])})")
    ev = fdi["eigenvalues"]
    if ev and len(ev) != len(ctrl["monitored"]):
        raise ScenarioError(f"[fdi] eigenvalues has {len(ev)} values: give one per monitored "
                            f"actuator ({len(ctrl['monitored'])}) or none")
    for i, e in enumerate(s["faults"]["events"]):
        if e["onset"] >= s["run"]["duration"]:
            raise ScenarioError(f"[faults] events[{i}] onset = {e['onset']}: must be before "
                                f"[run] duration = {s['run']['duration']}")


def merge(base: Mapping[str, Any], over: Mapping[str, Any]) -> dict:
    """Deep merge of ``over`` into a copy of ``base`` (tables merge, values replace)."""
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


@dataclass
class Scenario:
    """A validated scenario: the base settings, the variants and the source text."""

    name: str
    settings: dict
    variants: list[dict] = field(default_factory=list)  # each {name, description, settings}
    text: str = ""
    source: str = "<string>"
    raw: dict = field(default_factory=dict)

    @property
    def kind(self) -> str:
        return self.settings["study"]["kind"]

    @property
    def primary(self) -> dict:
        for v in self.variants:
            if v["primary"]:
                return v
        return self.variants[0]

    def with_seed(self, seed: int | None) -> Scenario:
        if seed is None:
            return self
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ScenarioError(f"seed = {seed!r}: must be an integer >= 0")
        out = copy.deepcopy(self)
        for st in [out.settings] + [v["settings"] for v in out.variants]:
            st["run"]["seed"] = seed
            st["identification"]["seed"] = -1  # derived from the run seed (build.identified)
        return out

    def quick(self) -> Scenario:
        """The ``--quick`` form: shorter records, fault times scaled alike."""
        out = copy.deepcopy(self)
        for v in out.variants:
            _quicken(v["settings"])
            _quick_ident(v["settings"])
        _quicken(out.settings)
        _quick_ident(out.settings)
        return out


def _quicken(s: dict) -> None:
    run = s["run"]
    qd = run["quick_duration"]
    if not qd or qd >= run["duration"]:
        return
    scale = qd / run["duration"]
    if run["quick_scale"]:
        for e in s["faults"]["events"]:
            e["onset"] *= scale
            if math.isfinite(e["clear"]):
                e["clear"] *= scale
        s["parametric"]["onset"] *= scale
        run["settle"] *= scale
    run["duration"] = qd


def _quick_ident(s: dict) -> None:
    s["identification"]["quick"] = True


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """Parse and validate scenario TOML ``text``."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: not valid TOML: {exc}") from None
    if not raw:
        raise ScenarioError(f"{source}: the scenario is empty (no section, no key); a scenario "
                            "names at least what it runs and what it claims (ftavc study NAME "
                            "--print shows a complete one)")
    where = source
    try:
        body = {k: v for k, v in raw.items() if k != "variant"}
        settings = _validate_body(body, where)
        variants_raw = raw.get("variant", [])
        if not isinstance(variants_raw, list):
            raise ScenarioError("[[variant]] must be an array of tables")
        variants = []
        seen = set()
        for i, v in enumerate(variants_raw):
            if not isinstance(v, Mapping):
                raise ScenarioError(f"[[variant]] {i}: must be a table")
            for k in v:
                if k not in VARIANT_KEYS:
                    raise ScenarioError(_unknown(f"[[variant]] {i}", "key", k, VARIANT_KEYS))
            name = v.get("name")
            if not isinstance(name, str) or not name or not all(
                c.isalnum() or c in "-_" for c in name
            ):
                raise ScenarioError(f"[[variant]] {i}: 'name' must be a non-empty string of "
                                    f"letters, digits, '-' or '_', got {name!r}")
            if name in seen:
                raise ScenarioError(f"[[variant]] {i}: duplicate name {name!r}")
            seen.add(name)
            over = v.get("set", {})
            if not isinstance(over, Mapping):
                raise ScenarioError(f"[[variant]] {name!r} set must be a table of overrides")
            if "variant" in over:
                raise ScenarioError(f"[[variant]] {name!r}: variants cannot nest")
            try:
                vs = _validate_body(merge(body, over), where)
            except ScenarioError as exc:
                raise ScenarioError(f"[[variant]] {name!r}: {exc}") from None
            primary = v.get("primary", False)
            if not isinstance(primary, bool):
                raise ScenarioError(f"[[variant]] {name!r} primary must be true or false")
            variants.append({"name": name, "description": str(v.get("description", "")),
                             "settings": vs, "primary": primary, "set": dict(over)})
        if not variants:
            variants = [{"name": "main", "description": "", "settings": copy.deepcopy(settings),
                         "primary": True, "set": {}}]
        if sum(v["primary"] for v in variants) > 1:
            raise ScenarioError("[[variant]]: at most one variant may be primary = true")
        names = {v["name"] for v in variants}
        for i, c in enumerate(settings["claim"]["checks"]):
            for path in (c["metric"], c["ref"]):
                head = path.split(".", 1)[0]
                if (path and "." in path and head not in names and head != "study"
                        and settings["study"]["kind"] == "ftc"):
                    raise ScenarioError(f"[claim] checks[{i}]: {path!r} names variant {head!r};"
                                        " variants: " + ", ".join(sorted(names)))
        check_metric_names(settings, names)
    except ScenarioError as exc:
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith(source) else f"{source}: {msg}") from None
    name = settings["study"]["name"] or Path(source).stem
    settings["study"]["name"] = name
    for v in variants:
        v["settings"]["study"]["name"] = name
    return Scenario(name=name, settings=settings, variants=variants, text=text, source=source,
                    raw=raw)



def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file."""
    p = Path(path)
    if p.is_dir():
        raise ScenarioError(f"scenario {str(p)!r} is a directory, not a .toml file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario {str(p)!r}: {exc.strerror}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"scenario {str(p)!r} is not a text (UTF-8 TOML) file: byte "
                            f"{exc.start} is 0x{data[exc.start]:02x}") from None
    if "\x00" in text:
        raise ScenarioError(f"scenario {str(p)!r} is not a text (TOML) file: it contains NUL "
                            f"bytes (first at byte {text.index(chr(0))})")
    return parse_scenario(text, source=str(p))
