"""``ftavc campaign``: files and keys, determinism across executors (in-process, local
pool, dask LocalCluster), resume, a dying worker, replay of one run, CLI errors."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest

from ftavc.cli import main
from ftavc.studies.campaign import FAULTY, spec_of
from ftavc.studies.campaign_runner import _partial_dir, run_campaign
from ftavc.studies.runner import derive_seed, scenario_text
from ftavc.studies.schema import parse_scenario

KEYS = {"runs", "calibration_runs", "false_alarm_target_per_hour", "thresholds", "faults",
        "false_alarms_per_hour", "false_alarms_per_hour_ci", "switches_per_run",
        "bounded_fraction", "workers", "seed"}
FAULT_KEYS = {"runs", "detection_rate", "detection_rate_ci", "isolation_rate",
              "isolation_rate_ci", "delay_median_s", "delay_p95_s"}


def small_demo(duration: float = 0.75):
    """The demo with short runs (faults at 0.3 / 0.6 s) and random onset shifts."""
    text = scenario_text("demo").replace(
        "[campaign]\n", f"[campaign]\nduration = {duration}\nonset_shift = [0.0, 0.1]\n")
    return parse_scenario(text, source="demo-small.toml")


def _same(a, b) -> None:
    ca = json.loads((a / "campaign.json").read_text())
    cb = json.loads((b / "campaign.json").read_text())
    ca.pop("workers")
    cb.pop("workers")
    assert ca == cb
    for name in ("runs.csv", "runs.jsonl", "roc.csv", "confusion.csv", "calibration.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("camp") / "ref"
    res = run_campaign(small_demo(), out, runs=8, calibration_runs=4, progress=False)
    return out, res


def test_campaign_files_and_keys(reference):
    out, res = reference
    for name in ("campaign.json", "runs.csv", "runs.jsonl", "roc.csv", "roc.png",
                 "delays.png", "confusion.csv", "confusion.png", "report.html",
                 "calibration.json", "claim.json", "timing.json"):
        assert (out / name).is_file(), name
    c = json.loads((out / "campaign.json").read_text())
    assert set(c) == KEYS
    assert c["runs"] == 8 and c["calibration_runs"] == 4 and c["workers"] == 1
    for v in c["faults"].values():
        assert set(v) == FAULT_KEYS
        lo, hi = v["detection_rate_ci"]
        assert 0 <= lo <= v["detection_rate"] <= hi <= 1
    lines = (out / "runs.csv").read_text().splitlines()
    assert len(lines) == 9 and lines[0].startswith("index,seed,faults,u1_events")
    # each run's seed is the documented derivation from S and the index
    seeds = [int(x.split(",")[1]) for x in lines[1:]]
    assert seeds == [derive_seed(0, FAULTY, i) for i in range(8)]
    # the random onset shift is drawn per run (different runs, different onsets)
    onsets = {x.split(",")[2].split("@")[1].split("s")[0] for x in lines[1:]}
    assert len(onsets) > 1
    # larger thresholds never detect more (onset counts need not be monotone: a higher
    # level can split one excursion into two)
    roc = np.genfromtxt(out / "roc.csv", delimiter=",", names=True)
    assert np.all(np.diff(roc["detection_rate_u1"]) <= 1e-12)
    assert roc["false_alarms"][0] >= roc["false_alarms"][-1]
    assert res.verdict in ("PASS", "FAIL")


def test_same_results_in_a_process_pool_and_with_a_dying_worker(reference, tmp_path,
                                                                 monkeypatch):
    ref, _ = reference
    out = tmp_path / "pool"
    marker = tmp_path / "killed"
    monkeypatch.setenv("FTAVC_TEST_KILL_WORKER_ONCE", str(marker))
    monkeypatch.setenv("FTAVC_TEST_PARENT_PID", str(os.getpid()))
    res = run_campaign(small_demo(), out, runs=8, calibration_runs=4, jobs=2,
                       progress=False)
    assert marker.exists(), "the test hook did not kill a worker"
    assert res.campaign["workers"] == 2
    _same(ref, out)


@pytest.mark.parametrize("processes", [
    False, pytest.param(True, marks=pytest.mark.slow)])  # processes: ~30 s under load
def test_same_results_on_a_dask_local_cluster(reference, tmp_path, processes):
    distributed = pytest.importorskip("distributed")
    ref, _ = reference
    net = {"host": "127.0.0.1"} if processes else {}  # threads: in-process transport
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=processes,
                                  dashboard_address=":0", **net) as cluster, \
            distributed.Client(cluster) as client:
        res = run_campaign(small_demo(), tmp_path / "dask", runs=8, calibration_runs=4,
                           scheduler=client, progress=False)
    assert res.campaign["workers"] == 2
    _same(ref, tmp_path / "dask")


def test_resume_skips_done_runs_and_gives_the_same_files(reference, tmp_path):
    ref, _ = reference
    out = tmp_path / "res"
    part = _partial_dir(out)
    part.mkdir(parents=True)
    shutil.copy(ref / "calibration.json", part / "calibration.json")
    lines = (ref / "runs.jsonl").read_text().splitlines()
    # an interrupted campaign: 3 runs done, the 4th line cut short
    (part / "runs.jsonl").write_text("\n".join(lines[:3]) + "\n" + lines[3][:40])
    res = run_campaign(small_demo(), out, runs=8, calibration_runs=4, resume=True,
                       progress=False)
    assert res.resumed == 3
    assert res.timing["steps"] == 5 * 3751  # only the five missing runs were simulated
    assert not part.exists()
    _same(ref, out)
    # extending a finished campaign with more runs keeps the first eight
    more = run_campaign(small_demo(), out, runs=10, calibration_runs=4, resume=True,
                        progress=False)
    assert more.resumed == 8 and more.campaign["runs"] == 10
    rows = (out / "runs.csv").read_text().splitlines()
    assert rows[:9] == (ref / "runs.csv").read_text().splitlines()


def test_resume_refuses_another_campaign(reference, tmp_path):
    from ftavc.exceptions import ScenarioError

    ref, _ = reference
    out = tmp_path / "other"
    part = _partial_dir(out)
    part.mkdir(parents=True)
    shutil.copy(ref / "calibration.json", part / "calibration.json")
    with pytest.raises(ScenarioError, match="another campaign"):
        run_campaign(small_demo(), out, runs=8, calibration_runs=4, seed=5, resume=True,
                     progress=False)


def test_replay_one_run_alone(reference):
    from ftavc.studies.campaign import replay

    ref, _ = reference
    spec = spec_of(small_demo(), runs=8, calibration_runs=4)
    thr = json.loads((ref / "calibration.json").read_text())["thresholds"]
    row = json.loads((ref / "runs.jsonl").read_text().splitlines()[5])
    res = replay(spec, 5, thr)
    # the same decisions, to the sample: detection times from the replayed run's mode
    for f, bit in (("u1", 1), ("u2", 2)):
        on = int(np.flatnonzero(res.fault_active[:, bit - 1])[0])
        hit = np.flatnonzero(np.asarray(res.mode)[on:] & bit)
        delays = row["faults"][f]["delays"]
        assert len(delays) == min(hit.size, 1)
        if hit.size:
            assert delays[0] == pytest.approx(res.t[on + hit[0]] - res.t[on], abs=1e-12)
    assert res.seed == row["seed"]


def test_cli_campaign_and_input_errors(tmp_path, capsys):
    p = tmp_path / "demo-small.toml"
    p.write_text(small_demo(0.7).text)
    code = main(["campaign", str(p), "--runs", "3", "--calibration-runs", "3", "--out",
                 str(tmp_path / "cli"), "--no-progress", "--quiet"])
    out = capsys.readouterr().out
    assert code in (0, 1) and "campaign demo-small" in out and "u1: detection" in out
    assert main(["campaign", str(p), "--jobs", "0", "--out", str(tmp_path / "x")]) == 2
    assert main(["campaign", "sysid", "--runs", "2", "--out", str(tmp_path / "y")]) == 2
    assert "ftc scenario" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text(small_demo().text.replace("calibration_runs = 50", "calibration_runs = 1"))
    assert main(["campaign", str(bad), "--out", str(tmp_path / "z")]) == 2


def test_sabotage_broken_filter_fails_the_detection_claim(tmp_path, monkeypatch):
    """Thresholds calibrated on the sound filter, faulty runs through a filter whose
    residual gain is cut to 0.1 %: the campaign's detection interval excludes 0.95 and
    the claim fails (the check can fail)."""
    import control

    import ftavc.studies.campaign_runner as cr

    real = cr.design

    def broken(spec, progress=None):
        d = real(spec, progress)
        m = d.mon.monitor
        d.mon = control.ss(m.A, m.B, 1e-3 * np.asarray(m.C), 1e-3 * np.asarray(m.D), m.dt,
                           inputs=m.input_labels, outputs=m.output_labels)
        return d

    monkeypatch.setattr(cr, "design", broken)
    text = small_demo().text
    head, camp = text[: text.index("[campaign]")], text[text.index("[campaign]"):]
    camp = camp.replace("checks = [\n", 'checks = [\n  { metric = "faults.u1.detection_rate_ci'
                        '.1", op = ">=", value = 0.95 },\n', 1)
    sc = parse_scenario(head + camp, source="demo-broken.toml")
    res = run_campaign(sc, tmp_path / "broken", runs=10, calibration_runs=4, progress=False)
    u1 = res.campaign["faults"]["u1"]
    assert u1["detection_rate_ci"][1] < 0.95
    assert res.verdict == "FAIL"
    assert not next(c for c in res.checks if c["metric"] == "faults.u1.detection_rate_ci.1"
                    )["passed"]


def _random_run(rng, n=4000):
    """A run with random mode switches (true, false, late, wrong) and on/off faults."""
    t = np.arange(n) * 2e-4
    fa = np.zeros((n, 2), bool)
    for j in range(2):
        on = int(rng.integers(0, n - 10))
        off = int(rng.integers(on + 1, n + 200))  # may last to the end
        fa[on:min(off, n), j] = True
    mode = np.zeros(n, np.int64)
    for _ in range(int(rng.integers(0, 6))):
        k = int(rng.integers(0, n))
        mode[k:] = int(rng.integers(0, 4))
    return t, mode, fa


def test_compressed_decision_evaluation_equals_the_full_one():
    """``evaluate_faulty_run`` evaluates the decision level on the change points only;
    the events and metrics must equal those of the full record (independent path:
    :func:`evaluate_run` on every sample)."""
    from ftavc.evaluation.campaign import change_points
    from ftavc.evaluation.events import evaluate_run

    rng = np.random.default_rng(3)
    args = ([0, 1], ["u1", "u2"], [0, 1, 2, 3], ["none", "u1", "u2", "u1+u2"])
    for _ in range(200):
        t, mode, fa = _random_run(rng)
        k = change_points(mode, fa)
        assert k.size < t.size
        full = evaluate_run(t, mode, fa, *args, settle=0.05)
        comp = evaluate_run(t[k], mode[k], fa[k], *args, settle=0.05, samples=k)
        assert comp == full


def test_variant_override_and_its_error():
    """``--variant`` picks another variant of the scenario; an unknown one is a named
    ScenarioError listing the variants (before any design work)."""
    from ftavc.exceptions import ScenarioError
    from ftavc.studies.runner import get_scenario

    sc = get_scenario("m3-discrete")
    assert spec_of(sc).variant == "sim-noise"
    assert spec_of(sc, variant="lab").variant == "lab"
    assert spec_of(sc, variant="lab").digest() != spec_of(sc).digest()
    with pytest.raises(ScenarioError, match="not a variant of 'm3-discrete'.*lab"):
        spec_of(sc, variant="nope")


def test_failed_campaign_removes_an_empty_partial_dir_only(tmp_path, monkeypatch):
    """An unreachable scheduler (here: the executor raising before any run) leaves no
    empty ``.<out>.campaign-partial/``; a failure after calibration keeps it (resumable)."""
    import ftavc.studies.campaign_runner as cr

    calls = []
    real = cr.execute_tasks

    def failing(*a, **kw):
        calls.append(1)
        if len(calls) >= fail_at:
            raise OSError("Timed out trying to connect to tcp://127.0.0.1:1")
        return real(*a, **kw)

    monkeypatch.setattr(cr, "execute_tasks", failing)
    out = tmp_path / "c"
    fail_at = 1
    with pytest.raises(OSError, match="127.0.0.1:1"):
        run_campaign(small_demo(0.4), out, runs=2, calibration_runs=2, progress=False)
    assert not _partial_dir(out).exists() and not out.exists()
    calls.clear()
    fail_at = 2  # calibration finishes, the faulty runs fail
    with pytest.raises(OSError):
        run_campaign(small_demo(0.4), out, runs=2, calibration_runs=2, progress=False)
    assert (_partial_dir(out) / "calibration.json").is_file()
