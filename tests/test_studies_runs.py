"""Every dissertation study, run in --quick form; each claim re-checked from the files.

The checks here do not use the objects the runs produced: they load ``summary.json``
and the ``timeseries*.npz`` files and recompute the mode sequences, switch counts,
detection delays and false alarms with small independent routines, then compare them
with what the summary reports and with what the study claims.
"""

from __future__ import annotations

import base64
import json
import re
from pathlib import Path

import numpy as np
import pytest

from ftavc.studies import NotAvailableError, run_study

pytestmark = pytest.mark.slow


# ---------------------------------------------------------------- independent recomputation
def _load(out: Path, run: str, summary: dict) -> dict:
    name = summary["runs"][run]["timeseries"]
    with np.load(out / name, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _names(ts) -> dict[int, str]:
    return {int(c): str(n) for c, n in zip(ts["mode_codes"], ts["mode_names"])}


def _sequence(ts) -> list[str]:
    m = ts["mode"]
    keep = np.r_[True, m[1:] != m[:-1]]
    names = _names(ts)
    return [names[int(c)] for c in m[keep]]


def _expected_codes(ts) -> list[int]:
    fa = ts["fault_active"].astype(bool)
    bits = ts["fault_bits"].astype(int)
    code = (fa * (1 << bits)[None, :]).sum(axis=1) if fa.size else np.zeros(len(ts["t"]), int)
    keep = np.r_[True, code[1:] != code[:-1]]
    return [int(c) for c in code[keep]]


def _observed_codes(ts) -> list[int]:
    m = ts["mode"].astype(int)
    keep = np.r_[True, m[1:] != m[:-1]]
    return [int(c) for c in m[keep]]


def _delays(ts) -> list[float | None]:
    """Per rising edge of fault_active: time until the mode holds the fault's bit."""
    t, m = ts["t"], ts["mode"].astype(int)
    out = []
    for j, b in enumerate(ts["fault_bits"].astype(int)):
        col = ts["fault_active"][:, j].astype(bool)
        for k in np.flatnonzero(np.diff(np.r_[False, col].astype(int)) == 1):
            end = k + (np.flatnonzero(~col[k:])[0] if (~col[k:]).any() else len(t) - k)
            hit = np.flatnonzero(m[k:end] & (1 << b))
            out.append(float(t[k + hit[0]] - t[k]) if hit.size else None)
    return out


def _false_alarms(ts, settle: float = 0.0) -> int:
    t, m = ts["t"], ts["mode"].astype(int)
    fa = ts["fault_active"].astype(bool)
    bits = ts["fault_bits"].astype(int)
    active = (fa * (1 << bits)[None, :]).sum(axis=1) if fa.size else np.zeros(len(t), int)
    n = 0
    for k in np.flatnonzero(m[1:] != m[:-1]) + 1:
        if (m[k] & ~m[k - 1] & ~active[k]) and t[k] >= settle:
            n += 1
    return n


def _verify_claim(out: Path) -> dict:
    """Recompute every run's event metrics from the files; check the summary and claim."""
    s = json.loads((out / "summary.json").read_text())
    html = (out / "report.html").read_text()
    assert ("Claim: PASS" in html) == s["claim"]["passed"]
    pngs = sorted(out.glob("*.png"))
    assert pngs and html.count("data:image/png;base64,") >= len(pngs)
    first = re.search(r"data:image/png;base64,([A-Za-z0-9+/=]+)", html).group(1)
    assert base64.b64decode(first)[:8] == b"\x89PNG\r\n\x1a\n"
    recomputed = {}
    for run, info in s["runs"].items():
        ts = _load(out, run, s)
        n = ts["t"].size
        assert ts["mode"].shape == (n,) and ts["residual"].shape[0] == n
        assert ts["fault_active"].shape == (n, ts["fault_names"].size)
        m = info["metrics"]
        r = {"mode_sequence": _sequence(ts),
             "mode_sequence_ok": _observed_codes(ts) == _expected_codes(ts),
             "switches": int(np.count_nonzero(np.diff(ts["mode"])))}
        d = _delays(ts)
        if d:
            r["detected"] = all(x is not None for x in d)
            # a missed fault is an infinite delay (JSON: null), never the largest seen one
            r["max_detection_delay"] = max(d) if r["detected"] else None
        for k, v in r.items():
            if isinstance(v, float):
                assert m[k] == pytest.approx(v, abs=1e-9), (run, k)
            else:
                assert m[k] == v, (run, k, m[k], v)
        settle = 0.0
        fa_all = _false_alarms(ts, settle)
        assert m["false_alarms"] <= fa_all  # the summary may exclude a start-up window
        if "y" in ts:
            finite = bool(np.all(np.isfinite(ts["y"])))
            if not finite:
                assert m["bounded"] is False
        recomputed[run] = r
    # the verdict, recomputed from the checks: PASS / DEVIATION (only declared
    # deviations failed) / FAIL; a shipped study must not FAIL
    failed = [c for c in s["claim"]["checks"] if not c["passed"]]
    verdict = ("FAIL" if any(not c.get("deviation") for c in failed) else
               "DEVIATION" if failed else "PASS")
    assert s["claim"]["verdict"] == verdict, (s["study"], failed)
    assert verdict != "FAIL", (s["study"], [c["metric"] for c in failed])
    assert s["claim"]["failed_known_deviations"] == [c["metric"] for c in failed]
    assert ("Claim: " + verdict) in html
    return s


def _run(name: str, tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp(name)
    try:
        run_study(name, out, quick=True, progress=False)
    except NotAvailableError as exc:  # a lower layer is missing in this installation
        pytest.fail(f"{name}: {exc}")
    return out, _verify_claim(out)


# ---------------------------------------------------------------- studies
def test_m2_high_order(tmp_path_factory):
    out, s = _run("m2-high-order", tmp_path_factory)
    ts = _load(out, "main", s)
    assert _sequence(ts) == ["none", "u1", "u1+u2"]
    d = _delays(ts)
    assert len(d) == 2 and all(x is not None and x <= 0.05 for x in d)
    assert s["metrics"]["frf_order_ok"] is True
    assert (out / "frf_modes.png").exists()


def test_m2_high_order_is_deterministic(tmp_path_factory):
    a = tmp_path_factory.mktemp("det_a")
    b = tmp_path_factory.mktemp("det_b")
    c = tmp_path_factory.mktemp("det_c")
    run_study("m2-high-order", a, seed=5, quick=True, progress=False)
    run_study("m2-high-order", b, seed=5, quick=True, progress=False)
    run_study("m2-high-order", c, seed=6, quick=True, progress=False)
    za, zb, zc = (np.load(p / "timeseries.npz") for p in (a, b, c))
    assert sorted(za.files) == sorted(zb.files)
    for k in za.files:
        assert np.array_equal(za[k], zb[k]), k
    assert not np.array_equal(za["y"], zc["y"])
    assert json.loads((a / "summary.json").read_text())["seed"] == 5


def test_m1_parity_vs_bj(tmp_path_factory):
    out, s = _run("m1-parity-vs-bj", tmp_path_factory)
    bj = _load(out, "bj-sequence", s)
    assert _sequence(bj) == ["none", "u1", "u1+u2", "u2", "none"]
    # Figure 2-11 from the residual arrays, all three modes: steady |r_u2| / |r_u1| after
    # the u1 fault; each check's outcome must match the comparison recomputed here
    checks = {c["metric"]: c for c in s["claim"]["checks"]}
    for k in (1, 2, 3):
        ratio = {}
        for run in (f"bj-mismatch-m{k}", f"parity-mismatch-m{k}"):
            ts = _load(out, run, s)
            t, r = ts["t"], np.abs(ts["residual"])
            sel = t >= 0.5 * (1.0 + t[-1])  # second half of the window after the 1 s onset
            ratio[run] = np.sqrt(np.mean(r[sel, 1] ** 2)) / np.sqrt(np.mean(r[sel, 0] ** 2))
            assert ratio[run] == pytest.approx(s["runs"][run]["metrics"]["cross_talk"],
                                               rel=1e-3)
        holds = ratio[f"parity-mismatch-m{k}"] > 2 * ratio[f"bj-mismatch-m{k}"]
        assert checks[f"parity-mismatch-m{k}.cross_talk"]["passed"] == holds, k


def test_m2_truncated(tmp_path_factory):
    out, s = _run("m2-truncated", tmp_path_factory)
    for run in ("raw", "lowpass"):
        ts = _load(out, run, s)
        first = ts["t"][np.argmax(ts["fault_active"].any(axis=1))]
        # Figure 3-6: no false positive declared before the first fault (recomputed)
        m = ts["mode"].astype(int)
        assert not np.any(m[ts["t"] < first])
        # every injected fault detected
        assert all(x is not None for x in _delays(ts)), run
    # Figure 3-7: a fault that is not present declared (recomputed from the arrays)
    assert _false_alarms(_load(out, "raw", s)) > 0
    m = s["runs"]
    assert m["lowpass"]["metrics"]["calibration_peak_max"] < m["raw"]["metrics"][
        "calibration_peak_max"]


def test_m2_feedthrough(tmp_path_factory):
    out, s = _run("m2-feedthrough", tmp_path_factory)
    assert s["metrics"]["model_D_norm"] > 0 and s["metrics"]["filter_augmented"]
    ts = _load(out, "main", s)
    assert _sequence(ts) == ["none", "u1", "u1+u2", "u2", "none"]


def test_sysid(tmp_path_factory):
    out, s = _run("sysid", tmp_path_factory)
    m = s["metrics"]
    assert m["D_norm"] > 0 and m["stable"] and m["order"] == 36
    assert (out / "frf_d_y1.png").exists() and (out / "frf_d_y4.png").exists()
    ts = _load(out, "main", s)
    y, yh = ts["y"], ts["y_model"]
    fit = 100 * (1 - np.linalg.norm(y - yh, axis=0) / np.linalg.norm(y - y.mean(0), axis=0))
    assert np.all(fit > 80)  # whole record (incl. the estimation part), from the files


def _noise_swamps_fault(ts, debounce: float = 0.01) -> bool:
    """The documented deviation: after the faults no residual stays above its threshold
    for the debounce time (the calibrated thresholds lie above the fault's residual)."""
    after = ts["fault_active"].any(axis=1)
    over = np.abs(ts["residual"][after]) >= ts["threshold"][None, :]
    n_hold = int(round(debounce / float(ts["t"][1] - ts["t"][0])))
    for col in over.T:
        run = 0
        for v in col:
            run = run + 1 if v else 0
            if run >= n_hold:
                return False
    return True


def test_m3_discrete(tmp_path_factory):
    out, s = _run("m3-discrete", tmp_path_factory)
    for run in ("sim", "sim-noise", "lab"):  # dedicated bank: noise-free, noisy, laboratory
        ts = _load(out, run, s)
        assert _sequence(ts) == ["none", "u1", "u1+u2"], run
        assert all(d is not None and d <= 0.5 for d in _delays(ts)), run
    ts = _load(out, "lab-single", s)  # the dissertation's single filter: known deviation
    check = next(c for c in s["claim"]["checks"] if c["metric"] == "lab-single.mode_sequence")
    assert check["passed"] == (_sequence(ts) == ["none", "u1", "u1+u2"])
    # the declared cause, recomputed: the thresholds lie above every post-fault residual
    assert check["passed"] or _noise_swamps_fault(ts)


def test_m4_h2_ftc(tmp_path_factory):
    out, s = _run("m4-h2-ftc", tmp_path_factory)
    assert (out / "frf_modes.png").exists()
    assert s["metrics"]["frf_order_ok"] is True  # Figure 5-11 ordering
    for run in ("main", "decentralised"):  # centralised and block-diagonal H2 libraries
        ts = _load(out, run, s)
        assert _sequence(ts) == ["none", "u2", "u1+u2"], run
        assert np.all(np.isfinite(ts["u_cmd"])) and np.abs(ts["y"]).max() < 1e3, run
    dec = s["runs"]["decentralised"]["design"]["controllers"]
    assert all(r["method"].startswith("decentralised") for k, r in dec.items()
               if isinstance(r, dict) and "method" in r)
    ts = _load(out, "single", s)
    check = next(c for c in s["claim"]["checks"] if c["metric"] == "single.mode_sequence")
    assert check["passed"] == (_sequence(ts) == ["none", "u2", "u1+u2"])
    assert check["passed"] or _noise_swamps_fault(ts)  # the declared cause, recomputed


def test_m5_parametric(tmp_path_factory):
    out, s = _run("m5-parametric", tmp_path_factory)
    for run in ("rls", "bj"):
        ts = _load(out, run, s)
        assert _sequence(ts) == ["nominal", "added_mass"]
        onset = ts["t"][np.argmax(ts["fault_active"][:, 0])]
        assert onset == pytest.approx(2.0, abs=1e-3)
    m = s["metrics"]
    assert m["rls_mode2_change_pct"] < 0.5
    # isolability as measured: BJ rank against the number of sensors (recomputed from the
    # singular values), RLS signature angles against twice the estimate's angular error
    sv = np.asarray(m["bj_direction_singular_values"])
    assert m["bj_rank_all_positions"] == int(np.sum(sv > 1e-6 * sv[0])) <= m["n_sensors"]
    assert m["bj_location_isolable"] == (m["bj_rank_all_positions"] >= m["n_positions"])
    assert m["rls_location_isolable"] == (
        m["rls_signature_min_angle_deg"] > 2 * m["rls_signature_error_deg"])
    for run in ("rls", "bj"):
        assert s["runs"][run]["metrics"]["prefix_consistent"] is True


def test_demo(tmp_path_factory):
    out, s = _run("demo", tmp_path_factory)
    ts = _load(out, "main", s)
    assert _sequence(ts) == ["none", "u1", "u1+u2"]
    assert np.all(ts["u_applied"][ts["fault_active"][:, 0], 0] == 0)  # unplugged
