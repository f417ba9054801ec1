"""Dissertation Figures 4-6, 5-4, 5-7 and 5-10 (issue 17 item 3): metrics and figures.

Fast tests check :mod:`ftavc.studies.extra_figures` against synthetic signals with a
known answer (a cross residual with a known gain, correlated noise the estimate must
remove, known RMS ratios), the figure builders by matplotlib introspection, the scenario
errors, and ``[controller] reconfigure = false`` in a real loop. The slow ones run the
reduced m3 / m4 studies and sabotage them: every new check can fail.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from ftavc.exceptions import ScenarioError
from ftavc.modes import FaultMode
from ftavc.studies import extra_figures as xf
from ftavc.studies import get_scenario, parse_scenario, run_scenario


def _arrays(k: float = -0.3, n: int = 20000, dt: float = 1e-3, seed: int = 0,
            noise_corr: float = 0.5) -> dict:
    """Two residuals: u1 alone on 5-10 s, u2 alone on 12-20 s; r2 = k r1 while u1 is on,
    r1 = 0.1 r2 while u2 is on; fault-free noise correlated (r2 noise has noise_corr x
    r1's noise in it: the estimate must not count it)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    fa = np.zeros((n, 2), bool)
    fa[(t >= 5) & (t < 10), 0] = True
    fa[t >= 12, 1] = True
    e1, e2 = rng.standard_normal(n) * 0.2, rng.standard_normal(n) * 0.2
    e2 = e2 + noise_corr * e1
    s1 = np.sin(2 * np.pi * 7 * t) + 0.5 * rng.standard_normal(n)
    s2 = np.sin(2 * np.pi * 3 * t + 1) + 0.5 * rng.standard_normal(n)
    r1 = e1 + fa[:, 0] * s1 + fa[:, 1] * 0.1 * s2
    r2 = e2 + fa[:, 0] * k * s1 + fa[:, 1] * s2
    mode = fa[:, 0] * 1 + fa[:, 1] * 2
    y = np.c_[np.sin(t) * (1 + (t > 12)), np.cos(t), 0.5 * np.sin(3 * t)]
    return {"t": t, "residual_raw": np.c_[r1, r2], "residual": np.abs(np.c_[r1, r2]),
            "fault_active": fa, "fault_names": ["u1", "u2"], "threshold": [1.0, 1.0],
            "discrete": fa, "mode": mode, "mode_codes": np.array([0, 1, 2, 3]),
            "mode_names": ["none", "u1", "u2", "u1+u2"], "y": y}


def test_cross_gain_recovers_a_known_gain_and_removes_noise_correlation():
    a = _arrays(k=-0.3)
    m = xf.cross_residual_gains(a)
    g, ci = m["cross_residual_gain"], m["cross_residual_gain_ci"]
    # the fault part of r1 has variance 0.5 + 0.25; r2's fault part is -0.3 of it
    assert g["u1->u2"] == pytest.approx(-0.3, abs=0.03)
    assert ci["u1->u2"][0] < -0.3 < ci["u1->u2"][1] < 0
    assert g["u2->u1"] == pytest.approx(0.1, abs=0.03)
    assert m["cross_residual_gain_max"] == pytest.approx(g["u2->u1"])
    assert m["cross_residual_negative"] is False  # u2 -> u1 is positive
    # a plain regression would see the noise correlation (0.5 x var(e1) / var(r1))
    w = (a["t"] >= 5.1) & (a["t"] < 10)
    r = a["residual_raw"][w]
    naive = float(np.mean(r[:, 1] * r[:, 0]) / np.mean(r[:, 0] ** 2))
    assert naive - g["u1->u2"] > 0.02


def test_cross_gain_zero_for_blind_residuals_and_negative_flag():
    a = _arrays(k=0.0, noise_corr=0.0)
    m = xf.cross_residual_gains(a)
    lo, hi = m["cross_residual_gain_ci"]["u1->u2"]
    assert lo < 0 < hi and abs(m["cross_residual_gain"]["u1->u2"]) < 0.02
    b = _arrays(k=-0.5)
    b["residual_raw"][:, 0] -= b["fault_active"][:, 1] * 0.3 * b["residual_raw"][:, 1]
    mb = xf.cross_residual_gains(b)
    assert mb["cross_residual_gain"]["u2->u1"] < 0 and mb["cross_residual_negative"] is True
    # exact and noise-free: the gain is the exact ratio
    c = _arrays(k=-0.25)
    c["residual_raw"] = np.c_[c["fault_active"][:, 0] * np.sin(c["t"] * 40),
                              c["fault_active"][:, 0] * -0.25 * np.sin(c["t"] * 40)]
    mc = xf.cross_residual_gains(c)
    assert mc["cross_residual_gain"] == {"u1->u2": pytest.approx(-0.25, rel=1e-9)}


def test_cross_gain_guard_and_short_windows():
    a = _arrays()
    assert xf.cross_residual_gains(a, min_samples=10 ** 6) == {}
    fa = np.asarray(a["fault_active"])
    base, wins = xf._windows(a["t"], fa, 0.0, guard=0.5)
    assert not wins[0][(a["t"] >= 5) & (a["t"] < 5.5)].any()
    assert wins[0][(a["t"] >= 5.5) & (a["t"] < 10)].all()
    assert not base[(a["t"] >= 10) & (a["t"] < 10.5)].any()


def test_finite_state_numbering_is_chapter_v():
    codes = [FaultMode(m).code for m in ((), (0,), (1,), (0, 1))]
    assert list(xf.finite_state(np.array(codes))) == [1, 2, 3, 4]


def test_sensor_rms_ratio_against_hand_computation():
    a = _arrays()
    t, y = a["t"], a["y"]
    pre, post = (t >= 0.0) & (t < 5.0), t >= 12.5
    want = np.sqrt(np.mean(y[post] ** 2, axis=0) / np.mean(y[pre] ** 2, axis=0))
    m = xf.sensor_rms_ratio(a)
    assert m["sensor_rms_ratio"] == pytest.approx(list(want), rel=1e-12)
    assert xf.sensor_rms_ratio(a, sensor=1)["sensor_rms_ratio"] == pytest.approx(want[0])
    assert want[0] > 1.5  # y1 doubles after 12 s in the synthetic record


def test_figure_builders():
    a = _arrays()
    m = xf.cross_residual_gains(a)
    fig = xf.signed_residual_fig(a, "t", m["cross_residual_gain"])
    assert len(fig.axes) == 3 and fig.axes[1].get_ylabel().startswith("r_u1")
    labels = [ln.get_label() for ln in fig.axes[2].get_lines()]
    assert any("x residual u1 (u1 failed)" in s for s in labels)
    fig = xf.fsm_fig(a, "t", sensor=2)
    assert [ax.get_ylabel() for ax in fig.axes][3] == "y2 (V)"
    ticks = [tk.get_text() for tk in fig.axes[2].get_yticklabels()]
    assert ticks[0].startswith("1:") and ticks[-1].startswith("4:")
    fig = xf.sensors_fig(a, "t")
    assert [ax.get_ylabel() for ax in fig.axes] == ["y1 (V)", "y2 (V)", "y3 (V)"]
    import matplotlib.pyplot as plt

    plt.close("all")


def test_figure_keys_are_checked_before_any_work():
    base = get_scenario("m4-h2-ftc").text
    bad = base.replace('fsm_figure_runs = ["fig-5-7"]', 'fsm_figure_runs = ["fig-5-8"]')
    with pytest.raises(ScenarioError, match="no variant 'fig-5-8'"):
        parse_scenario(bad)
    bad = base.replace("frf_sensors = [2]", "frf_sensors = [4]")
    with pytest.raises(ScenarioError, match="sensor 4 must be 1..3"):
        xf.check_run_names(parse_scenario(bad))
    beam = parse_scenario("[study]\nfrf_sensors = [1]\n")
    with pytest.raises(ScenarioError, match="needs an identified model"):
        xf.check_run_names(beam)
    with pytest.raises(ScenarioError, match="fsm_figure_sensor"):
        parse_scenario("[study]\nfsm_figure_sensor = 0\n")
    with pytest.raises(ScenarioError, match="reconfigure"):
        parse_scenario("[controller]\nreconfigure = 1\n")


def test_no_reconfiguration_keeps_commanding_the_failed_actuator(tmp_path):
    """``reconfigure = false``: after the supervisor declares u1, the controller in force
    is still the nominal one (u1 stays commanded); the default switches (u1 not
    commanded any more)."""
    sc = copy.deepcopy(get_scenario("m2-high-order"))
    sc.variants = [copy.deepcopy(sc.primary)]
    sc.variants[0]["primary"] = True
    v = sc.variants[0]["settings"]
    v["thresholds"]["calibration_runs"] = 3
    v["faults"]["events"] = [dict(v["faults"]["events"][0], actuator=1, kind="disconnect")]
    v["claim"]["checks"] = [{"metric": "main.bounded", "op": "==", "value": True}]
    sc.settings = copy.deepcopy(v)
    out = {}
    for flag in (True, False):
        w = copy.deepcopy(sc)
        for st in [w.settings, w.variants[0]["settings"]]:
            st["controller"]["reconfigure"] = flag
        run_scenario(w, tmp_path / str(flag), quick=True, progress=False)
        name = json.loads((tmp_path / str(flag) / "summary.json").read_text())["runs"]
        with np.load(tmp_path / str(flag) / name[next(iter(name))]["timeseries"]) as z:
            out[flag] = {k: z[k] for k in ("t", "mode", "u_cmd")}
    for flag, z in out.items():
        declared = (z["mode"] & 1).astype(bool)
        assert declared.sum() > 20, flag  # u1 is declared in both
        after = z["u_cmd"][declared, 0]
        if flag:
            assert np.max(np.abs(after)) == 0.0
        else:
            assert np.sqrt(np.mean(after ** 2)) > 1e-3


# ---------------------------------------------------------------- the studies (slow)


def _reduced(name: str, keep: list[str], checks: list[str], quick_duration=None):
    sc = copy.deepcopy(get_scenario(name))
    sc.variants = [v for v in sc.variants if v["name"] in keep]
    for i, v in enumerate(sc.variants):
        v["primary"] = i == 0
    sc.settings["claim"]["checks"] = [c for c in sc.settings["claim"]["checks"]
                                      if c["metric"] in checks]
    assert len(sc.settings["claim"]["checks"]) == len(checks)
    for st in [sc.settings] + [v["settings"] for v in sc.variants]:
        st["thresholds"]["calibration_runs"] = 3
        if quick_duration:
            st["run"]["quick_duration"] = quick_duration
    return sc


def _verdict(sc, out, fn=None) -> tuple[str, dict]:
    sc = sc.edited(fn) if fn else sc
    res = run_scenario(sc, out, quick=True, progress=False)
    return res.verdict, json.loads((out / "summary.json").read_text())


@pytest.mark.slow
def test_fig_4_6_cross_residual_checks_can_fail(tmp_path):
    sign = "fig-4-6.cross_residual_gain_hi.u1->u2"
    exact = "sim.cross_residual_gain_abs_max"
    sc = _reduced("m3-discrete", ["fig-4-6", "sim"], [sign, exact])
    v, s = _verdict(sc, tmp_path / "shipped")
    assert v == "PASS", s["claim"]
    assert (tmp_path / "shipped" / "signed_residuals_fig-4-6.png").stat().st_size > 10_000
    g = s["runs"]["fig-4-6"]["metrics"]["cross_residual_gain"]["u1->u2"]
    assert g < 0
    # recomputed from the file: least squares of r2 on r1 over u1's window minus the
    # fault-free cross moment (0.1 s after each fault edge left out)
    with np.load(tmp_path / "shipped" / s["runs"]["fig-4-6"]["timeseries"]) as z:
        t, r, fa = z["t"], z["residual_raw"], z["fault_active"].astype(bool)
    edge = t[np.flatnonzero(np.any(np.diff(fa, axis=0), axis=1)) + 1]
    near = np.any((t[:, None] >= edge) & (t[:, None] < edge + 0.1), axis=1)
    settle = sc.variants[0]["settings"]["run"]["settle"] * 3.6 / 18.0  # --quick scales it
    ok = (t >= settle) & ~near
    w1, w0 = ok & fa[:, 0] & ~fa[:, 1], ok & ~fa.any(axis=1)
    a1, a0 = r[w1] - r[w1].mean(0), r[w0] - r[w0].mean(0)
    want = ((a1[:, 1] @ a1[:, 0]) / w1.sum() - (a0[:, 1] @ a0[:, 0]) / w0.sum()) / (
        (a1[:, 0] @ a1[:, 0]) / w1.sum() - (a0[:, 0] @ a0[:, 0]) / w0.sum())
    assert g == pytest.approx(want, rel=1e-9)

    def exact_plant(st):  # the lab replaced by the filters' own model: no cross residual
        st["plant"]["source"] = "identified"

    def noisy_sim(st):  # sensor noise on the simulation: the cross residual is not zero
        st["noise"]["sensor_rms"], st["noise"]["relative"] = 0.05, True

    v1, s1 = _verdict(sc, tmp_path / "exact", exact_plant)
    assert v1 == "FAIL" and s1["claim"]["failed_unexpected"] == [sign]
    v2, s2 = _verdict(sc, tmp_path / "noisy", noisy_sim)
    assert v2 == "FAIL" and exact in s2["claim"]["failed_unexpected"]


@pytest.mark.slow
def test_fig_5_4_5_7_5_10_checks_can_fail(tmp_path):
    checks = ["fig-5-7.mode_sequence", "fig-5-7.false_alarms", "fig-5-7.bounded",
              "study.fit_d_to_sensor_min_pct"]
    sc = _reduced("m4-h2-ftc", ["fig-5-7"], checks, quick_duration=4.0)
    sc.settings["study"]["sensor_figure_runs"] = ["fig-5-7"]
    v, s = _verdict(sc, tmp_path / "shipped")
    assert v == "PASS", s["claim"]
    for f in ("finite_state_fig-5-7.png", "sensors_fig-5-7.png", "frf_d_sensor2.png"):
        assert (tmp_path / "shipped" / f).stat().st_size > 10_000, f
    m = s["runs"]["fig-5-7"]["metrics"]
    assert len(m["sensor_rms_ratio"]) == 3
    with np.load(tmp_path / "shipped" / s["runs"]["fig-5-7"]["timeseries"]) as z:  # 1 -> 3
        assert list(np.unique(xf.finite_state(z["mode"]))) == [1, 3]
        assert z["discrete"][-1].tolist() == [False, True]

    def moved(st):  # actuator 1 fails instead: finite state 1 -> 2
        st["faults"]["events"][0]["actuator"] = 1

    def tiny_model(st):  # a 4-state identified model cannot match sensor 2's response
        st["identification"]["order"] = 4

    v1, s1 = _verdict(sc, tmp_path / "moved", moved)
    assert v1 == "FAIL" and "fig-5-7.mode_sequence" in s1["claim"]["failed_unexpected"]
    v2, s2 = _verdict(sc, tmp_path / "tiny", tiny_model)
    assert v2 == "FAIL" and "study.fit_d_to_sensor_min_pct" in s2["claim"]["failed_unexpected"]
