"""Results object: names, event summary, NPZ/CSV/JSON output, four-panel plot."""

import json

import numpy as np
import pytest

from ftavc.simulation import AdditiveFault, Disturbance, simulate
from ftavc.supervisor import Supervisor
from test_sim_helpers import beam, plain_bj, velocity_library

DT = 2e-4


def run():
    P = beam(3)
    sup = Supervisor(threshold=0.3, fault_names=["u1", "u2"])
    return simulate(P, velocity_library(3, 0.5), plain_bj(P), sup, duration=0.6, dt=DT,
                    faults=[AdditiveFault(actuator=0, start=0.1, stop=0.4),
                            AdditiveFault(actuator=2, start=0.2)],
                    disturbance=Disturbance(rms=0.5), seed=0)


def test_event_summary_matches_the_time_histories():
    r = run()
    s = r.summary()
    e0, e1 = s["events"]
    assert e0["target"] == "u1" and e0["monitored"] and e0["isolated_as"] == "u1"
    k = np.flatnonzero(r.discrete[:, 0])[0]
    assert e0["detected_at"] == pytest.approx(k * DT, abs=1e-12) and 0 < e0["delay"] < 0.05
    # on the sample grid: no float noise of t = k dt (0.18000000000000002) in the summary
    assert e0["detected_at"] == round(k * DT, 12) and e0["delay"] == round(k * DT - 0.1, 12)
    assert 0.4 < e0["cleared_at"] < 0.55
    assert e1["target"] == "u3" and not e1["monitored"] and e1["detected_at"] is None
    assert s["n_switches"] == r.n_switches == 2 and s["mode_sequence"] == ["none", "u1", "none"]
    assert r.fault_active[:, 0].sum() == round(0.3 / DT) and not r.fault_active[:, 1].any()
    assert np.allclose(r.fault_input[r.t >= 0.2, 2], 1.0)
    assert s["bounded"] and s["n_false_alarms"] == 0


def test_save_writes_the_documented_keys(tmp_path):
    r = run()
    paths = r.save(tmp_path, csv=True)
    assert {p.name for p in paths} == {"timeseries.npz", "summary.json", "timeseries.csv"}
    z = np.load(tmp_path / "timeseries.npz")
    for key in ("t", "mode", "mode_names", "residual", "fault_active", "y", "u_cmd",
                "u_applied", "residual_raw", "discrete"):
        assert key in z.files, key
    assert z["residual"].shape == (r.t.size, 2) and z["fault_active"].shape == (r.t.size, 2)
    assert list(z["mode_names"][:4]) == ["none", "u1", "u2", "u1+u2"]
    assert np.array_equal(z["mode"], r.mode)
    js = json.loads((tmp_path / "summary.json").read_text())
    assert js["n_switches"] == 2
    csv = np.loadtxt(tmp_path / "timeseries.csv", delimiter=",", skiprows=1)
    assert csv.shape[0] == r.t.size and np.allclose(csv[:, 0], r.t)


def test_four_panel_plot(tmp_path):
    r = run()
    fig = r.plot()
    assert len(fig.axes) == 4
    out = r.plot(tmp_path / "fig", formats=("png",))
    assert out[0].exists() and out[0].stat().st_size > 1000
