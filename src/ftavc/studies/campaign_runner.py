"""``ftavc campaign``: calibrate, run, resume, and write the campaign's files.

Files in ``--out`` (published atomically when the campaign completes,
:class:`ftavc.studies.outputs.StagedOutput`):

==================  =========================================================
``campaign.json``   the statistics (keys of issue 16; docs/campaign.md)
``runs.csv``        one row per faulty run (seed, faults, detection, isolation,
                    delays, false alarms, switches, bounded)
``runs.jsonl``      the same rows in full (with the ROC counts): ``--resume``
``calibration.json`` frozen thresholds and the calibration's statement
``claim.json``      the ``[campaign] checks`` and the verdict
``roc.csv/.png``    residual-level ROC per fault over threshold scales
``delays.png``      detection-delay histograms; ``confusion.csv/.png``
``report.html``     everything above on one page; ``timing.json`` wall times
==================  =========================================================

While it runs, completed runs are appended to ``.<out>.campaign-partial/`` next to
``--out``; an interrupted campaign restarted with ``--resume`` skips the runs found
there (or in a completed ``--out``, to extend it with more ``--runs``).
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..exceptions import ScenarioError
from .campaign import CALIBRATION, FAULTY, CampaignSpec, design, execute_tasks, spec_of

__all__ = ["CampaignResult", "run_campaign"]


@dataclass
class CampaignResult:
    """A finished campaign: where it wrote, ``campaign.json``, the claim's checks."""

    out: Path
    campaign: dict
    checks: list[dict]
    verdict: str
    files: list[Path]
    timing: dict
    resumed: int = 0


def _partial_dir(out: Path) -> Path:
    return out.absolute().parent / f".{out.name}.campaign-partial"


def _drop_if_empty(part: Path) -> None:
    """Remove the partial directory of a failed campaign when it holds no finished run.

    Finished work is a ``calibration.json`` or a non-empty ``runs.jsonl`` (what
    ``--resume`` would reuse); anything else (e.g. an unreachable scheduler before the
    first run) leaves nothing worth keeping.
    """
    rows = part / "runs.jsonl"
    if (part / "calibration.json").exists() or (rows.exists() and rows.stat().st_size):
        return
    if all(p.name == "runs.jsonl" for p in part.iterdir()):
        shutil.rmtree(part, ignore_errors=True)


def _load_rows(d: Path, digest: str) -> tuple[dict | None, dict[int, dict]]:
    """``(calibration state, rows by index)`` found in ``d`` for campaign ``digest``."""
    state_p, rows_p = d / "calibration.json", d / "runs.jsonl"
    if not state_p.exists():
        return None, {}
    state = json.loads(state_p.read_text(encoding="utf-8"))
    if state.get("digest") != digest:
        raise ScenarioError(f"--resume: {d} holds another campaign (other scenario, seed or "
                            "[campaign] settings); remove it or drop --resume")
    rows: dict[int, dict] = {}
    if rows_p.exists():
        for line in rows_p.read_text(encoding="utf-8").splitlines():
            if line.strip():
                try:
                    r = json.loads(line)
                except json.JSONDecodeError:
                    continue  # a line cut short by the interruption
                rows[int(r["index"])] = r
    return state, rows


def _calibrate(spec: CampaignSpec, d, jobs, scheduler, bar, timing) -> dict:
    from ..evaluation import calibrate_thresholds

    idx = list(range(spec.calibration_runs))
    sim_s = [0.0]

    def done(_i, _r, tm):
        sim_s[0] += tm["sim_s"]
        timing["cal_steps"] += tm["steps"]
        bar.update()

    t0 = time.perf_counter()
    summ = execute_tasks(d, CALIBRATION, idx, None, jobs=jobs, scheduler=scheduler,
                         on_result=done)
    timing["calibration_runs_s"] = time.perf_counter() - t0
    timing["calibration_sim_cpu_s"] = sim_s[0]
    t1 = time.perf_counter()
    cal = calibrate_thresholds([summ[i] for i in idx],
                               false_alarm_rate_per_hour=spec.target_per_hour,
                               window=spec.window, n_bootstrap=0, fault_names=d.fault_names)
    timing["calibration_fit_s"] = time.perf_counter() - t1
    floor = spec.settings.get("thresholds", {}).get("floor", 0.0)
    thr = [max(float(x), floor, 1e-300) for x in cal.thresholds]
    return {"digest": spec.digest(), "seed": spec.seed, "thresholds": thr,
            "fault_names": d.fault_names, "calibration_runs": spec.calibration_runs,
            "false_alarm_target_per_hour": spec.target_per_hour, "window_s": spec.window,
            "gev_thresholds": [float(x) for x in cal.thresholds],
            "counts_exact": bool(cal.info.get("onset_counts_exact", True)),
            "statement": cal.statement}


def run_campaign(scenario: Any, out: str | Path, *, runs: int | None = None,
                 seed: int | None = None, jobs: int = 1, scheduler: Any = None,
                 resume: bool = False, force: bool = False, progress: bool = True,
                 calibration_runs: int | None = None,
                 variant: str | None = None) -> CampaignResult:
    """Run the campaign of ``scenario`` (name, path or Scenario) into ``out``."""
    from .._progress import progress_bar
    from .outputs import StagedOutput, check_output_dir
    from .runner import get_scenario
    from .schema import Scenario

    sc = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
    spec = spec_of(sc, runs=runs, seed=seed, calibration_runs=calibration_runs,
                   variant=variant)
    out = Path(out)
    if not resume:
        check_output_dir(out, force=force)
    t_start = time.perf_counter()
    timing: dict[str, Any] = {"cal_steps": 0, "steps": 0, "sim_cpu_s": 0.0,
                              "eval_cpu_s": 0.0, "setup_cpu_s": 0.0}
    part = _partial_dir(out)
    state, rows = _load_rows(part, spec.digest()) if resume else (None, {})
    if resume and state is None and (out / "runs.jsonl").exists():
        state, rows = _load_rows(out, spec.digest())
    if not resume and part.exists():
        shutil.rmtree(part)
    part.mkdir(parents=True, exist_ok=True)
    resumed = len([i for i in rows if i < spec.runs])
    total = spec.runs - resumed + (0 if state else spec.calibration_runs)
    bar = progress_bar(total, desc=f"campaign {sc.name}", enabled=progress, unit="run")
    try:
        bar.set_postfix_str("design")
        t0 = time.perf_counter()
        d = design(spec, progress=bar.set_postfix_str)
        timing["design_s"] = time.perf_counter() - t0
        if state is None:
            bar.set_postfix_str("calibration")
            state = _calibrate(spec, d, jobs, scheduler, bar, timing)
        (part / "calibration.json").write_text(json.dumps(state, indent=2), encoding="utf-8")
        todo = [i for i in range(spec.runs) if i not in rows]
        bar.set_postfix_str("faulty runs")
        with open(part / "runs.jsonl", "w", encoding="utf-8") as fh:
            for i in sorted(rows):
                fh.write(json.dumps(rows[i]) + "\n")
            fh.flush()

            def done(i, r, tm):
                rows[i] = r
                fh.write(json.dumps(r) + "\n")
                fh.flush()
                timing["steps"] += tm["steps"]
                timing["sim_cpu_s"] += tm["sim_s"]
                timing["eval_cpu_s"] += tm["eval_s"]
                timing["setup_cpu_s"] += tm["setup_s"]
                bar.update()

            t1 = time.perf_counter()
            execute_tasks(d, FAULTY, todo, state["thresholds"], jobs=jobs,
                          scheduler=scheduler, on_result=done)
            timing["faulty_runs_s"] = time.perf_counter() - t1
    except BaseException:
        _drop_if_empty(part)
        raise
    finally:
        bar.close()
    workers = _workers(jobs, scheduler)
    staged = StagedOutput(out, command=f"campaign {sc.name}", force=True)
    with staged:
        from .campaign_report import write_outputs

        t2 = time.perf_counter()
        final_rows = [rows[i] for i in range(spec.runs)]
        campaign, checks, verdict, files = write_outputs(staged.path, spec, d, state,
                                                         final_rows, workers, timing)
        timing["outputs_s"] = time.perf_counter() - t2
        timing["total_s"] = time.perf_counter() - t_start
        timing["resumed_runs"] = resumed
        (staged.path / "timing.json").write_text(json.dumps(timing, indent=2),
                                                 encoding="utf-8")
    shutil.rmtree(part, ignore_errors=True)
    return CampaignResult(out, campaign, checks, verdict,
                          [staged.final_path(p) for p in files], timing, resumed)


def _workers(jobs: int, scheduler: Any) -> int:
    if not scheduler:
        return max(1, int(jobs))
    if hasattr(scheduler, "scheduler_info"):
        return max(1, len(scheduler.scheduler_info().get("workers", {})))
    return 0  # an external cluster: the number of workers may change while it runs


def write_runs_csv(path: Path, rows: list[dict], fault_names: list[str]) -> Path:
    """``runs.csv``: one line per faulty run."""
    cols = ["index", "seed", "faults"]
    for f in fault_names:
        cols += [f"{f}_events", f"{f}_detected", f"{f}_isolated", f"{f}_delay_s",
                 f"{f}_declared"]
    cols += ["false_alarms", "switches", "bounded"]
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            line = [r["index"], r["seed"], ";".join(
                f"{e['fault']}@{e['onset']:.6g}s {e['kind']} {e['magnitude']:.6g}"
                for e in r["events"])]
            for f in fault_names:
                p = r["faults"].get(f, {"events": 0, "detected": 0, "isolated": 0,
                                        "delays": [], "declared": []})
                delay = p["delays"][0] if p["delays"] else math.nan
                line += [p["events"], p["detected"], p["isolated"], repr(float(delay)),
                         "|".join(p["declared"])]
            line += [r["false_alarms"], r["switches"], int(bool(r["bounded"]))]
            w.writerow(line)
    return path
