"""The scenario schema as data: every section's keys (:class:`Key`: type, default,
allowed values, meaning), the fault-event, check and variant keys.

Read by the loader (:mod:`ftavc.studies.schema`), which validates a scenario file
against these tables, and by the documentation tests (every key documented).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = ["CHECK_KEYS", "EVENT_KEYS", "INF", "Key", "SCHEMA", "TOP_LEVEL", "VARIANT_KEYS"]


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
        "disturbance_band_hz": Key("float", 0.0, "SOF with x0 = disturbance: band-limited "
                                   "criterion, white noise through a 2nd-order Butterworth "
                                   "at this corner (Hz) into d (0 = white disturbance)",
                                   min=0.0),
        "sensor_noise": Key("auto|float|floats", "auto", "SOF: sensor-noise RMS (one, or "
                            "one per sensor) in the design criterion, u = -K (y + v); \"auto\" "
                            "= 1e-3 of each sensor's open-loop RMS for discrete designs "
                            "(noise-free continuous ones), \"none\" or 0 = noise-free; not "
                            "the H2 noise_weight", min=0.0),
        "noise_band_hz": Key("float", 0.0, "SOF: first-order bandwidth of that noise (Hz; "
                             "required for continuous designs, 0 = white at the sample rate)",
                             min=0.0),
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
        "bj_bank": Key("bool", True, "Beard-Jones with a system library (one filter per "
                       "case, swapped at each switch); false = one nominal filter (Fig. 6-5)"),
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
    "rls": {  # kind "parametric" (ftavc.studies.parametric_extras.estimator_comparison)
        "estimator": Key("str", "modal", "RLS of eq. 6-8: 'modal' (2 parameters per mode, "
                         "per-mode regression, the study's loop) or 'partial-fraction' (eq. "
                         "6-5 with known numerators, 2 n_modes parameters, recursive "
                         "prediction error; run next to 'modal' on an n_modes-mode beam)",
                         choices=("modal", "partial-fraction")),
        "n_modes": Key("int", 10, "partial-fraction: modes estimated (2 n_modes parameters; "
                       "10 = the dissertation's 20)", min=1, max=40),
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
