"""Running a scenario: dispatch to its kind, evaluate from the arrays, write the outputs."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..exceptions import ScenarioError
from .claims import check_claims
from .events import evaluate_run
from .outputs import run_figure, save_timeseries, save_timeseries_mat, write_json
from .report import write_report
from .schema import Scenario, load_scenario, parse_scenario

__all__ = ["Context", "RunData", "StudyOutput", "StudyResult", "list_studies",
           "scenario_text", "get_scenario", "run_scenario", "run_study", "KINDS",
           "NotAvailableError"]

KINDS = {"ftc": "ftc", "sysid": "sysid_kind", "parametric": "parametric_kind"}


class NotAvailableError(ScenarioError):
    """A study needs a part of ftavc that is not available in this installation."""


@dataclass
class RunData:
    """One simulated run of a study (one variant)."""

    name: str
    arrays: dict[str, Any]
    metrics: dict[str, Any] = field(default_factory=dict)
    design: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    settle: float = 0.0
    bound: float = 1e3
    title: str = ""
    plot: bool = True


@dataclass
class StudyOutput:
    """What a study kind returns: its runs, study-level metrics, figures and notes."""

    runs: list[RunData]
    metrics: dict[str, Any] = field(default_factory=dict)
    figures: list[tuple[Path, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


@dataclass
class StudyResult:
    """A finished study: where it wrote, the summary, and the claim's verdict."""

    out: Path
    summary: dict
    passed: bool
    files: list[Path]


class Context:
    """Services for study kinds: output directory, progress, memoised designs."""

    _memo: dict[str, Any] = {}

    def __init__(self, out: Path, progress: bool = True):
        self.out = Path(out)
        self.progress = progress
        self._bar = None

    def memo(self, key: str, fn: Callable[[], Any]) -> Any:
        """Process-wide cache of expensive, deterministic designs keyed by ``key``."""
        if key not in Context._memo:
            Context._memo[key] = fn()
        return Context._memo[key]

    def stage(self, text: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(text[:40])
            self._bar.refresh()

    def bar(self, total: int, desc: str):
        from tqdm.auto import tqdm

        self._bar = tqdm(total=total, desc=desc, disable=not self.progress, leave=True,
                         unit="step", dynamic_ncols=True)
        return self._bar


def _shipped() -> dict[str, Any]:
    base = resources.files("ftavc.studies") / "scenarios"
    return {p.name[:-5]: p for p in sorted(base.iterdir(), key=lambda p: p.name)
            if p.name.endswith(".toml")}


def list_studies() -> list[tuple[str, str]]:
    """``(name, one-line description)`` of every shipped study."""
    out = []
    for name, p in _shipped().items():
        sc = parse_scenario(p.read_text(encoding="utf-8"), source=f"{name}.toml")
        title = sc.settings["study"]["title"] or sc.settings["study"]["description"]
        out.append((name, title))
    return out


def scenario_text(name: str) -> str:
    """TOML text of the shipped study ``name`` (to copy and edit)."""
    shipped = _shipped()
    if name not in shipped:
        raise ScenarioError(f"unknown study {name!r}; studies: {', '.join(shipped)}")
    return shipped[name].read_text(encoding="utf-8")


def get_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped study by name, or a scenario file by path."""
    shipped = _shipped()
    if isinstance(name_or_path, str) and name_or_path in shipped:
        return parse_scenario(scenario_text(name_or_path), source=f"{name_or_path}.toml")
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        return load_scenario(p)
    raise ScenarioError(f"unknown study {str(name_or_path)!r}; studies: {', '.join(shipped)}"
                        " (or give a path to a .toml scenario file)")


def run_study(name: str, out: str | Path, seed: int | None = None, quick: bool = False,
              progress: bool = True) -> StudyResult:
    """Run the shipped study ``name`` (``ftavc study NAME``)."""
    return run_scenario(get_scenario(name), out, seed=seed, quick=quick, progress=progress)


def _kind_module(kind: str):
    """The module that runs scenarios of ``kind`` (imported on first use: each pulls in
    the heavy design layers only when a study of that kind runs)."""
    if kind == "ftc":
        from . import ftc as module
    elif kind == "sysid":
        from . import sysid_kind as module
    elif kind == "parametric":
        from . import parametric_kind as module
    else:
        raise ScenarioError(f"unknown study kind {kind!r}; kinds: {', '.join(KINDS)}")
    return module


def run_scenario(scenario: Scenario | str | Path, out: str | Path, seed: int | None = None,
                 quick: bool = False, progress: bool = True) -> StudyResult:
    """Run a scenario and write ``summary.json``, ``timeseries*.npz``, figures, ``report.html``.

    Returns the summary and whether the claim held. A claim that fails is reported
    (``passed = False``, FAIL in the report), not raised.
    """
    if not isinstance(scenario, Scenario):
        scenario = get_scenario(scenario)
    sc = scenario.with_seed(seed)
    if quick:
        sc = sc.quick()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ctx = Context(out, progress=progress)
    t0 = time.perf_counter()
    result: StudyOutput = _kind_module(sc.kind).execute(sc, ctx)
    files: list[Path] = []
    runs: dict[str, dict] = {}
    figures = list(result.figures)
    primary = sc.primary["name"]
    names = [r.name for r in result.runs]
    if result.runs and primary not in names:
        primary = names[0]
    for r in result.runs:
        a = r.arrays
        stem = "timeseries" if r.name == primary else f"timeseries_{r.name}"
        files.append(save_timeseries(out / f"{stem}.npz", a))
        files.append(save_timeseries_mat(out / f"{stem}.mat", a))
        ev = evaluate_run(a["t"], a["mode"], a["fault_active"], a["fault_bits"],
                          a["fault_names"], a["mode_codes"], a["mode_names"],
                          residual=a["residual"], threshold=a["threshold"], y=a.get("y"),
                          settle=r.settle, bound=r.bound)
        metrics = dict(ev["metrics"])
        metrics.update(r.metrics)
        if "simulator_bounded" in r.metrics and "bounded" in ev["metrics"]:
            metrics["bounded"] = bool(ev["metrics"]["bounded"] and r.metrics["simulator_bounded"])
        runs[r.name] = {"description": r.description, "timeseries": f"{stem}.npz",
                        "events": [{k: v for k, v in e.items() if k != "column"}
                                   for e in ev["events"]],
                        "false_alarm_list": ev["false_alarm_list"],
                        "metrics": metrics, "design": r.design}
        title = r.title or f"{sc.name}: {r.name}"
        for p in (run_figure(a, title, out / f"{stem}.png") if r.plot else []):
            files.append(p)
            figures.append((p, f"time history, run '{r.name}' (faults, sensor 1, continuous "
                               "residual with thresholds, fault mode)"))
    claim = sc.settings["claim"]
    checks = check_claims(claim["checks"], runs, result.metrics, primary)
    passed = bool(checks) and all(c["passed"] for c in checks)
    deviations = [c["metric"] for c in checks if c.get("deviation") and not c["passed"]]
    unexpected = [c["metric"] for c in checks if not c["passed"] and not c.get("deviation")]
    prim = runs.get(primary, {})
    study = sc.settings["study"]
    summary = {
        "study": sc.name,
        "title": study["title"],
        "description": study["description"],
        "figures": study["figures"],
        "kind": sc.kind,
        "seed": sc.settings["run"]["seed"],
        "quick": bool(quick),
        "ftavc_version": __version__,
        "scenario_file": sc.source,
        "primary_run": primary,
        "events": prim.get("events", []),
        "false_alarms": prim.get("metrics", {}).get("false_alarms"),
        "switches": prim.get("metrics", {}).get("switches"),
        "bounded": prim.get("metrics", {}).get("bounded"),
        "metrics": result.metrics,
        "runs": runs,
        "claim": {"text": claim["text"], "passed": passed, "checks": checks,
                  "failed_known_deviations": deviations, "failed_unexpected": unexpected},
        "notes": result.notes,
        "runtime_s": round(time.perf_counter() - t0, 3),
    }
    files.append(write_json(out / "summary.json", summary))
    (out / "scenario.toml").write_text(sc.text, encoding="utf-8")
    files.append(out / "scenario.toml")
    files.append(write_report(out / "report.html", summary, sc.text, figures))
    files += [p for p, _ in result.figures if p not in files]
    return StudyResult(out=out, summary=summary, passed=passed, files=files)


def mode_arrays(codes: list[int], names: list[str]) -> dict[str, np.ndarray]:
    return {"mode_codes": np.asarray(codes, dtype=np.int64),
            "mode_names": np.asarray(names, dtype=str)}
