"""Dissertation studies as scenario files: run, evaluate, report.

Each study is a TOML scenario shipped in ``ftavc/studies/scenarios`` (``ftavc study
--list``). A scenario names the plant, controller library, fault detection filter,
supervisor, faults, disturbance, noise and run length, optional named variants, and the
claim the study makes as checks on measured metrics. Running one writes
``summary.json``, ``timeseries.npz`` (one per variant), figures and ``report.html``.

>>> from ftavc.studies import list_studies
>>> "m2-high-order" in dict(list_studies())
True
"""

from .claims import check_claims
from .events import evaluate_run
from .outputs import load_timeseries
from .runner import (
    NotAvailableError,
    StudyResult,
    get_scenario,
    list_studies,
    run_scenario,
    run_study,
    scenario_text,
)
from .schema import SCHEMA, Scenario, load_scenario, parse_scenario

__all__ = [
    "SCHEMA",
    "NotAvailableError",
    "Scenario",
    "StudyResult",
    "check_claims",
    "evaluate_run",
    "get_scenario",
    "list_studies",
    "load_scenario",
    "load_timeseries",
    "parse_scenario",
    "run_scenario",
    "run_study",
    "scenario_text",
]
