"""Hardware-in-the-loop over UDP (issue 20 item 4): codec, plant model, both ends, loss.

The loop of the fast tests is the 3-mode beam of ``test_sim_helpers`` (Beard-Jones
filter for u1, u2; discrete velocity-feedback library) at 5 kHz, with band-limited
disturbance, sensor noise and two additive actuator faults (u1 on 0.5-1.0 s, u2 from
1.4 s) under a ``follow`` supervisor: the mode goes none -> u1 -> none -> u2.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from ftavc.cli import main
from ftavc.hil import (
    ControllerEnd,
    PacketError,
    PlantEnd,
    PlantModel,
    bind_udp,
    compare,
    decode,
    encode,
    mode_sequence,
    offline_run,
    run_loopback,
    summary,
    verify,
)
from ftavc.hil.packets import COMMAND, HEADER, HELLO, READY, SENSOR, STOP
from ftavc.runtime import FaultTolerantRuntime
from ftavc.simulation import AdditiveFault, Disturbance, SensorNoise, simulate
from ftavc.supervisor import Guard, Supervisor
from test_sim_helpers import discrete_bj_setup

DT = 2e-4  # 5 kHz
FAULTS = [AdditiveFault(actuator=0, magnitude=1.0, start=0.5, stop=1.0),
          AdditiveFault(actuator=1, magnitude=1.0, start=1.4)]
DIST = Disturbance(rms=0.5, band=(5.0, 200.0))
NOISE = SensorNoise(rms=0.001)
GUARD = Guard(policy="hold")
EXPECTED_CODES = [0, 1, 0, 2]  # none -> u1 -> none -> u2


@pytest.fixture(scope="module")
def loop():
    P, F, lib = discrete_bj_setup(DT, 0.05)
    # threshold: 2 x the peak of a fault-free run of this set-up (0.145): a test fixture
    sup = Supervisor(threshold=0.29, policy="follow", debounce=0.005)
    rt = FaultTolerantRuntime(lib, F, sup, guard=GUARD)
    return P, F, lib, sup, rt


def model(P, seconds: float, faults=FAULTS) -> PlantModel:
    return PlantModel(P, DT, int(round(seconds / DT)) + 1, faults, disturbance=DIST,
                      sensor_noise=NOISE, seed=3)


# ---------------------------------------------------------------------- packets
def test_packet_round_trip_keeps_every_field_and_non_finite_payloads():
    pay = np.array([1.5, -0.0, np.nan, np.inf, -np.inf, 1e-300])
    b = encode(COMMAND, 2**40, pay, ack=7, t_send=123456789, t_echo=-5, mode=3)
    assert len(b) == HEADER.size + 8 * pay.size
    p = decode(b, expect_n=6)
    assert (p.kind, p.seq, p.ack, p.t_send, p.t_echo, p.mode) == (COMMAND, 2**40, 7,
                                                                 123456789, -5, 3)
    assert np.array_equal(p.payload, pay, equal_nan=True)
    assert decode(encode(STOP, 0)).payload.size == 0


def test_every_corrupted_or_truncated_packet_is_rejected():
    good = encode(SENSOR, 11, np.arange(4.0), t_send=99)
    for i in range(len(good)):  # every single-byte corruption: CRC, magic or length
        for bit in (0, 7):
            bad = bytearray(good)
            bad[i] ^= 1 << bit
            with pytest.raises(PacketError):
                decode(bytes(bad))
    for n in range(len(good)):  # every truncation
        with pytest.raises(PacketError):
            decode(good[:n])
    with pytest.raises(PacketError, match="values, expected"):
        decode(good, expect_n=3)
    rng = np.random.default_rng(0)
    for _ in range(500):  # random datagrams (also with a valid magic) never crash decode
        junk = bytearray(rng.integers(0, 256, int(rng.integers(0, 200)), dtype=np.uint8))
        if len(junk) >= 4 and rng.random() < 0.5:
            junk[:4] = good[:4]
        with pytest.raises(PacketError):
            decode(bytes(junk))


def test_encode_refuses_what_the_header_cannot_hold():
    with pytest.raises(PacketError, match="kind"):
        encode(9, 0)
    with pytest.raises(PacketError, match="out of range"):
        encode(SENSOR, -1)
    with pytest.raises(PacketError, match="exceeds"):
        encode(SENSOR, 0, np.zeros(5000))


# ---------------------------------------------------------------------- plant model
def test_offline_loop_reproduces_the_block_engine(loop):
    """Independent reference: the engine's lifted-block simulation of the same loop."""
    P, F, lib, sup, rt = loop
    pm = model(P, 2.0)
    off = offline_run(pm, rt)
    r = simulate(P, lib, F, sup, duration=2.0, dt=DT, faults=FAULTS, disturbance=DIST,
                 sensor_noise=NOISE, seed=3, guard=GUARD)
    assert [c for _, c in mode_sequence(r.mode)] == EXPECTED_CODES
    assert np.array_equal(off.mode, r.mode)
    scale = np.abs(r.y).max()
    assert np.abs(off.y - r.y).max() <= 1e-9 * scale
    assert np.abs(off.u - r.u_cmd).max() <= 1e-9 * np.abs(r.u_cmd).max()


def test_engine_comparison_can_fail(loop):
    """Sabotage: another seed (other disturbance and noise) is caught by the same check."""
    P, F, lib, sup, rt = loop
    off = offline_run(PlantModel(P, DT, 2001, FAULTS, disturbance=DIST, sensor_noise=NOISE,
                                 seed=4), rt)
    r = simulate(P, lib, F, sup, duration=0.4, dt=DT, faults=FAULTS, disturbance=DIST,
                 sensor_noise=NOISE, seed=3, guard=GUARD)
    assert np.abs(off.y - r.y).max() > 1e-3 * np.abs(r.y).max()


def test_replay_of_held_and_lost_samples_changes_the_loop(loop):
    P, F, lib, sup, rt = loop
    pm = model(P, 0.3)
    ideal = offline_run(pm, rt)
    held = np.arange(100, 1400, 7)
    lost = np.arange(103, 1400, 13)
    rep = offline_run(pm, rt, held=held, lost=lost)
    assert np.array_equal(rep.u[held], rep.u[held - 1])  # the previous command held
    assert np.array_equal(rep.u[lost], rep.u[lost - 1])
    assert np.abs(rep.y - ideal.y).max() > 1e-6  # a replay is not the ideal loop
    assert np.array_equal(rep.y[:100], ideal.y[:100])


def test_plant_model_refuses_a_mismatched_plant():
    P, _, _ = discrete_bj_setup(DT, 0.05)
    from ftavc.exceptions import ModelError
    from ftavc.models import discretize

    with pytest.raises(ModelError, match="differs"):
        PlantModel(discretize(P, 1e-3), DT, 100)
    with pytest.raises(ModelError, match="known disturbance"):
        PlantModel(P, DT, 100, known_d=["w7"])


# ---------------------------------------------------------------------- both ends
def _report(tag: str, s: dict) -> None:
    p = s["plant"]
    line = {"test": tag, "load_average": os.getloadavg()[0],
            "achieved_rate_hz": round(p["achieved_rate_hz"], 1),
            "period_error_us": p["period_error_us"], "round_trip_us": p["round_trip_us"],
            "held": p["counters"]["held"], "late": p["counters"]["cmd_late"]}
    print("HIL " + json.dumps(line))


def test_both_ends_at_5khz_on_loopback_match_the_offline_loop(loop):
    P, F, lib, sup, rt = loop
    pm = model(P, 2.0)
    t0 = time.monotonic()
    run = run_loopback(pm, rt, timeout=60.0)
    assert time.monotonic() - t0 < 60.0
    chk = verify(pm, rt, run)
    s = summary(run, chk)
    _report("5kHz", s)
    n = pm.n
    pc, cc = s["plant"]["counters"], s["controller"]["counters"]
    assert pc["sensor_sent"] == n and cc["received"] == n and cc["lost"] == 0
    assert pc["cmd_accepted"] + pc["held"] == n
    assert pc["held"] == pc["cmd_late"] + pc["cmd_lost"]
    assert pc["rejected"] == cc["rejected"] == 0 and run.controller.stop_reason == "stop"
    assert np.all(np.isfinite(run.plant.u))
    # lock-step: the run equals the offline replay of its held samples exactly ...
    assert chk["replay"]["modes_equal"] and chk["replay"]["y_match"]
    assert chk["plant_sees_controller_modes"]
    # ... and, when nothing was held (a machine that kept up), the ideal loop
    if chk["clean"]:
        assert chk["ideal"]["modes_equal"] and chk["ideal"]["y_match"]
        assert [c for _, c in s["controller_mode_sequence"]] == EXPECTED_CODES
    assert s["plant"]["achieved_rate_hz"] > 0


def test_injected_loss_is_counted_held_and_guarded(loop):
    P, F, lib, sup, rt = loop
    pm = model(P, 1.0)
    K = 40
    run = run_loopback(pm, rt, drop_every=K, timeout=60.0)
    s = summary(run, verify(pm, rt, run))
    _report("drop-every-40", s)
    n, k = pm.n, np.arange(pm.n)
    n_sensor = int(np.sum(k % K == K - 1))
    n_cmd = int(np.sum(k % K == (K - 1) // 2))
    pc, cc = s["plant"]["counters"], s["controller"]["counters"]
    assert pc["sensor_dropped"] == n_sensor and pc["sensor_sent"] == n - n_sensor
    assert pc["cmd_dropped"] == n_cmd
    assert s["hold_reasons"]["sensor not sent"] == n_sensor
    assert s["hold_reasons"]["command dropped"] == n_cmd
    assert pc["held"] >= n_sensor + n_cmd
    tail = int((n - 1) % K == K - 1)  # a dropped last sample is never stepped
    assert cc["lost"] == n_sensor - tail and cc["not_stepped_at_end"] == tail
    assert np.array_equal(np.flatnonzero(run.controller.lost),
                          np.flatnonzero(k[:n - tail] % K == K - 1))
    # every lost sample went through the guard (all sensors and the disturbance)
    assert run.controller.guard["nonfinite_count"] == cc["lost"] * (pm.my + pm.nd)
    u = run.plant.u
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(run.controller.u))
    assert np.array_equal(u[k % K == K - 1], u[np.maximum(k[k % K == K - 1] - 1, 0)])
    ideal = offline_run(pm, rt)
    assert np.nanmax(np.abs(run.plant.y)) < 3 * np.abs(ideal.y).max()  # still bounded
    chk = s["check"]
    assert not chk["clean"] and chk["replay"]["modes_equal"] and chk["replay"]["y_match"]


def test_garbage_and_foreign_packets_are_counted_and_ignored(loop):
    P, F, lib, sup, rt = loop
    pm = model(P, 0.4)
    psock = bind_udp(0)
    port = psock.getsockname()[1]
    stop = threading.Event()
    sent = {"junk": 0, "foreign": 0}

    def spray():
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rng = np.random.default_rng(1)
        good = encode(COMMAND, 1, np.zeros(3), ack=5)
        while not stop.is_set() and sent["junk"] < 300:
            junk = bytearray(good)
            junk[int(rng.integers(0, len(junk)))] ^= 0xFF
            s.sendto(bytes(junk[: int(rng.integers(1, len(junk) + 1))]), ("127.0.0.1", port))
            sent["junk"] += 1
            if sent["junk"] % 10 == 0:
                s.sendto(good, ("127.0.0.1", port))  # valid, but not from the controller
                sent["foreign"] += 1
            time.sleep(0.002)
        s.close()

    th = threading.Thread(target=spray, daemon=True)
    th.start()
    try:
        run = run_loopback(pm, rt, sock=psock, timeout=60.0)
    finally:
        stop.set()
        th.join(5)
    c = run.plant.counters
    assert c["rejected"] + c["foreign"] >= 1
    assert c["rejected"] + c["foreign"] <= sent["junk"] + sent["foreign"]
    assert c["cmd_invalid"] == 0 and np.all(np.isfinite(run.plant.u))
    chk = verify(pm, rt, run)
    assert chk["replay"]["modes_equal"] and chk["replay"]["y_match"]


def test_plant_holds_on_invalid_late_duplicate_and_stale_commands():
    """A scripted controller: the plant must hold (never apply NaN) and count each."""
    import multiprocessing as mp

    P, _, _ = discrete_bj_setup(DT, 0.05)
    pm = PlantModel(P, DT, 40, seed=0)
    psock = bind_udp(0)
    port = psock.getsockname()[1]
    ctx = mp.get_context("fork")
    rx, tx = ctx.Pipe(duplex=False)

    def child():  # pragma: no cover - forked
        rec = PlantEnd(pm, psock, rate_hz=100.0, connect_timeout=10).run()
        tx.send(rec)

    proc = ctx.Process(target=child, daemon=True)
    proc.start()
    psock.close()
    c = bind_udp(0)
    c.settimeout(5.0)
    c.sendto(encode(HELLO, 0, [pm.my, pm.nd, pm.mu, DT]), ("127.0.0.1", port))
    assert decode(c.recv(4096)).kind == READY
    seq = 0
    while True:
        p = decode(c.recv(4096))
        if p.kind == STOP:
            break
        k = p.seq
        u = np.full(pm.mu, 0.01 * (k + 1))
        seq += 1
        if k == 5:
            u[1] = np.nan  # invalid: held
        if k == 9:
            continue  # never answered: missed deadline, lost
        if k == 12:
            time.sleep(0.02)  # answered after the deadline: late
        c.sendto(encode(COMMAND, seq, u, ack=k), ("127.0.0.1", port))
        if k == 20:
            c.sendto(encode(COMMAND, seq, u, ack=k), ("127.0.0.1", port))  # duplicate
            c.sendto(encode(COMMAND, seq, u, ack=k + 3), ("127.0.0.1", port))  # future
            c.sendto(encode(COMMAND, 0, u, ack=3), ("127.0.0.1", port))  # stale
            c.sendto(encode(COMMAND, seq, u[:2], ack=k), ("127.0.0.1", port))  # size
    c.close()
    assert rx.poll(20)
    rec = rx.recv()
    proc.join(5)
    s = rec.summary()["counters"]
    assert np.all(np.isfinite(rec.u))
    assert list(np.flatnonzero(rec.held)) == [5, 9, 12] or \
        set(np.flatnonzero(rec.held)) >= {5, 9, 12}
    for k in (5, 9, 12):
        assert np.array_equal(rec.u[k], rec.u[k - 1])
    assert rec.u[6][0] == pytest.approx(0.07)
    assert s["cmd_late"] >= 1 and s["cmd_lost"] >= 1
    assert s["cmd_duplicate"] >= 2  # the repeat and the stale one (already answered)
    assert s["cmd_invalid"] >= 2  # NaN payload, future sample
    assert s["rejected"] >= 1  # the wrong payload size
    assert s["cmd_out_of_order"] >= 1  # seq 0 after higher ones


def test_controller_fills_gaps_through_the_guard_and_drops_stale_packets(loop):
    """A scripted plant: gaps, a late (out of order) packet, a duplicate, garbage."""
    import multiprocessing as mp

    P, F, lib, sup, rt = loop
    my, mu = rt.my, rt.mu
    plant = bind_udp(0)
    plant.settimeout(10.0)
    ctx = mp.get_context("fork")
    rx, tx = ctx.Pipe(duplex=False)

    def child():  # pragma: no cover - forked
        tx.send(ControllerEnd(rt, bind_udp(0), plant.getsockname(), hello_timeout=10).run())

    proc = ctx.Process(target=child, daemon=True)
    proc.start()
    data, addr = plant.recvfrom(4096)
    assert decode(data).kind == HELLO
    plant.sendto(encode(READY, 0, [8, DT, 5000.0, my, 0, mu]), addr)
    y = np.full(my, 0.01)

    def sensor(k, payload=y):
        plant.sendto(encode(SENSOR, k, payload), addr)

    acks = []
    for k in (0, 1, 3):  # sample 2 missing
        sensor(k)
        acks.append(decode(plant.recv(4096)).ack)
    sensor(2)  # arrives after its gap was filled: out of order
    sensor(3)  # duplicate
    plant.sendto(b"\x00garbage", addr)  # rejected
    sensor(4, np.zeros(my + 1))  # wrong size: invalid
    sensor(6)  # samples 4, 5 missing
    acks.append(decode(plant.recv(4096)).ack)
    plant.sendto(encode(STOP, 8), addr)
    assert rx.poll(20)
    rec = rx.recv()
    proc.join(5)
    plant.close()
    c = rec.summary()["counters"]
    assert acks == [0, 1, 3, 6]
    assert list(np.flatnonzero(rec.lost)) == [2, 4, 5]
    assert (c["received"], c["cmd_sent"], c["out_of_order"], c["duplicate"], c["rejected"],
            c["invalid"], c["not_stepped_at_end"]) == (4, 4, 1, 1, 1, 1, 1)
    assert rec.stop_reason == "stop" and list(rec.stepped) == [True] * 7 + [False]
    assert rec.guard["nonfinite_count"] == 3 * my  # every lost sample replaced by the guard
    assert np.all(np.isfinite(rec.u))


def test_each_end_gives_up_by_itself_without_a_peer(loop):
    from ftavc.exceptions import ModelError

    P, F, lib, sup, rt = loop
    pm = model(P, 0.01)
    for make in (lambda s: PlantEnd(pm, s, connect_timeout=0.3),
                 lambda s: ControllerEnd(rt, s, ("127.0.0.1", 9), hello_timeout=0.3)):
        sock = bind_udp(0)
        t0 = time.monotonic()
        with pytest.raises(ModelError, match="within 0.3 s"):
            make(sock).run()
        assert time.monotonic() - t0 < 5.0
        sock.close()


# ---------------------------------------------------------------------- compare
def test_compare_detects_a_different_mode_sequence(loop):
    P, F, lib, sup, rt = loop
    pm = model(P, 2.0)
    ref = offline_run(pm, rt)

    class Rec:
        pass

    plant, ctrl = Rec(), Rec()
    plant.y, plant.u = ref.y.copy(), ref.u.copy()
    ctrl.stepped = np.ones(pm.n, bool)
    ctrl.mode = ref.mode.copy()
    assert compare(plant, ctrl, ref)["modes_equal"]
    ctrl.mode[5000:5010] = 3  # sabotage: a spurious switch
    assert not compare(plant, ctrl, ref)["modes_equal"]
    ctrl.mode = ref.mode.copy()
    plant.y[7000, 1] *= 1 + 1e-6
    out = compare(plant, ctrl, ref)
    assert out["modes_equal"] and not out["y_match"]


# ---------------------------------------------------------------------- CLI
@pytest.mark.parametrize("argv, text", [
    (["hil", "plant", "demo", "--port", "70000"], "--port"),
    (["hil", "plant", "demo", "--port", "0", "--drop-every", "1"], "--drop-every"),
    (["hil", "plant", "demo", "--port", "0", "--seconds", "-1"], "--seconds"),
    (["hil", "plant", "demo", "--port", "0", "--rate", "nan"], "--rate"),
    (["hil", "controller", "demo", "--port", "0"], "--port"),
    (["hil", "controller", "demo", "--port", "5000", "--c", "/nonexistent/x"], "--c"),
    (["hil", "run", "no-such-scenario", "--seconds", "1"], "no-such-scenario"),
])
def test_cli_bad_input_exits_2_with_a_message(argv, text, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert text in err and "Traceback" not in err


@pytest.mark.slow
def test_cli_plant_and_controller_processes_on_loopback(tmp_path):
    """The two CLI commands as separate processes (each designs the demo loop)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    base = [sys.executable, "-m", "ftavc", "hil"]
    plant = subprocess.Popen(base + ["plant", "demo", "--quick", "--port", "0", "--seconds",
                                     "0.5", "--out", str(tmp_path / "p")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             env=env)
    try:
        line = plant.stdout.readline()
        assert "listening on 127.0.0.1:" in line, plant.stderr.read()
        port = line.rsplit(":", 1)[1].strip()
        ctrl = subprocess.run(base + ["controller", "demo", "--quick", "--port", port,
                                      "--out", str(tmp_path / "c")],
                              capture_output=True, text=True, env=env, timeout=300)
        assert ctrl.returncode == 0, ctrl.stderr
        assert plant.wait(timeout=120) == 0, plant.stderr.read()
    finally:
        if plant.poll() is None:
            plant.kill()
    ps = json.loads((tmp_path / "p" / "summary.json").read_text())
    cs = json.loads((tmp_path / "c" / "summary.json").read_text())
    n = ps["plant"]["samples"]
    assert n == 2501 and cs["controller"]["counters"]["received"] == n
    assert cs["controller"]["stop_reason"] == "stop"
    assert ps["plant"]["counters"]["cmd_accepted"] + ps["plant"]["counters"]["held"] == n
    assert cs["controller_mode_sequence"][0] == [0, 0]


@pytest.mark.slow
def test_cli_run_with_the_exported_c_loop(tmp_path, capsys):
    assert main(["export", "m2-high-order", "--quick", "--out", str(tmp_path / "c")]) == 0
    rc = main(["hil", "run", "m2-high-order", "--quick", "--seconds", "0.3", "--c",
               str(tmp_path / "c"), "--out", str(tmp_path / "r")])
    out = capsys.readouterr().out
    assert rc == 0, out
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["runtime"] == "exported C loop" and s["check"]["replay"]["modes_equal"]
    if s["check"]["clean"]:  # none -> u1 -> u1+u2, as the offline loop
        assert [c for _, c in s["controller_mode_sequence"]] == [0, 1, 3]


@pytest.mark.slow
def test_cli_run_both_ends_and_compare(tmp_path, capsys):
    rc = main(["hil", "run", "demo", "--quick", "--seconds", "0.5", "--out",
               str(tmp_path / "r")])
    out = capsys.readouterr().out
    assert rc == 0, out
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["passed"] and s["check"]["replay"]["modes_equal"]
    assert "achieved" in out and (tmp_path / "r" / "hil.npz").exists()
