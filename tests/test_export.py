"""Issue 20 items 1-2: the exported C loop against the Python runtime.

The generated library is compiled with ``gcc -O2 -std=c99 -Wall -Wextra -Werror`` into a
shared object and driven through ctypes (:class:`ftavc.export.CRuntime`) with the same
input record as :class:`ftavc.runtime.FaultTolerantRuntime` (the reference: a separate
code path, the numba kernel). Errors are norm-wise over the record: ``max |C - Python|
/ max |Python|`` per signal.
"""

from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from ftavc.export import (
    CRuntime,
    closed_loop_record,
    compile_shared,
    footprint,
    generate,
    replay,
)
from ftavc.modes import FaultMode
from ftavc.runtime import _NKMAX, FaultTolerantRuntime
from ftavc.supervisor import Conditioning, Guard, Probing, Supervisor

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

DOUBLE_TOL = 1e-12
#: single precision: measured ~5e-7 (commands) and ~1e-3 (continuous residual; the
#: filter's marginal modes at z = 1 integrate float rounding) on the records below. Not
#: a guarantee of the mode sequence in general: m2-high-order over 1e5 samples switches
#: 3 samples early once (docs/deploy.md)
SINGLE_TOL = {"u": 1e-4, "residual": 1e-2}
#: mixed precision (float tables except the monitor-state columns; double state and
#: sums): measured <= 1.4e-7 (commands), <= 1.8e-6 (residuals) on demo, m2-high-order
#: and m3-discrete over 1e5 samples, same mode sequence on all three (docs/deploy.md)
MIXED_TOL = {"u": 1e-6, "residual": 1e-4}


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def _c_runtime(rt, path, precision="double", **kw) -> CRuntime:
    path.mkdir(parents=True, exist_ok=True)
    generate(rt, path, precision=precision, **kw)
    return CRuntime(compile_shared(path))


def _compare(ref: dict, got: dict, tol: float = DOUBLE_TOL, kappa: float = 1.0) -> dict:
    """Commands within ``tol``; residuals within ``tol * kappa`` (``kappa``:
    :func:`_cancellation` of the residual rows, 1 when they do not cancel)."""
    err = {k: _rel(got[k], ref[k]) for k in ("u", "residual", "residual_raw")}
    assert np.array_equal(got["mode"], ref["mode"]), "mode sequences differ"
    assert np.array_equal(got["switched"], ref["switched"])
    for k, e in err.items():
        t = tol if k == "u" else tol * max(kappa, 1.0)
        assert e <= t, f"{k}: relative error {e:.3g} > {t:.3g}"
    return err


def _cancellation(rt, rec: dict, n: int = 3000) -> float:
    """``max_k sum_j |M_ij v_j| / max_k |r_i|`` over the residual rows ``i``: how much
    larger the summands of the raw residual are than the residual (1.6 for the demo's
    filter, ~300 for the m3 filter bank). A dot product's rounding error is relative
    to the summands, so the residuals of two summation orders agree to ``eps *
    kappa``, not to ``eps``."""
    from ftavc.runtime import _MI

    rt.reset()
    mu, kz = rt.mu, rt.kz
    big, rmax = np.zeros(kz), np.zeros(kz)
    for k in range(min(n, rec["y"].shape[0])):
        x, mi = rt.x.copy(), int(rt._Ib[_MI])
        u = rt.step(rec["y"][k], rec["d"][k] if rt.nd else None)
        v = np.r_[x, rt._v["yg"], rt._v["dv"], np.zeros(mu), u]
        big = np.maximum(big, np.abs(rt._M3[mi][mu:mu + kz]) @ np.abs(v))
        rmax = np.maximum(rmax, np.abs(rt.residual_raw))
    return float(np.max(big / np.maximum(rmax, 1e-300)))


def _counters_equal(a, b) -> None:
    sa, sb = a.status(), b.status()
    assert (sa.k, sa.mode, sa.n_switches, sa.state_resets, sa.clipped) == \
        (sb.k, sb.mode, sb.n_switches, sb.state_resets, sb.clipped)
    assert np.array_equal(sa.replaced, sb.replaced)
    assert np.array_equal(sa.sensor_fault, sb.sensor_fault)
    assert np.array_equal(sa.disturbance_replaced, sb.disturbance_replaced)
    assert a.nonfinite_count == b.nonfinite_count


@pytest.fixture(scope="module")
def demo():
    from ftavc.studies.deploy import build_deployment

    return build_deployment("demo", quick=True)


@pytest.fixture(scope="module")
def demo_record(demo):
    """1e5 samples (20 s at 5 kHz) of the deployed demo loop against its true plant:
    both actuators unplugged, guard events (NaN, inf, out of range, a 40-sample
    dropout that latches a sensor fault)."""
    faults = [type(e)(actuator=e.actuator, start=e.start * 10, stop=None)
              for e in demo.fault_events]
    return closed_loop_record(demo.runtime, demo.plant, 100_000, faults=faults, seed=3,
                              noise_rms=demo.noise_rms)


def test_demo_1e5_steps_match_python_double(demo, demo_record, tmp_path):
    rec = demo_record
    assert rec["switched"].sum() >= 2 and set(rec["mode"]) >= {0, 3}
    c = _c_runtime(demo.runtime, tmp_path / "c")
    got = replay(c, rec["y"], rec["d"])
    _counters_equal(c, demo.runtime)
    assert c.nonfinite_count > 50 and c.sensor_fault.any()
    assert _cancellation(demo.runtime, rec) < 5
    _compare(rec, got)


def _drive(n: int, my: int, seed: int, amp: float = 0.5) -> np.ndarray:
    """Noise plus 30-sample 500 Hz bursts on alternating sensors every 60 samples
    (a switch every few tens of samples), NaN / inf / out-of-range glitches, a
    40-sample dropout of sensor 3 and some huge bursts (state-health resets)."""
    rng = np.random.default_rng(seed)
    y = 1e-3 * rng.standard_normal((n, my))
    t = np.arange(n) * 2e-4
    for j, k0 in enumerate(range(100, n - 30, 60)):
        y[k0:k0 + 30, j % 2] += amp * np.sin(2 * np.pi * 500 * t[k0:k0 + 30])
    for v in (np.nan, np.inf, 5e3):
        y[rng.integers(0, n, n // 2000), rng.integers(0, my, n // 2000)] = v
    y[n // 3:n // 3 + 40, my - 1] = np.nan
    for k0 in rng.integers(0, n - 20, 5):
        y[k0:k0 + 20, 0] = 900.0  # in range, drives the state past state_bound
    return y


KERNELS = {
    "follow": dict(policy="follow", debounce=0.0, clear_debounce=0.0004, min_dwell=0.001,
                   blanking=0.0004),
    "probe": dict(policy="probe", debounce=0.0002, guard_holdoff=0.002,
                  probing=Probing(amplitude=0.02, frequency_hz=300.0, dwell=0.002,
                                  release_threshold=0.05)),
    "latch": dict(policy="latch", debounce=0.0004),
}


def _kernel_loop(demo, policy: str, n: int):
    cond = Conditioning(dc_block_hz=2.0, lowpass_hz=400.0, rms_time=0.001)
    sup = Supervisor(threshold=0.05, conditioning=cond, fault_names=["u1", "u2"],
                     actuators=[0, 1], **KERNELS[policy])
    guard = Guard(policy="hold", actuator_limit=[0.02, 0.01, 1.0], state_bound=2e3,
                  sensor_fault_after=30)
    rt = FaultTolerantRuntime(demo.library, demo.monitor, sup, guard=guard,
                              controller_init="keep")
    y = _drive(n, rt.my, seed=7)
    d = 0.1 * np.random.default_rng(8).standard_normal((n, rt.nd))
    d[n // 2, 0] = np.nan
    return rt, y, d


@pytest.mark.parametrize("policy", list(KERNELS))
def test_kernel_branches_match_python(demo, policy, tmp_path):
    """Custom supervisors on the demo library: every branch of the kernel (follow with
    min-dwell and blanking, probe dither and lock-in release, latch), the hold guard,
    actuator clipping and discarded steps (state bound), thousands of switches."""
    n = 100_000 if policy == "follow" else 30_000
    rt, y, d = _kernel_loop(demo, policy, n)
    ref = replay(rt, y, d)
    assert ref["switched"].sum() >= {"follow": 1000, "probe": 50, "latch": 2}[policy]
    assert rt.output_guard_count > 0 and rt.clip_count > 0
    c = _c_runtime(rt, tmp_path / policy)
    got = replay(c, y, d)
    _compare(ref, got)
    _counters_equal(c, rt)


def test_kernel_single_precision_same_modes(demo, tmp_path):
    """float tables and state, 3e4 samples with hundreds of switches (follow): the same
    mode sequence; measured errors ~2e-8 (commands), ~2e-7 (continuous residual)."""
    rt, y, d = _kernel_loop(demo, "follow", 30_000)
    ref = replay(rt, y, d)
    got = replay(_c_runtime(rt, tmp_path / "f32", precision="single"), y, d)
    assert ref["switched"].sum() > 300
    assert np.array_equal(got["mode"], ref["mode"])
    assert _rel(got["u"], ref["u"]) <= SINGLE_TOL["u"]
    assert _rel(got["residual"], ref["residual"]) <= SINGLE_TOL["residual"]


def test_dynamic_controllers_match_python(tmp_path):
    """Dynamic controllers (the m3-discrete H2 library, 74 controller states + a
    36-state filter bank): controller state reset on switches, 2e4 samples."""
    from ftavc.studies.deploy import build_deployment, record_of

    dep = build_deployment("m3-discrete", quick=True)
    rec = record_of(dep, 20_000)
    assert rec["switched"].sum() >= 1
    kappa = _cancellation(dep.runtime, rec)
    assert 30 < kappa < 3000  # the bank's residual rows cancel (see _cancellation)
    c = _c_runtime(dep.runtime, tmp_path / "m3")
    err = _compare(rec, replay(c, rec["y"], rec["d"]), kappa=kappa)
    assert err["u"] <= DOUBLE_TOL


def test_single_precision_tolerance_and_modes(demo, demo_record, tmp_path):
    rec = {k: v[:30_000] for k, v in demo_record.items()}
    c = _c_runtime(demo.runtime, tmp_path / "single", precision="single")
    got = replay(c, rec["y"], rec["d"])
    assert np.array_equal(got["mode"], rec["mode"])
    err = {k: _rel(got[k], rec[k]) for k in ("u", "residual")}
    assert err["u"] <= SINGLE_TOL["u"] and err["residual"] <= SINGLE_TOL["residual"], err
    assert err["residual"] > DOUBLE_TOL  # it is single: the check sees the rounding
    fp = footprint(demo.runtime, "single")
    assert (fp["state_bytes"], fp["const_bytes"]) == (c.state_bytes, c.const_bytes)


def test_mixed_precision_tolerance_and_modes(demo, demo_record, tmp_path):
    rec = {k: v[:30_000] for k, v in demo_record.items()}
    c = _c_runtime(demo.runtime, tmp_path / "mixed", precision="mixed")
    got = replay(c, rec["y"], rec["d"])
    assert np.array_equal(got["mode"], rec["mode"])
    err = {k: _rel(got[k], rec[k]) for k in ("u", "residual")}
    assert err["u"] <= MIXED_TOL["u"] and err["residual"] <= MIXED_TOL["residual"], err
    assert err["u"] > DOUBLE_TOL  # the tables are float: the check sees the rounding
    fp, fd = footprint(demo.runtime, "mixed"), footprint(demo.runtime, "double")
    assert (fp["state_bytes"], fp["const_bytes"]) == (c.state_bytes, c.const_bytes)
    assert fp["state_bytes"] == fd["state_bytes"] and fp["const_bytes"] < fd["const_bytes"]


@pytest.mark.slow
def test_m2_mixed_precision_keeps_the_mode_sequence(tmp_path):
    """m2-high-order over 1e5 samples (8 switches since the discrete SOF designs use the
    default sensor-noise criterion; 12 before): mixed keeps the double mode sequence;
    all-float (single) does not (a switch moves by a few samples: the float-rounded
    transition columns of the filter's marginal modes), which shows the check can fail."""
    from ftavc.studies.deploy import build_deployment, record_of

    dep = build_deployment("m2-high-order")
    rec = record_of(dep, 100_000)
    assert rec["switched"].sum() >= 6
    got = replay(_c_runtime(dep.runtime, tmp_path / "mixed", precision="mixed"),
                 rec["y"], rec["d"])
    assert np.array_equal(got["mode"], rec["mode"])
    assert np.array_equal(got["switched"], rec["switched"])
    assert _rel(got["u"], rec["u"]) <= MIXED_TOL["u"]
    assert _rel(got["residual"], rec["residual"]) <= MIXED_TOL["residual"]
    single = replay(_c_runtime(dep.runtime, tmp_path / "single", precision="single"),
                    rec["y"], rec["d"])
    assert not np.array_equal(single["mode"], rec["mode"])


def test_sabotage_one_coefficient_is_detected(demo, demo_record, tmp_path):
    """Perturb one generated coefficient (the largest residual-row entry of the no-fault
    mode, by 1e-9 relative) in ftavc_data.c: the comparison must fail."""
    rt = demo.runtime
    rec = {k: v[:20_000] for k, v in demo_record.items()}
    path = tmp_path / "sab"
    path.mkdir()
    generate(rt, path)
    M = rt._M3[0]
    i, j = np.unravel_index(np.argmax(np.abs(M[rt.mu:rt.mu + rt.kz])), (rt.kz, M.shape[1]))
    i += rt.mu
    nk, nx = int(rt._Ib[_NKMAX]), int(rt._Ib[0])  # monitor-state columns are in FTAVC_MX
    table, jj = (("ftavc_real FTAVC_MX", j - nk) if nk <= j < nx else
                 ("ftavc_table FTAVC_MT", j if j < nk else j - (nx - nk)))
    src = (path / "ftavc_data.c").read_text()
    lines = src.splitlines()
    first = next(n for n, line in enumerate(lines) if line.startswith("const " + table)) + 1
    j = jj
    nums = re.findall(r"[^{}, ]+", lines[first + j])
    assert float(nums[i]) == M[i, j]
    nums[i] = f"{float(M[i, j]) * (1 + 1e-9):.17g}"
    lines[first + j] = ("  {{" if j == 0 else "   {") + ", ".join(nums) + "}" + \
        ("," if lines[first + j].rstrip().endswith(",") else "")
    (path / "ftavc_data.c").write_text("\n".join(lines) + "\n")
    c = CRuntime(compile_shared(path))
    got = replay(c, rec["y"], rec["d"])
    with pytest.raises(AssertionError, match="relative error|mode"):
        _compare(rec, got)
    # and the unperturbed export passes on the same record
    _compare(rec, replay(_c_runtime(rt, tmp_path / "ok"), rec["y"], rec["d"]))


def test_reset_and_api(demo, tmp_path):
    c = _c_runtime(demo.runtime, tmp_path / "api")
    assert (c.my, c.mu, c.nd, c.kz) == (3, 3, 1, 2) and c.dt == demo.dt
    u = c.step([np.nan, 0.1, 0.2], d=[0.0])
    assert np.all(np.isfinite(u)) and c.k == 1 and c.nonfinite_count == 1
    assert c.last_guarded.tolist() == [True, False, False]
    c.reset()
    assert c.k == 0 and c.mode == FaultMode() and c.nonfinite_count == 0
    from ftavc.exceptions import ModelError

    with pytest.raises(ModelError, match="3 entries"):
        c.step([1.0, 2.0])
    with pytest.raises(ModelError, match="no-fault"):
        c.reset(FaultMode((0,)))
    fp = footprint(demo.runtime)  # what the exporter prints = what the C compiler lays out
    assert (fp["state_bytes"], fp["const_bytes"]) == (c.state_bytes, c.const_bytes)
    assert c.state_bytes < 4096


@pytest.mark.slow
@pytest.mark.parametrize("name", ["m2-high-order", "m3-discrete"])
def test_scenarios_1e5_steps_match_python(name, tmp_path):
    from ftavc.studies.deploy import build_deployment, record_of

    dep = build_deployment(name)
    rec = record_of(dep, 100_000)
    assert rec["switched"].sum() >= 2
    c = _c_runtime(dep.runtime, tmp_path / name)
    got = replay(c, rec["y"], rec["d"])
    _counters_equal(c, dep.runtime)
    _compare(rec, got, kappa=_cancellation(dep.runtime, rec))


def test_loop_without_disturbance_inputs(demo, tmp_path):
    """A filter with no disturbance input (FTAVC_ND = 0: dummy-sized arrays, d = NULL)
    compiles under -Werror and matches."""
    from ftavc.fdi.beard_jones import design_beard_jones
    from ftavc.models import input_indices
    from ftavc.studies import build

    pd = demo.plant
    sub = build.select_io(pd, [pd.input_labels[i] for i in input_indices(pd, "u")])
    bj = design_beard_jones(sub, [0, 1], demo.settings["fdi"]["eigenvalues"])
    rt = FaultTolerantRuntime(demo.library, bj, demo.supervisor)
    assert rt.nd == 0
    y = 0.1 * np.random.default_rng(0).standard_normal((3000, 3))
    y[100, 0] = np.nan
    ref = replay(rt, y)
    assert ref["switched"].sum() >= 1
    _compare(ref, replay(_c_runtime(rt, tmp_path / "nd0"), y))
