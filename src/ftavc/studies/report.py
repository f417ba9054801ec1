"""Self-contained ``report.html``: figures embedded (base64 PNG), scenario, numbers, claim."""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from .outputs import jsonable

__all__ = ["write_report"]

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1000px;
margin:2em auto;padding:0 1em;color:#222;line-height:1.4}
h1{font-size:1.5em;margin-bottom:.2em} h2{font-size:1.2em;border-bottom:1px solid #ddd;
padding-bottom:.2em;margin-top:1.6em} h3{font-size:1.05em}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}
td,th{border:1px solid #ddd;padding:.25em .6em;text-align:left;vertical-align:top}
th{background:#f5f5f5} .pass{background:#1a7f37;color:#fff;padding:.1em .5em;border-radius:3px}
.fail{background:#cf222e;color:#fff;padding:.1em .5em;border-radius:3px}
.banner{padding:.8em 1em;border-radius:4px;margin:1em 0;font-size:1.05em}
.banner.pass{display:block} .banner.fail{display:block}
pre{background:#f6f8fa;padding:.8em;overflow-x:auto;font-size:.85em;border-radius:4px}
figure{margin:1em 0} figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.85em;color:#555} .muted{color:#666;font-size:.9em}
"""


def _esc(x: Any) -> str:
    return html.escape(str(x))


def _fmt(v: Any) -> str:
    if v is None:
        return "&mdash;"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v == 0:
            return "0"
        a = abs(v)
        return f"{v:.4g}" if 1e-3 <= a < 1e5 else f"{v:.3e}"
    if isinstance(v, list | tuple):
        if all(isinstance(x, str) for x in v):
            return _esc(" &rarr; ".join(v)).replace("&amp;rarr;", "&rarr;")
        # each item is already HTML-safe (_fmt escapes strings): do not escape twice
        sep = "<br>" if any(isinstance(x, Mapping) for x in v) else ", "
        return sep.join(_fmt(x) for x in v)
    if isinstance(v, Mapping):
        return "<br>".join(f"{_esc(k)}: {_fmt(x)}" for k, x in v.items())
    return _esc(v)


def _table(rows: Sequence[Mapping[str, Any]], cols: Sequence[str]) -> str:
    if not rows:
        return "<p class='muted'>none</p>"
    head = "".join(f"<th>{_esc(c)}</th>" for c in cols)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(r.get(c))}</td>" for c in cols) + "</tr>"
                   for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _kv(d: Mapping[str, Any]) -> str:
    if not d:
        return "<p class='muted'>none</p>"
    rows = "".join(f"<tr><th>{_esc(k)}</th><td>{_fmt(v)}</td></tr>" for k, v in d.items())
    return f"<table>{rows}</table>"


def _img(path: Path, caption: str) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return (f"<figure><img alt='{_esc(caption)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{_esc(caption)}</figcaption></figure>")


EVENT_COLS = ("fault", "onset", "detection_time", "detection_delay", "isolated_as",
              "isolated_correctly", "clearance", "recovery_time")


def write_report(path: str | Path, summary: Mapping[str, Any], scenario_text: str,
                 figures: Sequence[tuple[Path, str]]) -> Path:
    """Write the HTML report of a study from its summary and figure files."""
    s = jsonable(summary)
    claim = s.get("claim", {})
    passed = claim.get("passed")
    verdict = "PASS" if passed else "FAIL"
    cls = "pass" if passed else "fail"
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>ftavc study {_esc(s.get('study'))}</title><style>{CSS}</style></head><body>",
        f"<h1>{_esc(s.get('title') or s.get('study'))}</h1>",
        f"<p class='muted'>study <b>{_esc(s.get('study'))}</b> &middot; seed {_esc(s.get('seed'))}"
        f" &middot; {'quick' if s.get('quick') else 'full'} run &middot; ftavc "
        f"{_esc(s.get('ftavc_version'))} &middot; {_fmt(s.get('runtime_s'))} s &middot; "
        f"dissertation figures {_esc(', '.join(s.get('figures', [])) or '-')}</p>",
        f"<p>{_esc(s.get('description', ''))}</p>",
        f"<div class='banner {cls}'><b>Claim: {verdict}</b> &mdash; "
        f"{_esc(claim.get('text', ''))}</div>",
    ]
    checks = claim.get("checks", [])
    if checks:
        rows = []
        for c in checks:
            rows.append({
                "check": c.get("metric"),
                "measured": c.get("measured"),
                "op": c.get("op"),
                "required": c.get("required"),
                "result": "PASS" if c.get("passed") else "FAIL",
                "meaning / why it failed": (c.get("why") or "") + (
                    f" Known deviation from the dissertation: {c['deviation']}"
                    if c.get("deviation") else ""),
            })
        tbl = _table(rows, ("check", "measured", "op", "required", "result",
                            "meaning / why it failed"))
        tbl = tbl.replace("<td>PASS</td>", "<td><span class='pass'>PASS</span></td>").replace(
            "<td>FAIL</td>", "<td><span class='fail'>FAIL</span></td>")
        parts.append("<h2>Claim checks</h2>" + tbl)
    if claim.get("notes"):
        parts.append("<ul>" + "".join(f"<li>{_esc(n)}</li>" for n in claim["notes"]) + "</ul>")
    if s.get("metrics"):
        parts.append("<h2>Figures of merit (study)</h2>" + _kv(s["metrics"]))
    for name, run in s.get("runs", {}).items():
        parts.append(f"<h2>Run <code>{_esc(name)}</code></h2>")
        if run.get("description"):
            parts.append(f"<p>{_esc(run['description'])}</p>")
        parts.append("<h3>Fault events</h3>" + _table(run.get("events", []), EVENT_COLS))
        fa = run.get("false_alarm_list", [])
        if fa:
            parts.append("<h3>False alarms</h3>" + _table(fa[:50], ("time", "flagged")))
            if len(fa) > 50:
                parts.append(f"<p class='muted'>... and {len(fa) - 50} more</p>")
        parts.append("<h3>Metrics</h3>" + _kv(run.get("metrics", {})))
        if run.get("design"):
            parts.append("<h3>Design diagnostics</h3>" + _kv(run["design"]))
    if figures:
        parts.append("<h2>Figures</h2>")
        parts += [_img(p, cap) for p, cap in figures]
    if s.get("notes"):
        parts.append("<h2>Notes</h2><ul>" + "".join(f"<li>{_esc(n)}</li>" for n in s["notes"])
                     + "</ul>")
    parts.append("<h2>Scenario</h2><pre>" + _esc(scenario_text) + "</pre>")
    parts.append("<h2>summary.json</h2><pre>" + _esc(json.dumps(s, indent=1)[:60000])
                 + "</pre>")
    parts.append("</body></html>")
    path = Path(path)
    path.write_text("\n".join(parts), encoding="utf-8")
    return path
