"""Chapter VI completeness (issue 17 items 5 and 7): W_m, the alpha sweep, the stiffness fault.

Fast tests check :mod:`ftavc.studies.parametric_extras` against independent references
(the beam's eigenfrequencies, a hand-built H2 norm, a synthetic entry-time signal); the
slow ones run the studies and sabotage them (every check can fail).
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from ftavc.fdi import parametric as par
from ftavc.models import preset
from ftavc.studies import get_scenario, run_scenario
from ftavc.studies import parametric_extras as ex


@pytest.fixture(scope="module")
def lib3():
    beam = preset("m1", n_modes=3)
    return par.SystemLibrary([
        par.ParametricCase("nominal", beam),
        par.stiffness_case(beam, 0.3, 0.2, 0.35, name="stiffness"),
        par.added_mass_case(beam, 0.1, 0.5325),
    ])


def test_mass_vs_stiffness_angles_from_independent_frequencies(lib3):
    out = ex.mass_vs_stiffness(lib3, "added_mass", "stiffness")
    beam = preset("m1", n_modes=3)
    f0 = np.sqrt(np.linalg.eigvals(-np.asarray(beam.modal_statespace().A)[3:, :3]).real)
    fm = lib3["added_mass"].beam.natural_frequencies_hz * 2 * np.pi
    fs = lib3["stiffness"].beam.natural_frequencies_hz * 2 * np.pi
    sm, ss = fm / np.sort(f0) - 1, fs / np.sort(f0) - 1
    cos = abs(sm @ ss) / np.linalg.norm(sm) / np.linalg.norm(ss)
    assert out["ms_rls_cos"] == pytest.approx(cos, rel=1e-6)
    assert abs(out["ms_mass_signature"][1]) < 1e-4  # mode 2: node at midspan
    assert 0.0 <= out["ms_bj_output_cos"] <= 1.0
    assert out["ms_bj_output_angle_deg"] == pytest.approx(
        np.degrees(np.arccos(out["ms_bj_output_cos"])), abs=1e-9)


def test_modal_weight_zero_has_no_effect_and_positive_damps_mode1(lib3):
    f = np.logspace(0, np.log10(200), 800)
    nat = lib3["nominal"].natural_frequencies_hz
    m0, _ = ex.modal_weight_effect(lib3, 1.0, 0.0, 0.0, 1.0, f, nat)
    assert m0["wm_h2_ratio"] == pytest.approx(1.0, abs=1e-12)
    assert max(abs(x) for x in m0["wm_peak_reduction_db"]) < 1e-9
    m1, curves = ex.modal_weight_effect(lib3, 1.0, 0.0, 1e11, 1.0, f, nat)
    assert m1["wm_damping_with"][0] > 2 * m1["wm_damping_without"][0]
    assert m1["wm_peak_reduction_db"][0] > 3.0
    assert len(curves) == 3


def test_h2_against_frequency_integral(lib3):
    from ftavc.controllers.parametric_library import design_controller_library
    from ftavc.models import frequency_response

    ctrl, _ = design_controller_library(par.SystemLibrary([lib3["nominal"]]))
    cl = ex._closed_loop_d(lib3.statespace("nominal"), ctrl["nominal"])
    w = np.linspace(0, 2 * np.pi * 3000, 400001)
    H = frequency_response(cl, w / (2 * np.pi))
    integral = np.trapezoid(np.sum(np.abs(H) ** 2, axis=(1, 2)), w) / np.pi
    assert ex._h2(cl) == pytest.approx(np.sqrt(integral), rel=2e-3)


def test_entry_time_needs_the_dwell():
    t = np.arange(0, 10, 0.01)
    inside = (t > 3) & ~((t > 4) & (t < 4.1))  # enters at 3, leaves briefly at 4
    assert ex._entry_time(t, inside, 2.0, 0.5) == pytest.approx(1.01, abs=0.011)
    assert ex._entry_time(t, inside, 2.0, 1.5) == pytest.approx(2.1, abs=0.011)
    assert ex._entry_time(t, np.zeros_like(inside), 2.0, 0.5) == np.inf


def test_stiffness_span_off_the_beam_is_a_scenario_error(tmp_path):
    from ftavc.exceptions import ScenarioError

    sc = copy.deepcopy(get_scenario("m5-stiffness"))
    sc.settings["parametric"]["stiffness_span"] = [0.5, 2.0]
    for v in sc.variants:
        v["settings"]["parametric"]["stiffness_span"] = [0.5, 2.0]
    with pytest.raises(ScenarioError, match="stiffness_span"):
        run_scenario(sc, tmp_path, quick=True, progress=False)


# ---------------------------------------------------------------- studies (slow)
def _verdict(sc, out):
    res = run_scenario(sc, out, quick=True, progress=False)
    return res.verdict, json.loads((out / "summary.json").read_text())


def _each(name, fn, calibration_runs=3):
    sc = copy.deepcopy(get_scenario(name))
    for st in [sc.settings] + [v["settings"] for v in sc.variants]:
        st["thresholds"]["calibration_runs"] = calibration_runs
        fn(st)
    return sc


@pytest.mark.slow
def test_m5_stiffness_study_and_sabotage(tmp_path):
    v, s = _verdict(_each("m5-stiffness", lambda st: None), tmp_path / "shipped")
    assert v == "PASS", [c for c in s["claim"]["checks"] if not c["passed"]]
    assert s["runs"]["rls"]["metrics"]["final_mode"] == "stiffness"
    m = s["metrics"]
    assert m["ms_rls_angle_deg"] > 30 and m["ms_bj_output_cos"] > 0.9
    assert (tmp_path / "shipped" / "frf_parametric.png").exists()

    def tiny(st):  # a change no detector can see
        st["parametric"]["stiffness_factor"] = 0.999

    def elsewhere(st):  # a stiffness change that looks like the mass to RLS? no: FAIL
        st["parametric"]["stiffness_span"] = [0.45, 0.6]

    for label, fn in {"tiny": tiny, "elsewhere": elsewhere}.items():
        v, _ = _verdict(_each("m5-stiffness", fn), tmp_path / label)
        assert v == "FAIL", label


@pytest.mark.slow
def test_m5_modal_weight_and_alpha_sweep_checks_can_fail(tmp_path):
    def no_wm(st):  # a W_m too small to matter (the q are ~1e-6 m)
        st["parametric"]["compare_modal_weight"] = 1e2

    def reversed_sweep(st):
        st["parametric"]["rls_alpha_sweep"] = sorted(st["parametric"]["rls_alpha_sweep"],
                                                     reverse=True)

    for label, fn, metric in (("no-wm", no_wm, "study.wm_peak_reduction_db_max"),
                              ("reversed", reversed_sweep,
                               "study.alpha_sweep_noise_monotone")):
        v, s = _verdict(_each("m5-parametric", fn), tmp_path / label)
        assert v == "FAIL", label
        failed = {c["metric"] for c in s["claim"]["checks"] if not c["passed"]}
        assert metric in failed, (label, failed)
    assert (tmp_path / "reversed" / "rls_alpha_sweep.png").exists()


def _reduced(name, keep, calibration_runs=3):
    """Shipped study ``name`` with only the variants ``keep`` and their checks."""
    sc = copy.deepcopy(get_scenario(name))
    sc.variants = [v for v in sc.variants if v["name"] in keep]
    for i, v in enumerate(sc.variants):
        v["primary"] = i == 0
    sc.settings["claim"]["checks"] = [
        c for c in sc.settings["claim"]["checks"]
        if c["metric"].split(".", 1)[0] in set(keep) | {"study"}]
    for st in [sc.settings] + [v["settings"] for v in sc.variants]:
        st["thresholds"]["calibration_runs"] = calibration_runs
    return sc


def _sabotaged(sc, fn):
    return sc.edited(fn)


@pytest.mark.slow
def test_m1_figures_as_drawn_and_sabotage(tmp_path):
    sc = _reduced("m1-figures", ["fig-2-8", "fig-2-5-strain", "fig-2-9"])
    v, s = _verdict(sc, tmp_path / "shipped")
    assert v in ("PASS", "DEVIATION"), [c for c in s["claim"]["checks"] if not c["passed"]]
    # Figure 2-8 (the primary run): the fault at 2 s, one switch after it (recomputed)
    ts = np.load(tmp_path / "shipped" / "timeseries.npz", allow_pickle=True)
    t, mode = ts["t"], ts["mode"]
    k = np.flatnonzero(np.diff(mode))
    assert k.size == 1 and 2.0 < t[k[0] + 1] < 2.1
    # Figure 2-9 timeline as drawn: 0.5 s .. 30 s scaled to the quick 12 s
    ts = np.load(tmp_path / "shipped" / "timeseries_fig-2-9.npz", allow_pickle=True)
    names = list(ts["mode_names"])
    assert names[int(ts["mode"][ts["t"] > 0.5].max())] == "u1+u2"
    assert names[int(ts["mode"][-1])] == "none"

    def no_faults(st):
        st["faults"]["events"] = []

    def other_actuator(st):
        for ev in st["faults"]["events"]:
            ev["actuator"] = 3 - ev["actuator"]

    for label, fn in {"no-faults": no_faults, "other": other_actuator}.items():
        v, _ = _verdict(_sabotaged(sc, fn), tmp_path / label)
        assert v == "FAIL", label


def test_new_figures_have_units_legends_and_log_axes():
    import matplotlib

    matplotlib.use("Agg")
    from ftavc.studies.figures import alpha_sweep_fig, labelled_frf_fig

    f = np.logspace(0, 2, 50)
    fig = labelled_frf_fig(f, {"open loop": 1 / f, "W_m = 0 (eq. 3-6)": 0.5 / f}, "t",
                           natural_hz=[6.5, 26.1])
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and "Hz" in ax.get_xlabel() and "dB" in ax.get_ylabel()
    assert ax.get_legend() is not None
    t = np.linspace(0, 4, 200)
    sw = {"alphas": [1.0, 4.0], "convergence_s": [2.0, np.inf], "noise_pct": [0.1, 0.3],
          "t": t, "rel_tol": 0.02, "frequencies_hz": [np.full((200, 3), 6.0)] * 2}
    fig = alpha_sweep_fig(sw, 2.0, [6.0, 26.0, 58.0])
    a0, a1 = fig.axes[0], fig.axes[1]
    assert a0.get_xscale() == "log" and "1/s" in a0.get_xlabel() and "(s)" in a0.get_ylabel()
    assert "(%)" in fig.axes[2].get_ylabel() and "(Hz)" in a1.get_ylabel()
    assert a0.get_legend() is not None and a1.get_legend() is not None
