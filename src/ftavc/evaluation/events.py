"""Figures of merit of a fault-tolerant run at the decision level (the declared mode).

Moved from ``ftavc.studies.events`` (which re-exports it). The primitives -- fault
event, alarm onset, first detection, false alarm -- are those of
:mod:`ftavc.simulation.detection` (re-exported here: this module is their public
home; they sit in the simulation layer because the simulator's results use them and
simulation must not import evaluation). Here they are applied to the bits of the fault
mode; :mod:`ftavc.evaluation.performance` applies them to thresholded residuals.

Everything here works on plain arrays as stored in ``timeseries.npz`` (``t``,
``mode``, ``mode_codes``/``mode_names``, ``fault_active``, ``fault_bits``,
``residual``, ``threshold``, ``y``), so a test can recompute a study's claim from the
files it wrote, independently of the objects that produced them.

Definitions
-----------
* A **fault event** is a rising edge of a column of ``fault_active`` (onset) up to its
  falling edge (clearance, ``inf`` if still active at the end).
* The fault is **detected** at the first sample at or after the onset, and before the
  clearance, at which the fault mode contains the fault's bit (``fault_bits``).
  ``isolated_as`` is the set of bits the mode gained at the first mode change after the
  onset (or the mode at onset if the bit was already set): correct isolation means it
  is exactly the fault's own bit.
* ``mode_after`` is the mode entered at that first mode change after the onset (``None``
  if the mode did not change before the clearance); ``mode_at_end`` the mode on the
  event's last sample (just before the clearance, or the run's final mode).
* **Recovery**: the first sample after the clearance at which the bit is clear again.
* Times and delays are on the sample grid (:func:`grid_time`: no float noise such as
  ``0.18000000000000002``); the exact sample indices are kept as ``onset_sample``,
  ``detection_sample``, ``clearance_sample`` (false alarms: ``sample``).
* A **false alarm** is a mode change that sets a bit whose fault is not active at that
  sample (after the start-up time ``settle``).
* **Switches**: number of samples at which the mode changes.
* The **expected mode sequence** is the sequence of distinct codes formed from the
  active faults' bits; ``mode_sequence_ok`` means the observed sequence of distinct
  modes equals it (no missed, extra or wrong switches, timing aside).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..simulation.detection import (
    _any_column,
    fault_free_mask,
    fault_intervals,
    first_flag,
    grid_time,
    held_alarm,
    mode_bits,
    onsets,
    wrong_onsets,
)

__all__ = ["code_name", "distinct_sequence", "evaluate_run", "fault_events",
           "fault_free_mask", "fault_intervals", "first_flag", "grid_time", "held_alarm",
           "mode_bits", "onsets", "wrong_onsets"]


def code_name(code: int, codes: Sequence[int], names: Sequence[str]) -> str:
    codes = [int(c) for c in codes]
    if int(code) in codes:
        return str(names[codes.index(int(code))])
    return f"code{int(code)}"


def distinct_sequence(codes: np.ndarray) -> list[int]:
    codes = np.asarray(codes)
    if codes.size == 0:
        return []
    keep = np.concatenate([[True], codes[1:] != codes[:-1]])
    return [int(c) for c in codes[keep]]


def fault_events(
    t: np.ndarray, fault_active: np.ndarray
) -> list[tuple[int, float, float, int, int]]:
    """``(column, onset, clearance, i_onset, i_clear)`` for every rising edge, in time order.

    ``i_clear`` is the sample index where the fault is gone (``len(t)`` if never).
    """
    n = len(t)
    out = []
    for j, a, b in fault_intervals(fault_active):
        clear = grid_time(t[b]) if b < n else math.inf
        out.append((j, grid_time(t[a]), clear, a, b))
    out.sort(key=lambda e: (e[1], e[0]))
    return out


def _bits_name(mask: int, bit_names: dict[int, str]) -> str:
    if mask == 0:
        return "none"
    return "+".join(bit_names.get(b, f"bit{b}") for b in range(mask.bit_length()) if mask >> b & 1)


def evaluate_run(
    t: np.ndarray,
    mode: np.ndarray,
    fault_active: np.ndarray,
    fault_bits: Sequence[int],
    fault_names: Sequence[str],
    mode_codes: Sequence[int],
    mode_names: Sequence[str],
    residual: np.ndarray | None = None,
    threshold: Sequence[float] | None = None,
    y: np.ndarray | None = None,
    settle: float = 0.0,
    bound: float = 1e3,
    samples: np.ndarray | None = None,
) -> dict:
    """Event table and scalar metrics of one run (see the module docstring).

    ``samples`` are the sample indices of the rows given (default ``0..N-1``; a run
    compressed to its change points passes the indices it kept, so ``*_sample`` stay
    indices of the full record).
    """
    t = np.asarray(t, float)
    idx = np.arange(len(t)) if samples is None else np.asarray(samples, np.int64)
    mode = np.asarray(mode).astype(np.int64)
    fa = np.asarray(fault_active, bool)
    if fa.ndim == 1:
        fa = fa[:, None]
    n = len(t)
    bits = [int(b) for b in fault_bits]
    bit_names = {b: str(fault_names[j]) for j, b in enumerate(bits)}
    masks = np.array([1 << b for b in bits], dtype=np.int64)

    n_bits = max([int(mode.max(initial=0)).bit_length(), 1] + [b + 1 for b in bits])
    flags = mode_bits(mode, n_bits)
    active = np.zeros((n, n_bits), bool)
    for j, b in enumerate(bits):
        active[:, b] = fa[:, j]
    events = [_event(t, idx, mode, flags, j, onset, clear, ia, ib, masks[j], bits[j],
                     str(fault_names[j]), bit_names, mode_codes, mode_names)
              for j, onset, clear, ia, ib in fault_events(t, fa)]

    # false alarms: bits set at a mode change while their fault is inactive (bits
    # outside the fault columns, e.g. an unmonitored actuator's, are always false)
    wrong = wrong_onsets(flags, active)
    weights = np.left_shift(1, np.arange(n_bits, dtype=np.int64))
    false_alarms = []
    for k in np.flatnonzero(_any_column(wrong)):
        if t[k] >= settle:
            mask = int(np.sum(weights[wrong[k]]))
            false_alarms.append({"time": grid_time(t[k]), "sample": int(idx[k]),
                                 "flagged": _bits_name(mask, bit_names)})
    change = np.flatnonzero(mode[1:] != mode[:-1]) + 1
    active_mask = np.zeros(n, np.int64)
    for j in range(fa.shape[1]):  # column by column (a sum over a short axis is slow)
        active_mask[fa[:, j]] |= masks[j]

    observed = distinct_sequence(mode)
    expected = distinct_sequence(active_mask)
    seq_names = [code_name(c, mode_codes, mode_names) for c in observed]
    exp_names = [_bits_name(c, bit_names) for c in expected]
    if set(bits) == set(range(len(bits))) and all(
        str(fault_names[j]) == f"u{b + 1}" for j, b in enumerate(bits)
    ):
        exp_names = [code_name(c, mode_codes, mode_names) for c in expected]
    delays = [e["detection_delay"] for e in events if e["detected"]]

    metrics: dict = {
        "events": len(events),
        "detected": bool(events) and all(e["detected"] for e in events),
        "isolated": bool(events) and all(e["isolated_correctly"] for e in events),
        "missed": sum(not e["detected"] for e in events),
        "max_detection_delay": max(delays) if delays else None,
        "mean_detection_delay": grid_time(np.mean(delays)) if delays else None,
        "false_alarms": len(false_alarms),
        "switches": int(change.size),
        "mode_sequence": seq_names,
        "expected_mode_sequence": exp_names,
        "mode_sequence_ok": observed == expected,
    }
    if y is not None:
        metrics.update(_signal_metrics(t, mode, np.asarray(y, float), settle, bound,
                                       mode_codes, mode_names))
    if residual is not None and threshold is not None and np.size(residual):
        r = np.abs(np.asarray(residual, float))
        if r.ndim == 1:
            r = r[:, None]
        thr = np.broadcast_to(np.asarray(threshold, float), (r.shape[1],))
        # fault-free part: after the start-up, before the first fault (residual
        # transients after a clearance are not "nominal")
        first = min((e["onset"] for e in events), default=math.inf)
        nominal = (t >= settle) & (t < first)
        if nominal.any():
            metrics["nominal_residual_peak_ratio"] = float(np.max(r[nominal] / thr[None, :]))
        metrics["cross_talk"] = _cross_talk(t, r, fa, events)
    return {"events": events, "false_alarm_list": false_alarms, "metrics": metrics}


def _event(t, idx, mode, flags, j, onset, clear, ia, ib, m, bit, name, bit_names, mode_codes,
           mode_names) -> dict:
    """One fault event's entry: detection, isolation (the bits gained at the first mode
    change after the onset), mode after it, recovery after the clearance."""
    n = len(t)
    i_det = first_flag(flags[:, bit], ia, ib)
    ev: dict = {"fault": name, "column": j, "onset": onset, "onset_sample": int(idx[ia]),
                "clearance": None if math.isinf(clear) else clear,
                "clearance_sample": int(idx[ib]) if ib < n else None}
    if i_det is not None:
        ev["detected"] = True
        ev["detection_time"] = grid_time(t[i_det])
        ev["detection_delay"] = grid_time(t[i_det] - t[ia])
        ev["detection_sample"] = int(idx[i_det])
    else:
        ev["detected"] = False
        ev["detection_time"] = None
        ev["detection_delay"] = None
        ev["detection_sample"] = None
    before = int(mode[ia - 1]) if ia > 0 else 0
    ch = np.flatnonzero(mode[ia:ib] != before)
    ev["flagged_before_onset"] = bool(ia > 0 and before & m)
    if ev["flagged_before_onset"]:
        gained = 0  # a false alarm already flagged it: no isolation can be credited
    elif ch.size:
        k = ia + int(ch[0])
        gained = int(mode[k]) & ~before
    else:
        gained = 0
    ev["isolated_as"] = (_bits_name(int(gained), bit_names) if gained else
                         "(already flagged)" if ev["flagged_before_onset"] else None)
    ev["isolated_correctly"] = bool(gained == m)
    # the mode entered at the first mode change after the onset (the supervisor's answer
    # to this event; None if it never changed before the clearance), and the mode on the
    # event's last sample (just before the clearance, or at the end of the run)
    ev["mode_after"] = (code_name(int(mode[ia + int(ch[0])]), mode_codes, mode_names)
                        if ch.size else None)
    ev["mode_at_end"] = (code_name(int(mode[ib - 1]), mode_codes, mode_names)
                         if ib > ia else None)
    if ib < n:
        rel = np.flatnonzero((mode[ib:] & m) == 0)
        ev["recovered"] = bool(rel.size)
        ev["recovery_time"] = grid_time(t[ib + int(rel[0])]) if rel.size else None
        ev["recovery_delay"] = (grid_time(t[ib + int(rel[0])] - t[ib]) if rel.size else None)
    return ev


def _signal_metrics(t, mode, y, settle, bound, mode_codes, mode_names) -> dict:
    """Boundedness, peak and RMS of the sensor signals (RMS of y1 per fault mode)."""
    metrics: dict = {}
    y = np.asarray(y, float)
    finite = bool(np.all(np.isfinite(y)))
    peak = float(np.max(np.abs(y))) if finite and y.size else math.inf
    metrics["bounded"] = finite and peak < bound
    metrics["y_peak"] = peak
    metrics["y_rms"] = float(np.sqrt(np.mean(y ** 2))) if finite and y.size else math.inf
    if finite and y.size:
        seg_rms = {}
        for c in np.unique(mode):
            sel = (mode == c) & (t >= settle)
            if sel.sum() > 10:
                seg_rms[code_name(int(c), mode_codes, mode_names)] = float(
                    np.sqrt(np.mean(y[sel, 0] ** 2)))
        metrics["y1_rms_by_mode"] = seg_rms
    return metrics


def _cross_talk(t, r, fa, events) -> float | None:
    """Largest steady-state ratio rms(r_other) / rms(r_faulted) over single-fault windows.

    For every event, the window runs from its onset to the next change of any fault
    column (or its clearance); the second half of it is taken as steady state, and the
    other columns whose faults are inactive there are compared with the faulted one.
    """
    if not events:
        return None
    changes = sorted({float(t[0]), float(t[-1])} | {e["onset"] for e in events} |
                     {e["clearance"] for e in events if e["clearance"] is not None})
    worst = None
    for e in events:
        col = e["column"]
        end = min(c for c in changes if c > e["onset"]) if any(
            c > e["onset"] for c in changes) else float(t[-1])
        sel = (t >= e["onset"] + 0.5 * (end - e["onset"])) & (t < end)
        if sel.sum() < 5:
            continue
        ref = np.sqrt(np.mean(r[sel, col] ** 2))
        if ref <= 0:
            continue
        for k in range(r.shape[1]):
            if k == col or fa[sel, k].any():
                continue
            ratio = float(np.sqrt(np.mean(r[sel, k] ** 2)) / ref)
            worst = ratio if worst is None else max(worst, ratio)
    return worst
