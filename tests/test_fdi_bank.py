"""Automatic Beard-Jones filter banks (ftavc.fdi.design_filter_bank, Ch. III / V).

References computed here, independently of the bank's own bookkeeping: the fault ->
output frequency responses of plant and monitor in series, built from the plant's own
``B`` columns and the monitor's matrices; the invariant zeros of the single-filter set
(SLICOT through python-control's zeros of the square system); the signature table written
out by hand.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from ftavc.exceptions import DetectabilityError, ModelError
from ftavc.fdi import FilterBank, design_beard_jones, design_filter_bank
from ftavc.models import frequency_response, input_indices, preset


@pytest.fixture(scope="module")
def beam20():
    return preset("m1", n_modes=20).statespace()


def _fault_to_outputs(sys, mon, faults, freqs):
    """|fault j -> monitor output i| over freqs (plant and monitor in series)."""
    A0, B0, C0 = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C))
    iu = input_indices(sys, "u")
    yc = [list(mon.input_labels).index(lab) for lab in sys.output_labels]
    By = np.asarray(mon.B, float)[:, yc]
    Dy = np.asarray(mon.D, float)[:, yc]
    n0, nm = A0.shape[0], mon.nstates
    A = np.block([[A0, np.zeros((n0, nm))], [By @ C0, np.asarray(mon.A, float)]])
    B = np.vstack([B0[:, [iu[j] for j in faults]], np.zeros((nm, len(faults)))])
    C = np.hstack([Dy @ C0, np.asarray(mon.C, float)])
    return np.abs(frequency_response(control.ss(A, B, C, 0), freqs))


def test_unknown_disturbance_single_impossible_bank_decouples(beam20):
    # the single filter for {d, u1, u2} has unstable fixed eigenvalues: the design refuses
    with pytest.raises(DetectabilityError, match="unstable"):
        design_beard_jones(beam20, [0, 1], disturbance="fault")
    # independent reference: the square system (A, [b_d b1 b2], C) has RHP zeros
    iu, idd = input_indices(beam20, "u"), input_indices(beam20, "d")
    B = np.asarray(beam20.B)[:, idd + iu[:2]]
    z = control.ss(beam20.A, B, beam20.C, np.zeros((3, 3))).zeros()
    assert np.sum(np.real(z) > 1.0) >= 1
    bank = design_filter_bank(beam20, [0, 1], disturbance="fault")
    assert isinstance(bank, FilterBank)
    assert bank.scheme == "dedicated" and bank.diagonal
    assert bank.single_filter["possible"] is False
    assert bank.single_filter["condition"] == "unstable_fixed_eigenvalues"
    assert bank.single_filter["n_unstable_fixed"] == 12
    assert bank.blind_to == [["u2"], ["u1"]]
    assert bank.groups == [["u1"], ["u2"]]
    # the monitor does not use the (unmeasured) disturbance
    assert bank.monitor.input_labels == ["u1", "u2", "u3", "y1", "y2", "y3"]
    # decoupling, measured independently: fault j -> output i (i != j) is round-off
    f = np.geomspace(0.5, 2000.0, 60)
    H = _fault_to_outputs(beam20, bank.monitor, [0, 1], f).max(axis=0)
    assert H[0, 1] < 1e-8 * H[0, 0] and H[1, 0] < 1e-8 * H[1, 1]
    # and blind to the disturbance
    Hd = _disturbance_to_outputs(beam20, bank.monitor, f)
    assert np.all(Hd < 1e-8 * np.diag(H))
    assert bank.info["max_decoupled_gain"] < 1e-8
    assert max(bank.info["invariance_residual"]) < 1e-9


def _disturbance_to_outputs(sys, mon, freqs):
    A0, B0, C0 = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C))
    idd = input_indices(sys, "d")
    yc = [list(mon.input_labels).index(lab) for lab in sys.output_labels]
    By = np.asarray(mon.B, float)[:, yc]
    Dy = np.asarray(mon.D, float)[:, yc]
    n0, nm = A0.shape[0], mon.nstates
    A = np.block([[A0, np.zeros((n0, nm))], [By @ C0, np.asarray(mon.A, float)]])
    B = np.vstack([B0[:, idd], np.zeros((nm, len(idd)))])
    C = np.hstack([Dy @ C0, np.asarray(mon.C, float)])
    return np.abs(frequency_response(control.ss(A, B, C, 0), freqs)).max(axis=0)[:, 0]


def test_mutually_detectable_set_gives_one_filter(beam20):
    bank = design_filter_bank(beam20, [0, 1])
    assert bank.scheme == "single" and len(bank.filters) == 1 and bank.diagonal
    assert bank.single_filter["possible"] is True
    single = design_beard_jones(beam20, [0, 1])
    np.testing.assert_allclose(np.asarray(bank.monitor.A), np.asarray(single.monitor.A))
    forced = design_filter_bank(beam20, [0, 1], scheme="bank")
    assert forced.scheme == "dedicated" and len(forced.filters) == 2


def test_structured_residual_set_more_faults_than_outputs():
    """Three actuators and an unknown disturbance on three sensors: 4 directions > 3
    outputs. Each filter can confine the disturbance and one other actuator only: a
    structured residual set; single faults isolable, double faults not (hand table)."""
    sys = preset("m1", n_modes=3).statespace()
    bank = design_filter_bank(sys, [0, 1, 2], disturbance="fault")
    assert bank.single_filter["condition"] == "more_faults_than_outputs"
    assert bank.scheme == "structured" and not bank.diagonal
    inc = bank.incidence
    assert np.all(np.diag(inc) == 1) and np.all(inc.sum(axis=1) == 2)
    # hand check of the signatures: distinct single-fault columns
    cols = {tuple(inc[:, j]) for j in range(3)}
    assert len(cols) == 3
    for j, nm in enumerate(bank.fault_names):
        assert bank.decode(inc[:, j]) == [nm]
    assert bank.decode([0, 0, 0]) == []
    assert bank.decode([1, 1, 1]) is None  # every double fault fires all three
    iso = bank.isolable_modes()
    assert iso["u1"] and iso["u2"] and iso["u3"] and not iso["u1+u2"]
    # the zeros of the incidence hold in the measured responses
    f = np.geomspace(0.5, 500.0, 40)
    H = _fault_to_outputs(sys, bank.monitor, [0, 1, 2], f).max(axis=0)
    H = H / H.max(axis=1, keepdims=True)
    assert np.all(H[inc == 0] < 1e-8) and np.all(H[inc == 1] > 1e-3)


def test_dedicated_signature_table_hand_made(beam20):
    bank = design_filter_bank(beam20, [0, 1], disturbance="fault")
    assert bank.decode([1, 0]) == ["u1"] and bank.decode([0, 1]) == ["u2"]
    assert bank.decode([1, 1]) == ["u1", "u2"] and bank.decode([0, 0]) == []
    assert all(bank.isolable_modes().values())
    assert bank.summary()["type"] == "beard_jones_bank"
    assert "FilterBank(dedicated" in repr(bank)
    with pytest.raises(ValueError, match="2 entries"):
        bank.decode([1, 0, 0])


def test_bank_errors(beam20):
    with pytest.raises(ModelError, match="scheme"):
        design_filter_bank(beam20, [0, 1], scheme="groups")
    with pytest.raises(ModelError, match="not a monitored fault"):
        design_filter_bank(beam20, [0, "d"])
    with pytest.raises(ModelError, match="eigenvalues"):
        design_filter_bank(beam20, [0, 1], [-10.0, -20.0], disturbance="fault")
    # two sensors, three actuator faults and an unknown disturbance: nothing to confine
    sub = control.ss(beam20.A, beam20.B, np.asarray(beam20.C)[:2], np.asarray(beam20.D)[:2],
                     inputs=list(beam20.input_labels), outputs=["y1", "y2"])
    with pytest.raises(DetectabilityError, match="blind to any other fault"):
        design_filter_bank(sub, [0, 1, 2], disturbance="fault")


def test_bank_with_detection_order_two():
    """Strain sensing (order 2): the projection is off C A f (C f = 0), decoupled."""
    sys = preset("m1", n_modes=20, sensing="strain").statespace()
    bank = design_filter_bank(sys, [0, 1], disturbance="fault", higher_order=True)
    assert bank.scheme == "dedicated"
    assert all(f.info["detection_order"]["detection_orders"] == [2, 2] for f in bank.filters)
    f = np.geomspace(0.5, 2000.0, 60)
    H = _fault_to_outputs(sys, bank.monitor, [0, 1], f).max(axis=0)
    assert H[0, 1] < 1e-8 * H[0, 0] and H[1, 0] < 1e-8 * H[1, 1]


def test_sabotage_projection_on_the_wrong_direction_is_caught(beam20):
    """The decoupling check can fail: the same filters with a projection that is not
    orthogonal to the other fault's output direction leak, and the independent response
    and the bank's own measure both see it."""
    from ftavc.fdi.bj_bank import _cross_gain
    from ftavc.fdi.bj_faults import _Layout, _parse_faults

    bank = design_filter_bank(beam20, [0, 1], disturbance="fault")
    mon = bank.monitor
    Cbad = np.asarray(mon.C, float).copy()
    Dbad = np.asarray(mon.D, float).copy()
    n1 = bank.filters[0].filter.nstates
    Cf = np.asarray(bank.filters[0].filter.C, float)
    Df = np.asarray(bank.filters[0].filter.D, float)
    wrong = np.ones(3) / np.sqrt(3.0)
    Cbad[0, :n1] = wrong @ Cf
    Dbad[0] = wrong @ Df
    bad = control.ss(mon.A, mon.B, Cbad, Dbad, inputs=list(mon.input_labels),
                     outputs=list(mon.output_labels))
    f = np.geomspace(0.5, 2000.0, 60)
    H = _fault_to_outputs(beam20, bad, [0, 1], f).max(axis=0)
    assert H[0, 1] > 1e-3 * H[0, 0]
    lay = _Layout(beam20, "fault")
    flist = [x for x in _parse_faults(beam20, [0, 1], lay, None) if x.monitored]
    assert _cross_gain(beam20, bad, lay, flist, f)[0, 1] > 1e-3


def _orthogonal(sys, seed: int):
    """Random orthogonal similarity of the exactly balanced model (as test_perturbation)."""
    from ftavc.lti import balance, scale_state

    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    t = balance(A, B, C)
    As, Bs, Cs = scale_state(t, A, B, C)
    Q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal(A.shape))
    return control.ss(Q.T @ As @ Q, Q.T @ Bs, Cs @ Q, D, inputs=list(sys.input_labels),
                      outputs=list(sys.output_labels))


def test_bank_on_another_machine(beam20):
    """Orthogonal similarity of the balanced plant ('another machine's rounding'): same
    scheme, incidence and single-filter condition; the fault -> output map (coordinate
    free) agrees to 1e-7 and the decoupling holds on the transformed plant."""
    ref = design_filter_bank(beam20, [0, 1], disturbance="fault")
    other = _orthogonal(beam20, 3)
    bank = design_filter_bank(other, [0, 1], disturbance="fault")
    assert bank.scheme == ref.scheme and bank.single_filter["condition"] == \
        ref.single_filter["condition"]
    np.testing.assert_array_equal(bank.incidence, ref.incidence)
    f = np.array([3.0, 17.0, 60.0, 240.0])
    Hr = _fault_to_outputs(beam20, ref.monitor, [0, 1], f)
    Hb = _fault_to_outputs(other, bank.monitor, [0, 1], f)
    assert np.linalg.norm(Hb - Hr) <= 1e-7 * np.linalg.norm(Hr)
    assert bank.info["max_decoupled_gain"] < 1e-8
