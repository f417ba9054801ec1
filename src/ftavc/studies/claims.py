"""Checking a study's claim against the metrics it measured.

A check names a metric by path: ``"<variant>.<metric>"`` (a run's metric, e.g.
``"main.mode_sequence_ok"``, ``"bj-mismatch.cross_talk"``), ``"study.<metric>"`` (a
study-level figure of merit), or a bare ``"<metric>"`` (study level first, then the
primary run). Nested entries use more dots (``"main.y1_rms_by_mode.none"``). The
measured value is compared with ``value`` or with ``factor * <ref metric>``; a metric
that was not measured (``None``) fails the check and the report says so.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Mapping
from typing import Any

__all__ = ["resolve", "check_claims"]

OPS = {"==": operator.eq, "!=": operator.ne, "<": operator.lt, "<=": operator.le,
       ">": operator.gt, ">=": operator.ge}

_MISSING = object()


def _walk(d: Any, parts: list[str]) -> Any:
    for p in parts:
        if isinstance(d, Mapping) and p in d:
            d = d[p]
        else:
            return _MISSING
    return d


def resolve(path: str, runs: Mapping[str, Mapping], study: Mapping, primary: str) -> Any:
    """Value of a metric path (see module docstring); ``_MISSING`` if absent."""
    parts = path.split(".")
    if parts[0] == "study":
        return _walk(study, parts[1:])
    if parts[0] in runs and len(parts) > 1:
        return _run_value(runs[parts[0]], parts[1:])
    v = _walk(study, parts)
    if v is _MISSING and primary in runs:
        v = _run_value(runs[primary], parts)
    return v


def _run_value(run: Mapping, parts: list[str]) -> Any:
    v = _walk(run.get("metrics", {}), parts)
    return _walk(run, parts) if v is _MISSING else v


def _compare(measured: Any, op: str, required: Any) -> bool:
    if isinstance(measured, float) and math.isnan(measured):
        return False
    if op in ("==", "!="):
        if isinstance(measured, list | tuple) and isinstance(required, list | tuple):
            eq = [str(x) for x in measured] == [str(x) for x in required]
        elif isinstance(measured, bool | str) or isinstance(required, bool | str):
            eq = measured == required
        else:
            eq = math.isclose(float(measured), float(required), rel_tol=1e-12, abs_tol=0.0)
        return eq if op == "==" else not eq
    return bool(OPS[op](float(measured), float(required)))


def check_claims(checks: list[Mapping[str, Any]], runs: Mapping[str, Mapping],
                 study: Mapping, primary: str) -> list[dict]:
    """Evaluate every check; each result has measured, required, passed and why."""
    out = []
    for c in checks:
        measured = resolve(c["metric"], runs, study, primary)
        res: dict[str, Any] = {"metric": c["metric"], "op": c["op"], "why": c.get("why", ""),
                               "deviation": c.get("deviation", "")}
        if c.get("ref"):
            ref = resolve(c["ref"], runs, study, primary)
            if ref is _MISSING or ref is None:
                res.update(measured=None if measured is _MISSING else measured,
                           required=None, passed=False,
                           why=f"{c['ref']} was not measured. " + res["why"])
                out.append(res)
                continue
            factor = c.get("factor", 1.0)
            required = ref * factor if factor != 1.0 else ref
            res["required"] = required
            res["required_from"] = (f"{factor:g} x {c['ref']}" if factor != 1.0 else c["ref"])
        else:
            required = c["value"]
            res["required"] = required
        if measured is _MISSING or measured is None:
            res.update(measured=None, passed=False,
                       why=f"{c['metric']} was not measured. " + res["why"])
            out.append(res)
            continue
        res["measured"] = measured
        try:
            res["passed"] = _compare(measured, c["op"], required)
        except (TypeError, ValueError):
            res["passed"] = False
            res["why"] = (f"cannot compare {measured!r} {c['op']} {required!r}. "
                          + res["why"])
        out.append(res)
    return out
