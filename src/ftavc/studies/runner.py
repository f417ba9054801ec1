"""Running a scenario: dispatch to its kind, evaluate from the arrays, write the outputs."""

from __future__ import annotations

import math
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
from .outputs import (
    StagedOutput,
    run_figure,
    save_timeseries,
    save_timeseries_mat,
    write_json,
)
from .report import write_report
from .schema import Scenario, load_scenario, parse_scenario

__all__ = ["Context", "RunData", "StudyOutput", "StudyResult", "list_studies",
           "scenario_text", "get_scenario", "run_scenario", "run_study", "KINDS",
           "NotAvailableError"]

KINDS = {"ftc": "ftc", "sysid": "sysid_kind", "parametric": "parametric_kind", "c2d": "c2d_kind"}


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
    verdict: str = "PASS"
    runtime_s: float = 0.0

    @property
    def exit_code(self) -> int:
        """0 PASS, 3 DEVIATION (only declared deviations failed), 1 FAIL."""
        return VERDICTS[self.verdict]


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
        """A progress bar on a terminal, plain periodic lines in a log (``_progress``)."""
        from .._progress import progress_bar

        self._bar = progress_bar(total=total, desc=desc, enabled=self.progress, unit="step")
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
              progress: bool = True, force: bool = False) -> StudyResult:
    """Run the shipped study ``name`` (``ftavc study NAME``)."""
    return run_scenario(get_scenario(name), out, seed=seed, quick=quick, progress=progress,
                        force=force)


def _kind_module(kind: str):
    """The module that runs scenarios of ``kind`` (imported on first use: each pulls in
    the heavy design layers only when a study of that kind runs)."""
    if kind == "ftc":
        from . import ftc as module
    elif kind == "sysid":
        from . import sysid_kind as module
    elif kind == "parametric":
        from . import parametric_kind as module
    elif kind == "c2d":
        from . import c2d_kind as module
    else:
        raise ScenarioError(f"unknown study kind {kind!r}; kinds: {', '.join(KINDS)}")
    return module


def run_scenario(scenario: Scenario | str | Path, out: str | Path, seed: int | None = None,
                 quick: bool = False, progress: bool = True,
                 force: bool = False) -> StudyResult:
    """Run a scenario and write ``summary.json``, ``timeseries*.npz``, figures, ``report.html``.

    Returns the summary and whether the claim held. A claim that fails is reported
    (``passed = False``, FAIL in the report), not raised.

    ``out`` is validated before any work and written atomically
    (:class:`~ftavc.studies.outputs.StagedOutput`): the files go to a hidden sibling
    directory that is renamed to ``out`` only when complete. An earlier ftavc result at
    ``out`` is replaced whole; any other non-empty directory raises
    :class:`~ftavc.exceptions.OutputError` unless ``force``.
    """
    if not isinstance(scenario, Scenario):
        scenario = get_scenario(scenario)
    staged = StagedOutput(out, command=f"study {scenario.name}", force=force)
    with staged:
        res = _run_staged(scenario, staged.path, seed, quick, progress)
    res.out = staged.final
    res.files = [staged.final_path(p) for p in res.files]
    return res


def _run_staged(scenario: Scenario, out: Path, seed: int | None, quick: bool,
                progress: bool) -> StudyResult:
    """The body of :func:`run_scenario`, writing into the staging directory ``out``."""
    if not isinstance(scenario, Scenario):
        scenario = get_scenario(scenario)
    sc = scenario.with_seed(seed)
    changes: list[str] = []
    if quick:
        full, sc = sc, sc.quick()
        changes = quick_changes(full, sc)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ctx = Context(out, progress=progress)
    t0 = time.perf_counter()
    result: StudyOutput = _kind_module(sc.kind).execute(sc, ctx)
    files: list[Path] = []
    figures = list(result.figures)
    primary = sc.primary["name"]
    names = [r.name for r in result.runs]
    if result.runs and primary not in names:
        primary = names[0]
    runs: dict[str, dict] = {}
    for r in result.runs:
        runs[r.name] = _record_run(r, sc.name, out, primary, files, figures)
    summary = _summary(sc, result, runs, primary, changes, quick)
    timing = split_wall_times(summary)
    files.append(write_json(out / "summary.json", summary))
    # wall-clock times only here: summary.json and the data files are reproducible
    files.append(write_json(out / "timing.json", {"runtime_s": round(
        time.perf_counter() - t0, 3), "ftavc_version": __version__, "measured": timing}))
    (out / "scenario.toml").write_text(sc.text, encoding="utf-8")
    files.append(out / "scenario.toml")
    files.append(write_report(out / "report.html", summary, sc.text, figures))
    files += [p for p, _ in result.figures if p not in files]
    claim = summary["claim"]
    return StudyResult(out=out, summary=summary, passed=claim["passed"], files=files,
                       verdict=claim["verdict"], runtime_s=round(time.perf_counter() - t0, 3))


def _record_run(r, study: str, out: Path, primary: str, files: list[Path],
                figures: list) -> dict:
    """Save one run's time series (NPZ, MAT), evaluate its events (the one definition of
    detection and false alarm, :func:`ftavc.evaluation.evaluate_run`), draw its figure;
    returns the run's entry of ``summary["runs"]`` (``files`` / ``figures`` extended)."""
    a = r.arrays
    stem = "timeseries" if r.name == primary else f"timeseries_{r.name}"
    files.append(save_timeseries(out / f"{stem}.npz", a))
    files.append(save_timeseries_mat(out / f"{stem}.mat", a))
    ev = evaluate_run(a["t"], a["mode"], a["fault_active"], a["fault_bits"],
                      a["fault_names"], a["mode_codes"], a["mode_names"],
                      residual=a["residual"], threshold=a["threshold"], y=a.get("y"),
                      settle=r.settle, bound=r.bound)
    metrics = dict(ev["metrics"])
    if metrics.get("missed"):
        # a missed fault has an infinite delay: no delay bound can hold
        metrics["max_detection_delay"] = math.inf
        metrics["mean_detection_delay"] = math.inf
    first = min((e["onset"] for e in ev["events"]), default=math.inf)
    metrics["false_alarms_before_first_fault"] = sum(
        fa["time"] < first for fa in ev["false_alarm_list"])
    metrics.update(r.metrics)
    if "simulator_bounded" in r.metrics and "bounded" in ev["metrics"]:
        metrics["bounded"] = bool(ev["metrics"]["bounded"] and r.metrics["simulator_bounded"])
    title = r.title or f"{study}: {r.name}"
    for p in (run_figure(a, title, out / f"{stem}.png") if r.plot else []):
        files.append(p)
        figures.append((p, f"time history, run '{r.name}' (faults, sensor 1, continuous "
                           "residual with thresholds, fault mode)"))
    return {"description": r.description, "timeseries": f"{stem}.npz",
            "events": [{k: v for k, v in e.items() if k != "column"} for e in ev["events"]],
            "false_alarm_list": ev["false_alarm_list"], "metrics": metrics,
            "design": r.design}


def _summary(sc: Scenario, result: StudyOutput, runs: dict[str, dict], primary: str,
             changes: list[str], quick: bool) -> dict:
    """``summary.json``: the study's identity, the primary run's events, every run's
    metrics and the claim's verdict (no wall-clock times: those go to ``timing.json``)."""
    claim = sc.settings["claim"]
    checks = check_claims(claim["checks"], runs, result.metrics, primary)
    verdict, deviations, unexpected = claim_verdict(checks)
    prim = runs.get(primary, {})
    study = sc.settings["study"]
    return {
        "study": sc.name,
        "title": study["title"],
        "description": study["description"],
        "figures": study["figures"],
        "kind": sc.kind,
        "seed": sc.settings["run"]["seed"],
        "seeds": derived_seeds(sc),
        "quick": bool(changes),  # --quick given *and* it shortened something
        **({"quick_changes": changes} if quick else {}),
        "ftavc_version": __version__,
        "scenario_file": sc.source,
        **scenario_identity(sc, prim),
        "primary_run": primary,
        "events": prim.get("events", []),
        "false_alarms": prim.get("metrics", {}).get("false_alarms"),
        "switches": prim.get("metrics", {}).get("switches"),
        "bounded": prim.get("metrics", {}).get("bounded"),
        "metrics": result.metrics,
        "runs": runs,
        "claim": {"text": claim["text"], "verdict": verdict, "passed": verdict == "PASS",
                  "checks": checks, "failed_known_deviations": deviations,
                  "failed_unexpected": unexpected},
        "notes": result.notes,
    }


WALL_TIME_KEYS = frozenset({"time_s", "time_total_s", "identification_time_s", "runtime_s",
                            "timings", "elapsed_s", "wall_time_s"})
"""Keys that hold wall-clock times: moved from summary.json to timing.json."""


def split_wall_times(d: Any, where: str = "") -> dict[str, Any]:
    """Remove every wall-clock entry (:data:`WALL_TIME_KEYS`) from ``d`` in place and
    return them by dotted path (for ``timing.json``)."""
    found: dict[str, Any] = {}
    if isinstance(d, dict):
        for k in list(d):
            path = f"{where}.{k}" if where else str(k)
            if k in WALL_TIME_KEYS:
                found[path] = d.pop(k)
            else:
                found.update(split_wall_times(d[k], path))
    elif isinstance(d, list):
        for i, x in enumerate(d):
            found.update(split_wall_times(x, f"{where}[{i}]"))
    return found


def quick_changes(full: Scenario, quick: Scenario) -> list[str]:
    """What ``--quick`` shortens in a scenario (empty: it changes nothing)."""
    out = []
    for v0, v1 in zip(full.variants, quick.variants):
        f0, f1 = _flat_settings(v0["settings"]), _flat_settings(v1["settings"])
        unused = ("identification.",) + (() if "parametric" in (
            full.kind, v0["settings"]["faults"]["kind"]) else ("parametric.",))
        diff = [f"{k} {_show(f0[k])} -> {_show(f1.get(k))}" for k in f0
                if not k.startswith(unused) and f1.get(k) != f0[k]]
        if diff:  # every setting --quick changed: duration, fault onsets/clearances, settle
            out.append(f"run {v0['name']}: " + ", ".join(diff))
    s0, s1 = full.primary["settings"], quick.primary["settings"]
    if sc_identifies(full):
        i0, i1 = s0["identification"], s1["identification"]
        before = (i0["seconds"] or 60.0, list(i0["arx_orders"] or [12, 16, 20]))
        after = (i1["quick_seconds"], list(i1["quick_arx_orders"]))
        if after != before:
            out.append(f"identification: {before[0]:g} s records, ARX orders {before[1]} -> "
                       f"{after[0]:g} s, {after[1]}")
    return out


def _flat_settings(d: Any, prefix: str = "") -> dict[str, Any]:
    """``{"run.duration": 1.0, "faults.events[0].onset": 0.3, ...}`` of nested settings."""
    out: dict[str, Any] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(_flat_settings(v, f"{prefix}{k}."))
    elif isinstance(d, list) and any(isinstance(x, dict) for x in d):
        for i, v in enumerate(d):
            out.update(_flat_settings(v, f"{prefix[:-1]}[{i}]."))
    else:
        out[prefix[:-1]] = d
    return out


def _show(v: Any) -> str:
    """A setting's value in a change list (times in s: every changed setting is one)."""
    return f"{v:g} s" if isinstance(v, float) else str(v)


def sc_identifies(sc: Scenario) -> bool:
    """Whether a scenario runs the identification experiments (plant or kind)."""
    return sc.kind == "sysid" or any(v["settings"]["plant"]["source"] != "beam"
                                     for v in sc.variants)


VERDICTS = {"PASS": 0, "DEVIATION": 3, "FAIL": 1}
"""Study verdicts and the exit codes of ``ftavc study / run / demo`` (2: invalid input)."""


def claim_verdict(checks: list[dict]) -> tuple[str, list[str], list[str]]:
    """``(verdict, failed declared deviations, failed undeclared checks)`` of a claim.

    ``PASS``: every check holds; ``DEVIATION``: only checks that declare a known
    deviation from the dissertation failed; ``FAIL``: an undeclared check failed (or
    there is no check at all: a claim that checks nothing cannot hold).
    """
    deviations = [c["metric"] for c in checks if c.get("deviation") and not c["passed"]]
    unexpected = [c["metric"] for c in checks if not c["passed"] and not c.get("deviation")]
    if not checks or unexpected:
        return "FAIL", deviations, unexpected
    return ("DEVIATION" if deviations else "PASS"), deviations, unexpected


def derive_seed(seed: int, purpose: str, index: int = 0) -> int:
    """Seed of one random source of a scenario, derived from the run seed.

    ``numpy.random.SeedSequence(seed, spawn_key=(tag(purpose), index))``: independent
    streams per purpose (``"identification"``, ``"calibration"``, ...) and per index,
    reproducible from ``seed``; never equal to the run's own stream.
    """
    tag = int.from_bytes(purpose.encode("utf-8")[:8].ljust(8, b"\0"), "little")
    ss = np.random.SeedSequence(int(seed), spawn_key=(tag, int(index)))
    return int(ss.generate_state(1, np.uint32)[0])


def derived_seeds(sc: Scenario) -> dict[str, Any]:
    """The seeds every random source of ``sc`` uses (recorded in summary.json)."""
    s = sc.primary["settings"]
    out: dict[str, Any] = {"run": s["run"]["seed"]}
    ident = ("identified", "lab")
    if s["plant"]["source"] in ident or sc.kind == "sysid" or any(
            v["settings"]["plant"]["source"] in ident for v in sc.variants):
        from .build import identification_seed

        out["identification"] = identification_seed(s)
    th = s.get("thresholds", {})
    if th.get("rule") == "false_alarm_rate":
        out["calibration"] = [derive_seed(s["run"]["seed"], "calibration", i)
                              for i in range(th["calibration_runs"])]
    return out


def scenario_identity(sc: Scenario, prim: dict) -> dict[str, Any]:
    """``derived_from`` / ``edited_keys`` when ``sc`` is an edited copy of a shipped study,
    and the simulated plant of the primary run."""
    out: dict[str, Any] = {}
    plant = prim.get("design", {}).get("plant")
    if plant is not None:
        out["plant"] = plant
    shipped = _shipped()
    if sc.source == f"{sc.name}.toml" and sc.name in shipped:
        return out  # the shipped study itself
    if sc.name in shipped:
        base = parse_scenario(shipped[sc.name].read_text(encoding="utf-8"),
                              source=f"{sc.name}.toml")
        edited = _differences(base.raw, sc.raw)
        if edited:
            out["derived_from"] = sc.name
            out["edited_keys"] = edited
            out["study"] = Path(sc.source).stem
            if "study.title" not in edited:
                out["title"] = (f"{Path(sc.source).name}: edited copy of study {sc.name} "
                                f"({', '.join(edited[:6])}"
                                f"{' ...' if len(edited) > 6 else ''})")
    return out


def _differences(a: Any, b: Any, where: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            out += _differences(a.get(k, _ABSENT), b.get(k, _ABSENT),
                                f"{where}.{k}" if where else str(k))
        return out
    return [] if a == b else [where]


_ABSENT = object()


def mode_arrays(codes: list[int], names: list[str]) -> dict[str, np.ndarray]:
    return {"mode_codes": np.asarray(codes, dtype=np.int64),
            "mode_names": np.asarray(names, dtype=str)}
