"""The files of a finished campaign: JSON/CSV tables, figures and ``report.html``."""

from __future__ import annotations

import base64
import csv
import html
import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_outputs"]


def _verdict(checks: list[dict]) -> str:
    if not checks:
        return "NO CLAIM"
    return "PASS" if all(c["passed"] for c in checks) else "FAIL"


def write_outputs(path: Path, spec, d, state: dict, rows: list[dict],
                  workers: int, timing: dict | None = None
                  ) -> tuple[dict, list[dict], str, list[Path]]:
    """Write every campaign file into ``path``; returns (campaign, checks, verdict, files).

    ``timing`` (optional) receives ``roc_metrics_s``: the wall time of the statistics
    (``campaign.json``, the ROC table, the confusion matrix) apart from writing files and
    drawing figures."""
    import time

    from ..evaluation.campaign import check_campaign, confusion, roc_rows, summarise_rows
    from .campaign_runner import write_runs_csv

    t0 = time.perf_counter()
    names = list(d.fault_names)
    thr = state["thresholds"]
    campaign = summarise_rows(rows, names, calibration_runs=spec.calibration_runs,
                              target=spec.target_per_hour, thresholds=thr, workers=workers,
                              seed=spec.seed)
    checks = check_campaign(spec.checks, campaign)
    roc = roc_rows(rows, names, thr, spec.scales)
    conf = confusion(rows, names)
    if timing is not None:
        timing["roc_metrics_s"] = time.perf_counter() - t0
    verdict = _verdict(checks)
    files = []

    def dump(name: str, obj: Any) -> Path:
        p = path / name
        p.write_text(json.dumps(obj, indent=2, allow_nan=False, default=_plain) + "\n",
                     encoding="utf-8")
        files.append(p)
        return p

    dump("campaign.json", campaign)
    dump("calibration.json", state)
    dump("claim.json", {"text": spec.text, "verdict": verdict, "checks": checks,
                        "scenario": spec.scenario.name, "variant": spec.variant})
    files.append(write_runs_csv(path / "runs.csv", rows, names))
    p = path / "runs.jsonl"
    p.write_text("".join(json.dumps(r) + "\n" for r in rows), encoding="utf-8")
    files.append(p)
    files.append(_csv(path / "roc.csv", roc))
    files.append(_confusion_csv(path / "confusion.csv", conf))
    (path / "scenario.toml").write_text(spec.scenario.text, encoding="utf-8")
    figs = [_roc_figure(path / "roc.png", roc, names), _delay_figure(path / "delays.png",
                                                                     rows, names),
            _confusion_figure(path / "confusion.png", conf)]
    files += [f for f in figs if f is not None]
    files.append(_report(path / "report.html", spec, campaign, checks, verdict, state, conf,
                         [f for f in figs if f is not None]))
    return campaign, checks, verdict, files


def _plain(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _csv(p: Path, rows: list[dict]) -> Path:
    with open(p, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: repr(float(v)) if isinstance(v, float) else v for k, v in r.items()})
    return p


def _confusion_csv(p: Path, conf: dict[str, dict[str, int]]) -> Path:
    cols = sorted({c for v in conf.values() for c in v})
    with open(p, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["true fault \\ declared"] + cols)
        for f, v in conf.items():
            w.writerow([f] + [v.get(c, 0) for c in cols])
    return p


def _roc_figure(p: Path, roc: list[dict], names: list[str]) -> Path | None:
    from ..plotting import figure

    fig, ax = figure(1, 1, figsize=(5.5, 3.8))
    fa = np.array([r["false_alarms_per_hour"] for r in roc], float)
    up = np.array([r["false_alarms_per_hour_upper95"] for r in roc], float)
    zero = fa <= 0
    x = np.where(zero, up, fa)
    for nm in names:
        y = np.array([r[f"detection_rate_{nm}"] for r in roc], float)
        line, = ax.plot(x, y, "-", label=nm)
        ax.plot(x[~zero], y[~zero], "o", ms=3, color=line.get_color())
        ax.plot(x[zero], y[zero], "o", ms=4, mfc="none", color=line.get_color())
    ax.set_xscale("log")
    ax.set_xlabel("false alarms per hour (open: 95 % upper bound, none observed)")
    ax.set_ylabel("detection rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title("residual-level ROC over threshold scales")
    ax.legend()
    fig.savefig(p, dpi=110)
    _close(fig)
    return p


def _delay_figure(p: Path, rows: list[dict], names: list[str]) -> Path | None:
    from ..plotting import figure

    fig, ax = figure(1, 1, figsize=(5.5, 3.4))
    any_d = False
    for nm in names:
        dl = [x for r in rows for x in r["faults"].get(nm, {}).get("delays", [])]
        if dl:
            any_d = True
            ax.hist(np.asarray(dl) * 1e3, bins=30, alpha=0.6, label=nm)
    ax.set_xlabel("detection delay (ms)")
    ax.set_ylabel("events")
    ax.set_title("decision-level detection delays")
    if any_d:
        ax.legend()
    fig.savefig(p, dpi=110)
    _close(fig)
    return p


def _confusion_figure(p: Path, conf: dict[str, dict[str, int]]) -> Path | None:
    if not conf:
        return None
    from ..plotting import figure

    cols = sorted({c for v in conf.values() for c in v})
    M = np.array([[conf[f].get(c, 0) for c in cols] for f in conf], float)
    fig, ax = figure(1, 1, figsize=(1.2 + 1.1 * len(cols), 1.2 + 0.7 * len(conf)))
    ax.imshow(M, cmap="Blues", aspect="auto")
    ax.set_xticks(range(len(cols)), cols)
    ax.set_yticks(range(len(conf)), list(conf))
    for i in range(M.shape[0]):
        for j in range(M.shape[1]):
            ax.text(j, i, f"{int(M[i, j])}", ha="center", va="center",
                    color="white" if M[i, j] > 0.6 * M.max() else "black")
    ax.set_xlabel("declared at isolation")
    ax.set_ylabel("true fault")
    fig.savefig(p, dpi=110)
    _close(fig)
    return p


def _close(fig) -> None:
    import matplotlib.pyplot as plt

    plt.close(fig)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return html.escape(str(v))


def _report(p: Path, spec, campaign: dict, checks: list[dict], verdict: str, state: dict,
            conf: dict, figs: list[Path]) -> Path:
    colour = {"PASS": "#2e7d32", "FAIL": "#c62828"}.get(verdict, "#757575")
    e = html.escape
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>campaign "
             f"{e(spec.scenario.name)}</title><style>body{{font-family:sans-serif;max-width:"
             "60em;margin:2em auto}}table{border-collapse:collapse}td,th{border:1px solid "
             "#ccc;padding:.2em .5em;text-align:right}</style></head><body>",
             f"<h1>Campaign: {e(spec.scenario.name)} [{e(spec.variant)}]</h1>",
             f"<p style='background:{colour};color:white;padding:.5em'>claim: {verdict}</p>",
             f"<p>{e(spec.text)}</p>" if spec.text else "",
             f"<p>{campaign['runs']} faulty runs, {campaign['calibration_runs']} fault-free "
             f"calibration runs, seed {campaign['seed']}; thresholds "
             f"{_fmt(campaign['thresholds'])} frozen for a target of "
             f"{campaign['false_alarm_target_per_hour']:g} false alarm"
             f"{'' if campaign['false_alarm_target_per_hour'] == 1 else 's'} per hour.</p>"]
    if checks:
        parts.append("<h2>Checks</h2><table><tr><th>metric</th><th>measured</th><th>op</th>"
                     "<th>required</th><th>verdict</th></tr>")
        for c in checks:
            parts.append(f"<tr><td>{e(c['metric'])}</td><td>{_fmt(c['measured'])}</td><td>"
                         f"{e(c['op'])}</td><td>{_fmt(c['required'])}</td><td>"
                         f"{'PASS' if c['passed'] else 'FAIL'}</td></tr>")
        parts.append("</table>")
    parts.append("<h2>Per fault (decision level, 95 % Wilson intervals)</h2><table><tr>"
                 "<th>fault</th><th>events</th><th>detection</th><th>CI</th><th>isolation</th>"
                 "<th>CI</th><th>median delay (s)</th><th>p95 delay (s)</th></tr>")
    for f, v in campaign["faults"].items():
        parts.append(f"<tr><td>{e(f)}</td><td>{v['runs']}</td><td>{_fmt(v['detection_rate'])}"
                     f"</td><td>{_fmt(v['detection_rate_ci'])}</td><td>"
                     f"{_fmt(v['isolation_rate'])}</td><td>{_fmt(v['isolation_rate_ci'])}</td>"
                     f"<td>{_fmt(v['delay_median_s'])}</td><td>{_fmt(v['delay_p95_s'])}</td>"
                     "</tr>")
    parts.append("</table>")
    parts.append(f"<p>False alarms per hour (decision level, exact Poisson 95 %): "
                 f"{_fmt(campaign['false_alarms_per_hour'])} "
                 f"{_fmt(campaign['false_alarms_per_hour_ci'])}; switches per run "
                 f"{_fmt(campaign['switches_per_run'])}; bounded fraction "
                 f"{_fmt(campaign['bounded_fraction'])}.</p>")
    for fig in figs:
        data = base64.b64encode(fig.read_bytes()).decode()
        parts.append(f"<p><img src='data:image/png;base64,{data}' alt='{e(fig.name)}'></p>")
    parts.append(f"<h2>Calibration</h2><pre>{e(state.get('statement', ''))}</pre>")
    parts.append("</body></html>")
    p.write_text("\n".join(parts), encoding="utf-8")
    return p
