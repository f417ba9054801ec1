"""Supervisor kernel: conditioning, thresholds, hysteresis, debounce, policies."""

import numpy as np
import pytest

from ftavc.exceptions import ModelError
from ftavc.modes import FaultMode
from ftavc.supervisor import Conditioning, Probing, Supervisor, thresholds_from_nominal
from test_sim_helpers import scan_all

DT = 1e-3


def run(sup, raw, names=("u1", "u2")):
    return scan_all(sup, raw, names, DT)


NOCOND = Conditioning(dc_block_hz=None, lowpass_hz=None, rms_time=1e-9)


def test_debounce_delays_detection_by_exactly_n_samples():
    raw = np.zeros((200, 2))
    raw[50:, 0] = 2.0
    sup = Supervisor(threshold=1.0, debounce=0.010, conditioning=NOCOND)
    c, b, m, sw = run(sup, raw)
    assert np.allclose(c[:, 0], np.abs(raw[:, 0]))  # no conditioning -> |r|
    assert np.flatnonzero(b[:, 0])[0] == 59  # 10 samples above threshold: 50..59
    assert sw == [(60, FaultMode((0,)))]
    assert m[59] == 0 and m[60] == 1


def test_short_spike_is_rejected_by_debounce():
    raw = np.zeros((100, 2))
    raw[20:25, 1] = 5.0
    _, b, _, sw = run(Supervisor(threshold=1.0, debounce=0.010, conditioning=NOCOND), raw)
    assert not b.any() and sw == []


def test_hysteresis_and_clear_debounce():
    raw = np.zeros((400, 2))
    raw[10:100, 0] = 2.0
    raw[100:200, 0] = 0.7  # between threshold_off (0.5) and threshold (1): stays set
    raw[200:400, 0] = 0.1
    sup = Supervisor(threshold=1.0, hysteresis=0.5, debounce=0.001, clear_debounce=0.02,
                     conditioning=NOCOND)
    _, b, _, sw = run(sup, raw)
    assert b[150, 0] == 1
    assert np.flatnonzero(b[:, 0] == 0)[np.flatnonzero(b[:, 0] == 0) > 100][0] == 219
    assert [s[1].name for s in sw] == ["u1", "none"]


def test_latch_never_clears_and_mode_is_union_of_bits():
    raw = np.zeros((300, 2))
    raw[10:50, 0] = 3.0
    raw[100:150, 1] = 3.0
    sup = Supervisor(threshold=1.0, policy="latch", conditioning=NOCOND)
    _, b, m, sw = run(sup, raw)
    assert [s[1].name for s in sw] == ["u1", "u1+u2"]
    assert m[-1] == 3 and b[-1].tolist() == [1, 1]


def test_probe_release_uses_the_dither_lock_in_and_the_clean_dwell():
    n = 3000
    t = np.arange(n) * DT
    dither = 0.4 * np.sin(2 * np.pi * 25.0 * t)
    raw = np.zeros((n, 2))
    raw[10:100, 0] = 3.0  # detection
    raw[100:1000, 0] = 2.0 - dither[100:1000]  # removed + disconnected: answers the dither
    raw[1000:, 0] = 2.0  # reconnected: a constant (drifted) offset, no dither response
    sup = Supervisor(threshold=1.0, policy="probe", conditioning=Conditioning(lowpass_hz=None),
                     probing=Probing(amplitude=0.4, dwell=0.2, frequency_hz=25.0))
    c, b, _, sw = run(sup, raw)
    assert [s[1].name for s in sw] == ["u1", "none"]
    # released one dwell (+ lock-in settling) after the dither response stopped, not before
    assert 1000 + 200 <= sw[1][0] < 1000 + 320
    assert np.all(b[100:1000, 0] == 1)
    # the offset left over at release is forgotten (baseline re-anchored): no re-detection
    assert b[-1, 0] == 0 and c[-1, 0] < 0.05


def test_dc_block_removes_random_walk_but_frozen_baseline_keeps_a_step():
    rng = np.random.default_rng(0)
    n = 60_000
    walk = np.cumsum(rng.standard_normal(n)) * 0.01  # ~2.4 after 60 s
    raw = np.c_[walk, walk]
    cond = Conditioning(dc_block_hz=0.5, lowpass_hz=None, rms_time=0.02)
    c, b, _, _ = run(Supervisor(threshold=1e9, conditioning=cond), raw)
    assert np.max(np.abs(walk)) > 1.0
    # high-passed walk = Ornstein-Uhlenbeck, std sqrt(0.01^2/DT / (2 w_c)) = 0.126
    sd = np.sqrt(0.01**2 / DT / (4 * np.pi * 0.5))
    assert c[1000:, 0].max() < 4 * sd < 0.5 * np.max(np.abs(walk))
    # a 1.0 step, declared, is held by the frozen baseline for 20 s; clears after removal
    step = np.zeros((30_000, 2))
    step[5_000:25_000, 0] = 1.0
    c, b, _, sw = run(Supervisor(threshold=0.5, conditioning=cond), step)
    assert c[24_000, 0] == pytest.approx(1.0, rel=0.03)  # eroded only until declared
    assert [s[1].name for s in sw] == ["u1", "none"]
    assert 25_000 < sw[1][0] < 25_200
    # without freezing the DC block erodes it: e^{-2 pi 0.5 t}
    cond2 = Conditioning(dc_block_hz=0.5, lowpass_hz=None, rms_time=0.02, freeze_baseline=False)
    c, _, _, _ = run(Supervisor(threshold=0.5, conditioning=cond2), step)
    # envelope of v = e^{-w_c t}: EMA of v^2 (rate 2 w_c) lags by 1/sqrt(1 - 2 w_c tau)
    expect = np.exp(-2 * np.pi * 0.5 * 1.0) / np.sqrt(1 - 2 * np.pi * 0.02)
    assert c[5_000 + 1000, 0] == pytest.approx(expect, rel=0.02)


def test_bad_parameters_raise():
    with pytest.raises(ModelError):
        Supervisor(threshold=1.0, policy="sometimes")
    with pytest.raises(ModelError):
        Supervisor(threshold=[1.0, 2.0, 3.0]).bind(["u1", "u2"], 2)
    with pytest.raises(ModelError, match="actuator"):
        Supervisor(threshold=1.0).bind(["f1", "f2"], 2)
    assert Supervisor(threshold=1.0, actuators=[2, 0]).bind(["f1", "f2"], 2).actuators == [2, 0]


def test_thresholds_from_nominal():
    r = np.array([[0.1, 0.2], [0.3, -0.1], [5.0, 5.0]])
    assert np.allclose(thresholds_from_nominal(r[:2], margin=2.0), [0.6, 0.4])
    assert np.allclose(thresholds_from_nominal(r, margin=1.0, skip=2), [5.0, 5.0])


def test_blanking_freezes_the_discrete_residual_after_a_switch():
    raw = np.zeros((300, 2))
    raw[10:, 0] = 3.0  # u1 fault -> switch at sample 10
    raw[12:40, 1] = 3.0  # a transient on u2 right after the switch (new observer)
    raw[200:, 1] = 3.0  # a real u2 fault later
    sup = Supervisor(threshold=1.0, policy="latch", blanking=0.05, conditioning=NOCOND)
    _, b, _, sw = run(sup, raw)
    assert [s[1].name for s in sw] == ["u1", "u1+u2"]
    assert sw[0][0] == 12 and sw[1][0] == 202  # debounce 2 samples, effective next sample
    assert not b[12:200, 1].any()
    # without blanking the transient switches
    _, _, _, sw = run(Supervisor(threshold=1.0, policy="latch", conditioning=NOCOND), raw)
    assert sw[1][0] == 14
