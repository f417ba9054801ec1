"""Study ``m3-c2d-vs-direct`` (kind ``c2d``): converted continuous vs direct discrete
Beard-Jones filters (Chapter IV's claim).

The coupling metrics are checked against an independent time-domain reference (the
filters driven by a simulated fault-free / faulty sampled plant), and the claim's
checks are shown to fail when the converted filter is replaced by the direct one.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from ftavc.fdi.bj_design import design_beard_jones
from ftavc.models import discretize, preset
from ftavc.studies.c2d_kind import convert_filter, detection_coupling

DT = 1e-3


@pytest.fixture(scope="module")
def filters():
    beam = preset("m1", n_modes=6).statespace()
    pd = discretize(beam, DT)
    direct = design_beard_jones(pd, [0, 1]).monitor
    ct = design_beard_jones(beam, [0, 1]).monitor
    return pd, direct, {m: convert_filter(ct, DT, m) for m in ("zoh", "tustin", "euler")}


def _residual(pd, mon, fault_on: int | None, seed: int = 0) -> np.ndarray:
    """Residual of ``mon`` on the sampled plant driven by random (d, u) (time domain)."""
    rng = np.random.default_rng(seed)
    n = 3000
    w = rng.standard_normal((pd.ninputs, n))  # d, u1..u3 as commanded (known to the filter)
    applied = w.copy()
    if fault_on is not None:
        applied[1 + fault_on, n // 2:] += 1.0  # unit step fault, not seen by the filter
    y = control.forced_response(pd, T=np.arange(n) * DT, U=applied).outputs
    labels = list(mon.input_labels)
    U = np.vstack([w[list(pd.input_labels).index(lab)] if lab in pd.input_labels
                   else y[list(pd.output_labels).index(lab)] for lab in labels])
    return control.forced_response(mon, T=np.arange(n) * DT, U=U).outputs


def test_direct_filter_is_exact_and_converted_is_not(filters):
    pd, direct, conv = filters
    f = np.linspace(2.0, 400.0, 120)
    md = detection_coupling(pd, direct, [0, 1], f)
    mz = detection_coupling(pd, conv["zoh"], [0, 1], f)
    assert md["nominal_leakage"] < 1e-8 and md["cross_ratio"] < 1e-6
    assert mz["nominal_leakage"] > 1e-2 and mz["cross_ratio"] > 1e-2
    # independent time-domain reference: fault-free residual of the direct filter is
    # zero to rounding, the converted one's is not
    r_d, r_z = _residual(pd, direct, None), _residual(pd, conv["zoh"], None)
    y_scale = np.max(np.abs(control.forced_response(
        pd, T=np.arange(3000) * DT, U=np.random.default_rng(0).standard_normal(
            (pd.ninputs, 3000))).outputs))
    assert np.max(np.abs(r_d)) < 1e-8 * y_scale
    assert np.max(np.abs(r_z)) > 1e-3 * y_scale
    # a step fault on u1 shows in residual 1 only for the direct filter
    r1 = _residual(pd, direct, 0)[:, -500:]
    assert np.mean(r1[0]) == pytest.approx(1.0, abs=0.05) and np.max(np.abs(r1[1])) < 1e-6


def test_poles_zoh_tustin_keep_stability_euler_does_not(filters):
    pd, direct, conv = filters
    rho = {m: np.max(np.abs(np.linalg.eigvals(s.A))) for m, s in conv.items()}
    assert rho["zoh"] <= 1 + 1e-9 and rho["tustin"] <= 1 + 1e-9
    assert rho["euler"] > 1.0  # forward Euler: |1 + T lambda| > 1 for the fast modes (1.18 here)


def test_sabotage_direct_filter_as_c2d_fails_the_claim(filters):
    """The claim's leakage / coupling checks fail when the 'converted' filter is exact."""
    from ftavc.studies import check_claims, get_scenario
    from ftavc.studies.runner import claim_verdict

    pd, direct, _ = filters
    f = np.linspace(2.0, 400.0, 120)
    sab = detection_coupling(pd, direct, [0, 1], f)
    study = {f"c2d_zoh_{k}": v for k, v in sab.items()}
    study.update({f"direct_{k}": v for k, v in sab.items()})
    checks = [c for c in get_scenario("m3-c2d-vs-direct").settings["claim"]["checks"]
              if c["metric"].startswith("study.c2d_zoh_") and not c.get("deviation")]
    assert len(checks) == 2
    res = check_claims(checks, {}, study, "direct")
    assert not any(r["passed"] for r in res)
    assert claim_verdict(res)[0] == "FAIL"


@pytest.mark.slow
def test_study_runs_with_declared_deviation(tmp_path):
    from ftavc.studies.runner import run_scenario

    r = run_scenario("m3-c2d-vs-direct", tmp_path / "out", quick=True, progress=False)
    s = r.summary
    assert r.verdict == "DEVIATION", s["claim"]["failed_unexpected"]
    assert s["claim"]["failed_known_deviations"] == ["study.c2d_zoh_spectral_radius"]
    assert s["metrics"]["c2d_euler_spectral_radius"] > 1.0
