"""Campaigns: the per-run evaluation of a faulty run and the statistics over many runs.

A campaign (``ftavc campaign``, :mod:`ftavc.studies.campaign`) freezes thresholds from
fault-free calibration runs and then simulates many faulty runs, each with its own
seed. This module turns each faulty run's arrays into one small *row*
(:func:`evaluate_faulty_run`) and the rows into ``campaign.json``
(:func:`summarise_rows`), the ROC table (:func:`roc_rows`) and the confusion matrix
(:func:`confusion`). Two levels, both with the definitions of
:mod:`ftavc.simulation.detection`:

* **decision level** (what the fault-tolerant loop does): detection, isolation, delay,
  false alarms and switches of the supervisor's declared mode, exactly as a study
  measures them (:func:`ftavc.evaluation.events.evaluate_run`). ``campaign.json``
  reports these.
* **residual level** (ROC): the recorded continuous residuals thresholded at
  ``scale x threshold`` for many scales at once (:func:`~.performance.threshold_sweep`,
  debounce = the supervisor's). The loop itself ran at the frozen thresholds, so the
  ROC is that of the detector on the recorded residuals, not of re-run loops.

Intervals: Wilson (95 %) for rates over events, exact Poisson (Garwood, 95 %) for
false alarms per hour.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .events import evaluate_run
from .performance import SweepCounts, threshold_sweep
from .runs import HOUR, Run
from .stats import poisson_interval, poisson_upper, wilson_interval

__all__ = ["change_points", "check_campaign", "confusion", "evaluate_faulty_run",
           "roc_rows", "summarise_rows"]


def evaluate_faulty_run(arrays: Mapping[str, Any], scales: Sequence[float], *,
                        settle: float = 0.0, min_duration: float = 0.0) -> dict:
    """One faulty run -> row (decision-level figures and residual-level sweep counts).

    ``arrays``: ``t, mode, mode_codes, mode_names, fault_active, fault_names, fault_bits,
    residual, threshold, bounded`` (as a study's ``timeseries.npz`` plus the simulator's
    boundedness).
    """
    t = np.asarray(arrays["t"], float)
    names = [str(x) for x in arrays["fault_names"]]
    fact = np.asarray(arrays["fault_active"], bool)
    keep = change_points(arrays["mode"], fact)
    ev = evaluate_run(t[keep], np.asarray(arrays["mode"])[keep], fact[keep],
                      arrays["fault_bits"], names, arrays["mode_codes"], arrays["mode_names"],
                      settle=settle, samples=keep)
    per: dict[str, dict] = {n: {"events": 0, "detected": 0, "isolated": 0, "delays": [],
                                "declared": []} for n in names}
    for e in ev["events"]:
        p = per[e["fault"]]
        p["events"] += 1
        p["detected"] += int(e["detected"])
        p["isolated"] += int(e["isolated_correctly"])
        if e["detected"]:
            p["delays"].append(float(e["detection_delay"]))
        p["declared"].append("missed" if not e["detected"] else
                             str(e["isolated_as"] or "(unchanged)"))
    run = Run(t, np.asarray(arrays["residual"], float), fact)  # engine output: checked
    sw = threshold_sweep(run, arrays["threshold"], scales, min_duration=min_duration,
                         settle=settle, cross_alarms=False)
    m = ev["metrics"]
    return {
        "faults": per,
        "false_alarms": int(m["false_alarms"]),
        "switches": int(m["switches"]),
        "bounded": bool(arrays.get("bounded", True)),
        "exposure_s": float(max(t[-1] - max(settle, t[0]), 0.0)) if t.size else 0.0,
        "roc": {"n_events": sw.n_events.tolist(), "n_detected": sw.n_detected.tolist(),
                "n_isolated": sw.n_isolated.tolist(), "false_alarms": sw.false_alarms.tolist(),
                "free_samples": sw.free_samples, "dt": sw.dt},
    }


def change_points(mode: Any, fault_active: np.ndarray) -> np.ndarray:
    """Indices of the first sample, every sample where the mode or a fault column
    changes, and the last sample. The decision-level evaluation
    (:func:`~ftavc.evaluation.events.evaluate_run` without residuals) depends on the
    run only through these samples -- the mode and the faults are constant in between,
    so every detection, isolation, false alarm and switch happens at one of them -- so
    evaluating the compressed run gives the same events and metrics (tested) at a
    fraction of the cost (a 10-s run at 5 kHz has a handful of change points)."""
    m = np.asarray(mode)
    fa = np.asarray(fault_active, bool)
    fa = fa[:, None] if fa.ndim == 1 else fa
    ch = m[1:] != m[:-1]
    for j in range(fa.shape[1]):
        ch |= fa[1:, j] != fa[:-1, j]
    idx = np.flatnonzero(ch) + 1
    return np.unique(np.r_[0, idx, max(m.size - 1, 0)]) if m.size else idx


def _ci(pair: tuple[float, float]) -> list[float]:
    return [float(pair[0]), float(pair[1])]


def summarise_rows(rows: Sequence[Mapping], fault_names: Sequence[str], *,
                   calibration_runs: int, target: float, thresholds: Sequence[float],
                   workers: int, seed: int) -> dict:
    """``campaign.json`` (the keys of issue 16) from the faulty runs' rows."""
    faults: dict[str, dict] = {}
    for name in fault_names:
        n = d = q = 0
        delays: list[float] = []
        for r in rows:
            p = r["faults"].get(name)
            if p is None:
                continue
            n += p["events"]
            d += p["detected"]
            q += p["isolated"]
            delays += p["delays"]
        if n == 0:
            continue
        dl = np.asarray(delays, float)
        faults[name] = {
            "runs": int(n),
            "detection_rate": d / n, "detection_rate_ci": _ci(wilson_interval(d, n)),
            "isolation_rate": q / n, "isolation_rate_ci": _ci(wilson_interval(q, n)),
            "delay_median_s": float(np.median(dl)) if dl.size else None,
            "delay_p95_s": float(np.percentile(dl, 95)) if dl.size else None,
        }
    n_fa = sum(int(r["false_alarms"]) for r in rows)
    hours = sum(float(r["exposure_s"]) for r in rows) / HOUR
    sw = np.array([int(r["switches"]) for r in rows], int)
    hist = {str(int(v)): int(c) for v, c in zip(*np.unique(sw, return_counts=True))}
    return {
        "runs": len(rows),
        "calibration_runs": int(calibration_runs),
        "false_alarm_target_per_hour": float(target),
        "thresholds": [float(x) for x in thresholds],
        "faults": faults,
        "false_alarms_per_hour": n_fa / hours if hours > 0 else None,
        "false_alarms_per_hour_ci": _ci(poisson_interval(n_fa, hours)) if hours > 0 else None,
        "switches_per_run": {"mean": float(sw.mean()) if sw.size else None,
                             "median": float(np.median(sw)) if sw.size else None,
                             "max": int(sw.max()) if sw.size else None, "histogram": hist},
        "bounded_fraction": (float(np.mean([bool(r["bounded"]) for r in rows]))
                             if rows else None),
        "workers": int(workers),
        "seed": int(seed),
    }


def _sweep_total(rows: Sequence[Mapping]) -> SweepCounts:
    tot = None
    for r in rows:
        c = r["roc"]
        part = SweepCounts(np.asarray(c["n_events"]), np.asarray(c["n_detected"]),
                           np.asarray(c["n_isolated"]), np.asarray(c["false_alarms"]),
                           np.zeros_like(np.asarray(c["false_alarms"])), [],
                           int(c["free_samples"]), float(c["dt"]))
        tot = part if tot is None else SweepCounts(
            tot.n_events + part.n_events, tot.n_detected + part.n_detected,
            tot.n_isolated + part.n_isolated, tot.false_alarms + part.false_alarms,
            tot.cross_alarms, [], tot.free_samples + part.free_samples, tot.dt)
    return tot  # type: ignore[return-value]


def roc_rows(rows: Sequence[Mapping], fault_names: Sequence[str], thresholds: Sequence[float],
             scales: Sequence[float]) -> list[dict]:
    """One ROC point per scale: thresholds, residual-level false alarms per hour (with the
    95 % upper bound) and detection / isolation rate per fault."""
    tot = _sweep_total(rows)
    hours = tot.free_samples * tot.dt / HOUR
    nfa = tot.false_alarms.sum(axis=0)
    out = []
    for i, s in enumerate(scales):
        row: dict[str, Any] = {"scale": float(s)}
        for j, nm in enumerate(fault_names):
            row[f"threshold_{nm}"] = float(s * thresholds[j])
        row["false_alarms"] = int(nfa[i])
        row["fault_free_hours"] = hours
        row["false_alarms_per_hour"] = nfa[i] / hours if hours > 0 else math.nan
        row["false_alarms_per_hour_upper95"] = (poisson_upper(int(nfa[i])) / hours
                                                if hours > 0 else math.nan)
        for j, nm in enumerate(fault_names):
            n = int(tot.n_events[j])
            row[f"detection_rate_{nm}"] = tot.n_detected[j, i] / n if n else math.nan
            row[f"isolation_rate_{nm}"] = tot.n_isolated[j, i] / n if n else math.nan
        out.append(row)
    return out


def confusion(rows: Sequence[Mapping], fault_names: Sequence[str]) -> dict[str, dict[str, int]]:
    """Events per (true fault, declared mode at isolation; ``missed`` if never detected)."""
    out: dict[str, dict[str, int]] = {n: {} for n in fault_names}
    for r in rows:
        for name, p in r["faults"].items():
            for dec in p["declared"]:
                key = str(dec)
                out[name][key] = out[name].get(key, 0) + 1
    return {k: dict(sorted(v.items())) for k, v in out.items() if v}


def _walk(d: Any, path: str) -> Any:
    for part in path.split("."):
        if isinstance(d, Mapping) and part in d:
            d = d[part]
        elif isinstance(d, list) and part.isdigit() and int(part) < len(d):
            d = d[int(part)]
        else:
            return None
    return d


_OPS = {"==": lambda a, b: a == b, "!=": lambda a, b: a != b, "<": lambda a, b: a < b,
        "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b}


def check_campaign(checks: Sequence[Mapping], campaign: Mapping) -> list[dict]:
    """Evaluate ``[campaign] checks`` (``metric`` paths into ``campaign.json``, numeric
    list indices allowed: ``faults.u1.isolation_rate_ci.0``)."""
    out = []
    for c in checks:
        measured = _walk(campaign, c["metric"])
        required = c.get("value")
        if c.get("ref"):
            ref = _walk(campaign, c["ref"])
            required = None if ref is None else c.get("factor", 1.0) * ref
        ok = False
        if measured is not None and required is not None:
            try:
                ok = bool(_OPS[c.get("op", "==")](measured, required))
            except TypeError:
                ok = False
        out.append({"metric": c["metric"], "op": c.get("op", "=="), "required": required,
                    "measured": measured, "passed": ok, "why": c.get("why", "")})
    return out
