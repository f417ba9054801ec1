"""Self-contained ``report.html`` of a study, written to be read top-down.

Order of the page: title and one-line facts; the verdict banner (green PASS, amber
DEVIATION, red FAIL: ``summary["claim"]["verdict"]``, else ``passed``); a table of
contents when the study has several runs; the claim checks; the figures (an optional
supervisor-automaton diagram first, then the study's figures, then each run's time
history); the key figures of merit in compact tables with units (4 significant digits,
delays in ms, thresholds in fault units, complex numbers as ``a ± bj``); notes; and, at
the end, collapsed (``<details>``), the design record of every run and the scenario. The
full numbers are in ``summary.json`` next to the page (linked, not copied into it).
Nothing in the page depends on the wall clock: the same summary gives the same bytes.
"""

from __future__ import annotations

import base64
import html
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .outputs import jsonable

__all__ = ["write_report", "render_report", "fmt_value", "unit_of", "verdict_of"]

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1040px;
margin:2em auto;padding:0 1em;color:#222;line-height:1.45}
h1{font-size:1.5em;margin-bottom:.2em} h2{font-size:1.2em;border-bottom:1px solid #ddd;
padding-bottom:.2em;margin-top:1.8em} h3{font-size:1.05em;margin-top:1.3em}
table{border-collapse:collapse;margin:.5em 0;font-size:.88em}
td,th{border:1px solid #ddd;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f5f5f5} td.num{text-align:right;font-variant-numeric:tabular-nums;
white-space:nowrap} td p{margin:.1em 0}
.badge{color:#fff;padding:.1em .5em;border-radius:3px;font-weight:600;white-space:nowrap}
.badge.pass,.banner.pass{background:#1a7f37} .badge.fail,.banner.fail{background:#cf222e}
.badge.deviation,.banner.deviation{background:#bf8700}
.banner{display:block;color:#fff;padding:.8em 1em;border-radius:4px;margin:1em 0;
font-size:1.05em} .banner p{margin:.3em 0 0 0;font-size:.92em}
.dev{color:#7a5300} pre{background:#f6f8fa;padding:.8em;overflow-x:auto;font-size:.82em;
border-radius:4px} figure{margin:1em 0} figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.85em;color:#555} .muted{color:#666;font-size:.9em}
table.checks{width:100%} table.checks td:nth-child(5){width:48%}
details{margin:.6em 0;border:1px solid #ddd;border-radius:4px;padding:.4em .8em}
summary{cursor:pointer;font-weight:600} code{font-size:.92em}
nav{background:#f6f8fa;border-radius:4px;padding:.5em 1em;font-size:.92em}
nav ul{list-style:none;padding:0;margin:0;display:inline} nav li{display:inline}
nav>ul>li{margin-right:1.2em} nav li li:not(:last-child)::after{content:", "}
nav li ul::before{content:" ("} nav li ul::after{content:")"}
"""

VERDICT_TEXT = {"PASS": "the claim holds: every check passed",
                "DEVIATION": "the claim holds except for declared deviations from the "
                             "dissertation",
                "FAIL": "an undeclared check failed"}

_UNITLESS = {"ratio", "cos", "count", "rank", "states", "iterations", "switches", "events",
             "missed", "alarms", "talk", "gradient", "cond", "norm", "invariance", "riccati",
             "radius", "ok", "augmented", "discrete"}
_TIME = {"delay", "time", "onset", "clearance", "clear", "settle", "duration", "dwell",
         "debounce", "s"}

#: Readable names of the most common figures of merit (others: underscores -> spaces).
GLOSSARY = {
    "frf_rms_d_y1": "band RMS of |d -> y1|",
    "attenuation_db": "band attenuation d -> y1 against open loop",
    "frf_order_ok": "attenuation ordered as the dissertation",
    "reconfiguration_gain_db": "band gain of the fault mode's own controller over the "
                               "nominal one with the actuators lost, d -> all sensors",
    "reconfiguration_gain_y1_db": "the same band gain on d -> y1 only",
    "y_peak": "sensor peak", "y_rms": "sensor RMS", "y1_rms_by_mode": "y1 RMS by mode",
    "max_spectral_radius": "largest spectral radius (simulator)",
    "model_D_norm": "design model |D| (u columns)",
}


def _esc(x: Any) -> str:
    return html.escape(str(x), quote=True)


def unit_of(key: str) -> str | None:
    """Unit of a metric from its name (``max_detection_delay`` -> ``s``), or ``None``."""
    leaf = str(key).rsplit(".", 1)[-1].lower()
    tok = set(leaf.split("_"))
    last = leaf.split("_")[-1]
    if tok & _UNITLESS:
        return None
    if tok & (_TIME - {"s"}) or last == "s":
        return "s"
    if last == "hz" or tok & {"frequency", "frequencies"}:
        return "Hz"
    if "db" in tok or "attenuation" in tok:
        return "dB"
    if tok & {"pct", "percent", "fit"}:
        return "%"
    if tok & {"threshold", "thresholds", "residual"} or {"calibration", "peak"} <= tok:
        return "fault units"
    if "frf" in tok:
        return "V/V"
    if tok & {"rms", "peak", "noise"} and any(re.fullmatch(r"y\d*|sensor", t) for t in tok):
        return "V"
    if {"real", "part"} <= tok:
        return "1/s"
    return None


def display_unit(key: str, values: Sequence[Any]) -> tuple[str | None, float]:
    """Unit to show for ``key`` and the factor to apply: delays below 1 s in ms; no unit
    for yes/no and text values."""
    flat = [x for x in values if x is not None]
    if flat and all(isinstance(x, bool | str) for x in flat):
        return None, 1.0
    return _scaled(unit_of(key), values, delay="delay" in str(key).rsplit(".", 1)[-1])


def _is_complex(v: Any) -> bool:
    return isinstance(v, Mapping) and set(v) == {"re", "im"}


def _num(x: float, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits, no float noise (``0.0154``, ``2.003e-13``)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "&mdash;"
    if x == 0:
        return "0"
    a = abs(x)
    if 1e-3 <= a < 1e5:
        return f"{x:.{digits}g}"
    m, e = f"{x:.{digits - 1}e}".split("e")
    m = m.rstrip("0").rstrip(".")
    return f"{m}&times;10<sup>{int(e)}</sup>"


def _complex(re_: float | None, im: float | None, pm: bool = False) -> str:
    """``a + bj`` (``a ± bj`` when ``pm``: a conjugate pair)."""
    re_ = 0.0 if re_ is None else float(re_)
    im = 0.0 if im is None else float(im)
    if im == 0 or abs(im) < 1e-12 * max(abs(re_), 1e-300):
        return _num(re_)
    sign = "&plusmn;" if pm else ("+" if im > 0 else "&minus;")
    return f"{_num(re_)} {sign} {_num(abs(im))}j"


def _complex_list(v: Sequence[Mapping]) -> str:
    """A list of complex numbers, each conjugate pair once as ``a ± bj``."""
    out, used = [], [False] * len(v)
    for i, z in enumerate(v):
        if used[i]:
            continue
        pair = False
        for j in range(i + 1, len(v)):
            w = v[j]
            if (not used[j] and z["im"] and w["re"] == z["re"] and w["im"] == -z["im"]):
                used[j] = pair = True
                break
        out.append(_complex(z["re"], z["im"], pm=pair))
    return ", ".join(out)


def _scaled(unit: str | None, values: Sequence[Any],
            delay: bool = False) -> tuple[str | None, float]:
    """Display unit and factor: delays (``delay``) below one second in ms."""
    nums = [abs(x) for x in values if isinstance(x, int | float) and not isinstance(x, bool)
            and x is not None and math.isfinite(x)]
    if delay and unit == "s" and nums and max(nums) < 1.0:
        return "ms", 1e3
    return unit, 1.0


def fmt_value(v: Any, unit: str | None = None, with_unit: bool = True, limit: int = 12,
              ms: bool = False, arrows: bool = True) -> str:
    """HTML of a value: numbers to 4 significant digits with ``unit``, complex as
    ``a ± bj``, booleans as yes/no, mode sequences with arrows, short lists inline."""
    if v is None:
        return "&mdash;"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if _is_complex(v):
        return _complex(v["re"], v["im"])
    if isinstance(v, int | float):
        u, k = _scaled(unit, [v], delay=ms)
        txt = str(v) if isinstance(v, int) and k == 1 else _num(v * k)
        return f"{txt}&nbsp;{_esc(u)}" if (u and with_unit) else txt
    if isinstance(v, str):
        return _esc(v)
    if isinstance(v, list | tuple):
        if not v:
            return "none"
        if all(isinstance(x, str) for x in v):  # a sequence (of modes) reads with arrows
            return (" &rarr; " if arrows else ", ").join(_esc(x) for x in v)
        if all(_is_complex(x) for x in v):
            return _complex_list(v[:limit]) + (f", &hellip; ({len(v)} in all)"
                                               if len(v) > limit else "")
        if all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
            u, k = _scaled(unit, v, delay=ms)
            body = ", ".join(_num(x * k) if x is not None else "&mdash;" for x in v[:limit])
            more = f", &hellip; ({len(v)} in all)" if len(v) > limit else ""
            return body + more + (f"&nbsp;{_esc(u)}" if (u and with_unit) else "")
        if all(_scalar_map(x) for x in v) and len({tuple(x) for x in v}) == 1:
            return _records_table(v[:limit]) + (f"<p class='muted'>&hellip; {len(v)} rows in "
                                                 "all</p>" if len(v) > limit else "")
        sep = "<br>" if any(isinstance(x, Mapping) for x in v) else ", "
        return sep.join(fmt_value(x, unit, with_unit, limit) for x in v[:limit])
    if isinstance(v, Mapping):
        return "<br>".join(f"{_esc(_words(k))}: {fmt_value(x, unit_of(k) or unit)}"
                           for k, x in v.items())
    return _esc(v)


def _records_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Rows with the same keys (e.g. identified peaks) as a small table, units in the head."""
    cols = list(rows[0])
    head = "".join(f"<th>{_esc(_words(c))}" + (f" ({_esc(unit_of(c))})" if unit_of(c) else "")
                   + "</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td class='num'>{fmt_value(r.get(c), with_unit=False)}"
                                    "</td>" for c in cols) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


_UNIT_TOKENS = {"db": "dB", "pct": "%", "percent": "%"}  # dropped anywhere in a label
_UNIT_LAST = {"hz": "Hz", "s": "s"}  # dropped as the last word of a label


def _words(key: str) -> str:
    """Readable label of ``key``; a unit word the unit column (or head) gives is dropped
    (``reconfiguration_gain_min_db`` -> "reconfiguration gain min", unit dB)."""
    if str(key) in GLOSSARY:
        return GLOSSARY[str(key)]
    tok = str(key).split("_")
    unit = unit_of(str(key))
    kept = [t for t in tok if _UNIT_TOKENS.get(t.lower()) != unit or unit is None]
    if len(kept) > 1 and unit is not None and _UNIT_LAST.get(kept[-1].lower()) == unit:
        kept = kept[:-1]
    return " ".join(kept or tok)


def eigenvalue_unit(discrete: bool | None) -> str | None:
    """Unit of eigenvalues: ``1/s`` (continuous time) or none (z-plane; unknown: None)."""
    return None if discrete is None else ("z-plane, no unit" if discrete else "1/s")


def _eig_key(key: str) -> bool:
    return "eigenvalues" in str(key).rsplit(".", 1)[-1].lower()


def _sentence(text: str | None) -> str:
    """``text`` as a sentence: first letter capital, final full stop."""
    t = " ".join(str(text or "").split())
    if not t:
        return ""
    t = t[0].upper() + t[1:]
    return t if t[-1] in ".!?" else t + "."


def verdict_of(claim: Mapping[str, Any]) -> str:
    """``PASS`` / ``DEVIATION`` / ``FAIL`` from ``claim["verdict"]``, else from ``passed``."""
    v = str(claim.get("verdict") or "").upper()
    if v in VERDICT_TEXT:
        return v
    return "PASS" if claim.get("passed") else "FAIL"


def _img(path: Path, caption: str, anchor: str | None = None) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    ident = f" id='{_esc(anchor)}'" if anchor else ""
    cap = _sentence(caption)
    mime = "image/svg+xml" if Path(path).suffix.lower() == ".svg" else "image/png"
    return (f"<figure{ident}><img alt='{_esc(cap)}' src='data:{mime};base64,{data}'>"
            f"<figcaption>{_esc(cap)}</figcaption></figure>")


def _anchor(prefix: str, name: str) -> str:
    return prefix + "-" + re.sub(r"[^A-Za-z0-9_-]+", "-", str(name))


def _head(s: Mapping[str, Any]) -> list[str]:
    facts = [f"study <b>{_esc(s.get('study'))}</b>", f"seed {_esc(s.get('seed'))}",
             ("quick run (--quick: " + "; ".join(s.get("quick_changes") or ["shortened"])
              + ")") if s.get("quick") else "full run",
             f"ftavc {_esc(s.get('ftavc_version'))}"]
    if s.get("figures"):
        facts.append("dissertation figures " + _esc(", ".join(s["figures"])))
    if s.get("scenario_file"):
        facts.append(f"scenario <code>{_esc(s['scenario_file'])}</code>")
    out = [f"<h1>{_esc(s.get('title') or s.get('study'))}</h1>",
           f"<p class='muted'>{' &middot; '.join(facts)}</p>"]
    if s.get("derived_from"):
        keys = s.get("edited_keys") or []
        edited = (" (edited: " + ", ".join(f"<code>{_esc(k)}</code>" for k in keys[:12])
                  + (", &hellip;" if len(keys) > 12 else "") + ")") if keys else ""
        out.append(f"<p class='muted'>Derived from the shipped study "
                   f"<b>{_esc(s['derived_from'])}</b>{edited}.</p>")
    if s.get("description"):
        out.append(f"<p>{_esc(s['description'])}</p>")
    return out


def _banner(claim: Mapping[str, Any]) -> str:
    v = verdict_of(claim)
    parts = [f"<div class='banner {v.lower()}' id='verdict'><b>Claim: {v}</b> &mdash; "
             f"{VERDICT_TEXT[v]}."]
    if claim.get("text"):
        parts.append(f"<p>{_esc(_sentence(claim['text']))}</p>")
    dev = claim.get("failed_known_deviations") or []
    bad = claim.get("failed_unexpected") or []
    if dev:
        parts.append("<p>Declared deviations that failed: " + ", ".join(
            f"<code>{_esc(m)}</code>" for m in dev) + ".</p>")
    if bad and v != "PASS":
        parts.append("<p>Failed checks: " + ", ".join(f"<code>{_esc(m)}</code>" for m in bad)
                     + ".</p>")
    return "".join(parts) + "</div>"


_OPS = {"<=": "&le;", ">=": "&ge;", "==": "=", "!=": "&ne;", "<": "&lt;", ">": "&gt;"}


def _checks(claim: Mapping[str, Any]) -> str:
    checks = claim.get("checks") or []
    if not checks:
        return "<h2 id='checks'>Claim checks</h2><p class='muted'>none</p>"
    rows = []
    for c in checks:
        vals = [c.get("measured"), c.get("required")]
        u, _ = display_unit(c.get("metric", ""),
                            [x for x in vals if isinstance(x, int | float)])
        if c.get("passed"):
            res = "<span class='badge pass'>PASS</span>"
        elif c.get("deviation"):
            res = "<span class='badge deviation'>DEVIATION</span>"
        else:
            res = "<span class='badge fail'>FAIL</span>"
        req = f"{_OPS.get(c.get('op'), _esc(c.get('op')))} {_fmt_in(c.get('required'), u)}"
        if c.get("required_from"):
            req += f"<br><span class='muted'>({_esc(c['required_from'])})</span>"
        why = _sentence(c.get("why"))
        mean = f"<p>{_esc(why)}</p>" if why else ""
        if c.get("deviation"):
            mean += (f"<p class='dev'><b>Known deviation from the dissertation:</b> "
                     f"{_esc(_sentence(c['deviation']))}</p>")
        rows.append(f"<tr><td><code>{_esc(c.get('metric'))}</code></td>"
                    f"<td class='num'>{_fmt_in(c.get('measured'), u)}</td>"
                    f"<td class='num'>{req}</td><td>{res}</td><td>{mean}</td></tr>")
    head = ("<tr><th>check</th><th>measured</th><th>required</th><th>result</th>"
            "<th>meaning</th></tr>")
    return (f"<h2 id='checks'>Claim checks</h2><table class='checks'>{head}{''.join(rows)}"
            "</table>")


def _fmt_in(v: Any, display_unit: str | None) -> str:
    """``v`` shown in ``display_unit`` (``ms`` scales seconds by 1000)."""
    if isinstance(v, int | float) and not isinstance(v, bool):
        if display_unit == "ms":
            return f"{_num(v * 1e3)}&nbsp;ms"
        txt = str(v) if isinstance(v, int) else _num(v)
        return f"{txt}&nbsp;{_esc(display_unit)}" if display_unit else txt
    return fmt_value(v, display_unit)


def _figures(figures: Sequence[tuple[Path, str]], runs: Mapping[str, Any],
             automaton: tuple[Path, str] | None) -> str:
    stems = {Path(r.get("timeseries", "")).stem: name for name, r in runs.items()}
    auto = [automaton] if automaton else []
    auto += [f for f in figures if Path(f[0]).stem.startswith("automaton")]
    per_run = [(f, stems[Path(f[0]).stem]) for f in figures if Path(f[0]).stem in stems]
    study = [f for f in figures if f not in auto and f not in [x for x, _ in per_run]]
    parts = ["<h2 id='figures'>Figures</h2>"]
    if not (auto or study or per_run):
        parts.append("<p class='muted'>none</p>")
    for p, cap in auto:
        parts.append("<h3 id='automaton'>Supervisor automaton</h3>" + _img(p, cap))
    parts += [_img(p, cap) for p, cap in study]
    multi = len(runs) > 1
    for (p, cap), name in per_run:
        if multi:
            parts.append(f"<h3 id='{_anchor('fig', name)}'>Run <code>{_esc(name)}</code></h3>")
        parts.append(_img(p, cap))
    return "".join(parts)


def _flat(d: Mapping[str, Any], prefix: str = "") -> list[tuple[str, str, Any]]:
    """``(label, unit key, value)`` rows; a dict of scalars becomes one row per entry."""
    rows = []
    for k, v in d.items():
        if _scalar_map(v):
            for kk, vv in v.items():
                rows.append((f"{prefix}{_words(k)} [{_mode(kk)}]", k, vv))
        elif isinstance(v, Mapping):
            continue  # nested records belong to the design record
        else:
            rows.append((prefix + _words(k), k, v))
    return rows


def _mode(name: str) -> str:
    """Fault-mode names in words (``u1`` -> "u1 failed"); other keys unchanged."""
    if not re.fullmatch(r"u\d+(\+u\d+)*|none|open[ _]loop", str(name)):
        return str(name)
    from ..plotting import mode_label  # matplotlib is imported only when rendering

    return mode_label(name)


def _metric_table(rows: list[tuple[str, str, Any]], discrete: bool | None = None) -> str:
    body = []
    for label, key, v in rows:
        unit = unit_of(key)
        u, k = display_unit(key, v if isinstance(v, list) else [v])
        if _eig_key(key):
            u = eigenvalue_unit(discrete)
        body.append(f"<tr><th>{_esc(label)}</th><td class='num'>"
                    f"{_fmt_scaled(v, unit, k)}</td>"
                    f"<td>{_esc(u or '')}</td></tr>")
    if not body:
        return "<p class='muted'>none</p>"
    return ("<table><tr><th>figure of merit</th><th>value</th><th>unit</th></tr>"
            + "".join(body) + "</table>")


SKIP_RUN_METRICS = ("expected_mode_sequence", "thresholds_off")


def _scalar_map(v: Any) -> bool:
    return isinstance(v, Mapping) and not _is_complex(v) and all(
        not isinstance(x, Mapping | list) or _is_complex(x) for x in v.values())


def _runs_table(runs: Mapping[str, Mapping[str, Any]]) -> str:
    """One row per metric, one column per run, a unit column; a dict of scalars (per mode)
    gives one row per entry; long lists and nested records are left to the appendix."""
    names = list(runs)
    rows: list[tuple[str, str | None]] = []  # (metric, sub-key)
    for r in runs.values():
        for k, v in (r.get("metrics") or {}).items():
            if k in SKIP_RUN_METRICS or (isinstance(v, list) and len(v) > 12):
                continue
            if _scalar_map(v):
                rows += [(k, kk) for kk in v if (k, kk) not in rows]
            elif not (isinstance(v, Mapping) and not _is_complex(v)) and (k, None) not in rows:
                rows.append((k, None))
    if not rows:
        return "<p class='muted'>none</p>"
    head = "".join(f"<th><code>{_esc(n)}</code></th>" for n in names)
    body = []
    for k, sub in rows:
        vals = [(runs[n].get("metrics") or {}).get(k) for n in names]
        if sub is not None:
            vals = [v.get(sub) if isinstance(v, Mapping) else None for v in vals]
        flat = [x for v in vals for x in (v if isinstance(v, list) else [v])]
        u, f = display_unit(k, flat)
        cells = "".join(f"<td class='num'>{_fmt_scaled(v, unit_of(k), f)}</td>" for v in vals)
        label = _words(k) + (f" [{_mode(sub)}]" if sub is not None else "")
        body.append(f"<tr><th>{_esc(label)}</th>{cells}<td>{_esc(u or '')}</td></tr>")
    return (f"<table><tr><th>figure of merit</th>{head}<th>unit</th></tr>{''.join(body)}"
            "</table>")


def _fmt_scaled(v: Any, unit: str | None, factor: float) -> str:
    if factor != 1.0 and isinstance(v, int | float) and not isinstance(v, bool):
        return _num(v * factor)
    if factor != 1.0 and isinstance(v, list):
        return ", ".join(_num(x * factor) for x in v if isinstance(x, int | float))
    return fmt_value(v, unit, with_unit=False)


EVENT_COLS = ("fault", "onset", "detection_time", "detection_delay", "isolated_as",
              "isolated_correctly", "clearance", "recovery_time")


def _events(name: str, run: Mapping[str, Any], multi: bool) -> str:
    ev = run.get("events") or []
    title = (f"<h3 id='{_anchor('events', name)}'>Fault events, run <code>{_esc(name)}</code>"
             "</h3>" if multi else "<h3 id='events'>Fault events</h3>")
    if run.get("description") and multi:
        title += f"<p class='muted'>{_esc(_sentence(run['description']))}</p>"
    if not ev:
        return title + "<p class='muted'>no fault injected</p>"
    cols = [c for c in EVENT_COLS if any(c in e for e in ev)]
    units = {c: display_unit(c, [e.get(c) for e in ev]) for c in cols}
    head = "".join(f"<th>{_esc(_words(c))}" + (f" ({_esc(units[c][0])})" if units[c][0]
                                               else "") + "</th>" for c in cols)
    body = "".join("<tr>" + "".join(
        f"<td class='num'>{_fmt_scaled(e.get(c), unit_of(c), units[c][1])}</td>"
        for c in cols) + "</tr>" for e in ev)
    return title + f"<table><tr>{head}</tr>{body}</table>"


def _merit(s: Mapping[str, Any]) -> str:
    runs = s.get("runs") or {}
    multi = len(runs) > 1
    parts = ["<h2 id='merit'>Figures of merit</h2>"]
    if s.get("metrics"):
        parts.append("<h3>Study</h3>" + _metric_table(
            _flat(s["metrics"]), discrete=s["metrics"].get("model_discrete")))
    if runs:
        parts.append(("<h3>Runs</h3>" if multi else "<h3>Run</h3>") + _runs_table(runs))
    for name, run in runs.items():
        parts.append(_events(name, run, multi))
    return "".join(parts)


def _notes(s: Mapping[str, Any]) -> str:
    notes = list((s.get("claim") or {}).get("notes") or []) + list(s.get("notes") or [])
    if not notes:
        return ""
    return ("<h2 id='notes'>Notes</h2><ul>"
            + "".join(f"<li>{_esc(_sentence(n))}</li>" for n in notes) + "</ul>")


def _record(d: Any, depth: int = 0) -> str:
    """A nested record as nested tables (the design record)."""
    if isinstance(d, Mapping) and not _is_complex(d) and d:
        discrete = (True if "movable_spectral_radius" in d else
                    False if "movable_max_real_part" in d else None)
        rows = "".join(f"<tr><th>{_esc(_words(k))}</th><td>{_record_value(k, v, depth)}"
                       + _eig_suffix(k, v, discrete) + "</td></tr>" for k, v in d.items())
        return f"<table>{rows}</table>"
    return fmt_value(d)


def _eig_suffix(key: str, v: Any, discrete: bool | None) -> str:
    """`` 1/s`` after a non-empty list of eigenvalues (nothing for z-plane values)."""
    unit = eigenvalue_unit(discrete) if _eig_key(key) and v else None
    return f"&nbsp;{_esc(unit)}" if unit == "1/s" else (
        f" <span class='muted'>({_esc(unit)})</span>" if unit else "")


def _record_value(key: str, v: Any, depth: int) -> str:
    if isinstance(v, Mapping) and not _is_complex(v) and depth < 4:
        return _record(v, depth + 1)
    return fmt_value(v, unit_of(key), limit=40, ms="delay" in str(key),
                     arrows="sequence" in str(key))


def _appendix(s: Mapping[str, Any], scenario_text: str) -> str:
    runs = s.get("runs") or {}
    files = [r["timeseries"] for r in runs.values() if r.get("timeseries")]
    series = ("; the time series of each run in " + ", ".join(
        f"<a href='{_esc(f)}'>{_esc(f)}</a>" for f in files) + " (NumPy <code>.npz</code>, "
        "also as MATLAB <code>.mat</code>)") if files else ""
    parts = ["<h2 id='record'>Design record and scenario</h2>",
             "<p class='muted'>Every number of this page, unrounded, is in "
             f"<a href='summary.json'>summary.json</a>{series}.</p>"]
    nested = {k: v for k, v in (s.get("metrics") or {}).items()
              if isinstance(v, Mapping) and not _is_complex(v) and not _scalar_map(v)}
    if nested:
        parts.append("<details id='study-record'><summary>Study record</summary>"
                     + _record(nested) + "</details>")
    for name, run in runs.items():
        body = ""
        if run.get("design"):
            body += _record(run["design"])
        fa = run.get("false_alarm_list") or []
        if fa:
            rows = "".join(f"<tr><td class='num'>{fmt_value(a.get('time'), 's')}</td>"
                           f"<td>{fmt_value(a.get('flagged'))}</td></tr>" for a in fa[:50])
            body += ("<h4>False alarms</h4><table><tr><th>time</th><th>flagged</th></tr>"
                     + rows + "</table>")
            if len(fa) > 50:
                body += f"<p class='muted'>&hellip; and {len(fa) - 50} more</p>"
        if body:
            parts.append(f"<details id='{_anchor('design', name)}'><summary>Design record, "
                         f"run <code>{_esc(name)}</code></summary>{body}</details>")
    parts.append("<details id='scenario'><summary>Scenario (TOML, as run)</summary><pre>"
                 + _esc(scenario_text) + "</pre></details>")
    return "".join(parts)


def _toc(s: Mapping[str, Any], has_auto: bool) -> str:
    runs = list(s.get("runs") or {})
    if len(runs) < 2:
        return ""
    sub_fig = "".join(f"<li><a href='#{_anchor('fig', n)}'>run {_esc(n)}</a></li>"
                      for n in runs)
    sub_ev = "".join(f"<li><a href='#{_anchor('events', n)}'>fault events, run {_esc(n)}"
                     "</a></li>" for n in runs)
    items = ["<li><a href='#checks'>Claim checks</a></li>",
             "<li><a href='#figures'>Figures</a><ul>"
             + ("<li><a href='#automaton'>supervisor automaton</a></li>" if has_auto else "")
             + sub_fig + "</ul></li>",
             f"<li><a href='#merit'>Figures of merit</a><ul>{sub_ev}</ul></li>",
             "<li><a href='#record'>Design record and scenario</a></li>"]
    return "<nav id='toc'><b>Contents:</b> <ul>" + "".join(items) + "</ul></nav>"


def render_report(summary: Mapping[str, Any], scenario_text: str,
                  figures: Sequence[tuple[Path, str]],
                  automaton: tuple[Path, str] | None = None) -> str:
    """The HTML text of the report (see the module docstring for its order)."""
    s = jsonable(summary)
    figures = [(Path(p), str(c)) for p, c in figures]
    has_auto = bool(automaton) or any(p.stem.startswith("automaton") for p, _ in figures)
    parts = ["<!doctype html><html lang='en'><head><meta charset='utf-8'>",
             "<meta name='viewport' content='width=device-width, initial-scale=1'>",
             f"<title>ftavc study {_esc(s.get('study'))}: {verdict_of(s.get('claim') or {})}"
             f"</title><style>{CSS}</style></head><body>"]
    parts += _head(s)
    parts.append(_banner(s.get("claim") or {}))
    parts.append(_toc(s, has_auto))
    parts.append(_checks(s.get("claim") or {}))
    parts.append(_figures(figures, s.get("runs") or {}, automaton))
    parts.append(_merit(s))
    parts.append(_notes(s))
    parts.append(_appendix(s, scenario_text))
    parts.append("</body></html>")
    return "\n".join(p for p in parts if p) + "\n"


def write_report(path: str | Path, summary: Mapping[str, Any], scenario_text: str,
                 figures: Sequence[tuple[Path, str]],
                 automaton: tuple[Path, str] | None = None) -> Path:
    """Write the HTML report of a study from its summary and figure files.

    Parameters
    ----------
    path : str or Path
        The ``report.html`` to write.
    summary : mapping
        The study's ``summary.json`` content.
    scenario_text : str
        The scenario TOML as run (shown collapsed at the end).
    figures : sequence of (Path, str)
        PNG files and captions; a run's time history (``timeseries*.png``) is placed under
        its run, a file named ``automaton*`` first.
    automaton : (Path, str), optional
        A supervisor-automaton diagram (PNG) and its caption, shown first.
    """
    path = Path(path)
    path.write_text(render_report(summary, scenario_text, figures, automaton),
                    encoding="utf-8")
    return path
