"""``--quick`` means something for every shipped study, and the summary says what.

Parse-only (no study runs): the quick form of each shipped scenario must shorten its
records (``[run] quick_duration``) or its identification experiments; a scenario without
any quick setting is reported as unchanged, so ``summary["quick"]`` cannot claim a quick
run that was not.
"""

from __future__ import annotations

import pytest

from ftavc.studies.runner import get_scenario, list_studies, quick_changes
from ftavc.studies.schema import parse_scenario

NAMES = [n for n, _ in list_studies()]


@pytest.mark.parametrize("name", NAMES)
def test_quick_shortens_every_shipped_study(name):
    sc = get_scenario(name)
    changes = quick_changes(sc, sc.quick())
    assert changes, f"--quick changes nothing in {name}"
    q = sc.quick()
    for v0, v1 in zip(sc.variants, q.variants):
        r0, r1 = v0["settings"]["run"], v1["settings"]["run"]
        assert r1["duration"] <= r0["duration"]
        # faults still happen inside the shortened run
        for e in v1["settings"]["faults"]["events"]:
            assert e["onset"] < r1["duration"], (name, v0["name"], e)


def test_scenario_without_quick_setting_reports_no_change():
    text = get_scenario("demo").text
    text = "\n".join(line for line in text.splitlines()
                     if not line.strip().startswith(("quick_duration", "quick_scale")))
    sc = parse_scenario(text, source="plain.toml")
    assert quick_changes(sc, sc.quick()) == []
