"""Fast, exact closed-loop simulation of the fault-tolerant loop.

Per *configuration* (controller/monitor mode x actuator/sensor fault configuration x
plant) the loop "plant + controller + monitor" is linear time-invariant::

    x_{k+1} = Phi x_k + Gamma w_k,     z_k = H x_k + J w_k

with ``x = [x_plant, x_controller, x_monitor, (x_delay)]``, the exogenous inputs
``w = [d, sensor noise, actuator additive p, sensor bias, probing dither]`` held over
the step, and ``z = [raw residual, y (measured), u_cmd, u_app]``.

* Continuous-time loops (plant, controllers and monitor all continuous): the continuous
  closed loop is discretised *exactly* (matrix exponential, inputs held over the step).
* Sampled-data loops (discrete monitor / controllers with ``dt``): the continuous plant
  (with its anti-aliasing filters, if any) is discretised by ZOH at ``dt`` and closed
  with the discrete filter and controller; ``delay=True`` adds a one-sample
  computation delay (``u_app_k = g * u_cmd_{k-1} + p_k``).

Between switches the loop is evaluated in *lifted blocks* of ``N`` samples: block-end
states are carried sequentially (``x_{j+1} = Phi^N x_j + Psi w_j``, with ``Psi w`` of
all blocks in one GEMM) and the outputs of every block follow from one more pair of
GEMMs (``Z = O X_0 + T W``: free response ``O``, lower block-Toeplitz forced response
``T``). The supervisor (numba) scans the residuals; when it switches at sample ``i``,
the state at ``i + 1`` is recomputed by stepping from the block start and simulation
restarts there in the new configuration. Nothing is diagonalised (the monitor may have
repeated or defective eigenvalues at ``z = 1``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import control
import numba
import numpy as np
import scipy.linalg as sla

from .._validation import check_positive, is_discrete
from ..exceptions import ModelError, ScenarioError
from ..models.signals import input_indices, output_indices
from ..modes import FaultMode
from ..supervisor.core import BoundSupervisor, Supervisor
from ._blas import single_thread_blas
from .faults import (
    AdditiveFault,
    Disconnect,
    Disturbance,
    GainLoss,
    PlantChange,
    SensorBias,
    SensorDropout,
    SensorNoise,
    Stuck,
    band_limited_noise,
)
from .results import SimulationResult

__all__ = ["Simulator", "simulate"]

_ACTUATOR_EVENTS = (AdditiveFault, Disconnect, Stuck, GainLoss)


def _mats(sys: control.StateSpace) -> tuple[np.ndarray, ...]:
    n = sys.nstates
    A = np.asarray(sys.A, dtype=float).reshape(n, n)
    B = np.asarray(sys.B, dtype=float).reshape(n, sys.ninputs)
    C = np.asarray(sys.C, dtype=float).reshape(sys.noutputs, n)
    D = np.asarray(sys.D, dtype=float).reshape(sys.noutputs, sys.ninputs)
    return A, B, C, D


def _sys_dt(sys: control.StateSpace) -> float | None:
    """``dt`` of a dynamic discrete system, ``None`` for continuous or static."""
    if sys.nstates == 0:
        return None if not is_discrete(sys) else (None if sys.dt is True else float(sys.dt))
    if is_discrete(sys):
        if sys.dt is True:
            raise ModelError(f"system {sys.name!r} is discrete with unspecified dt=True")
        return float(sys.dt)
    return None


@dataclass
class _Config:
    """One LTI configuration: discrete matrices, state layout and lifted blocks."""

    Phi: np.ndarray
    Gam: np.ndarray
    H: np.ndarray
    J: np.ndarray
    sizes: tuple[int, int, int, int]  # plant, controller, monitor, delay
    stable: bool
    rho: float
    lifted: tuple | None = None

    def lift(self, N: int) -> tuple:
        if self.lifted is not None and self.lifted[0] == N:
            return self.lifted
        Phi, Gam, H, J = self.Phi, self.Gam, self.H, self.J
        n, nw = Gam.shape
        nz = H.shape[0]
        O = np.empty((N, nz, n))
        P = np.eye(n)
        for i in range(N):
            O[i] = H @ P
            P = Phi @ P
        PhiN = P
        markov = np.empty((max(N - 1, 1), nz, nw))
        G = Gam.copy()
        for i in range(N - 1):
            markov[i] = H @ G
            G = Phi @ G
        T = np.zeros((N, nz, N, nw))
        for i in range(N):
            T[i, :, i, :] = J
            for j in range(i):
                T[i, :, j, :] = markov[i - j - 1]
        Psi = np.empty((n, N, nw))
        G = Gam.copy()
        for j in range(N - 1, -1, -1):
            Psi[:, j, :] = G
            G = Phi @ G
        # one GEMM per chunk: [X_0 | W] @ [O; T]
        OT = np.vstack([O.reshape(N * nz, n).T, T.reshape(N * nz, N * nw).T])
        self.lifted = (
            N,
            np.ascontiguousarray(OT),
            np.ascontiguousarray(Psi.reshape(n, N * nw).T),
            np.ascontiguousarray(PhiN),
        )
        return self.lifted


class Simulator:
    """The fault-tolerant loop: plant(s), controller library, monitor(s), supervisor.

    Configurations are built and cached on first use, so one simulator can run many
    scenarios (Monte Carlo) cheaply.

    Parameters
    ----------
    plant : StateSpace
        Continuous plant with inputs ``d..``, ``u1..um`` (and optionally ``n1..``) and
        outputs ``y1..``. A discrete plant is accepted for sampled-data loops (its
        ``dt`` must equal the control rate).
    controllers : Mapping[FaultMode, StateSpace]
        Controller library (``lib[mode]``: all sensors -> all actuator commands).
    monitor : filter object, StateSpace, Mapping[FaultMode, ...] or None
        The residual generator (``.monitor`` convention); a mapping selects an
        observer per fault mode (parity libraries).
    supervisor : Supervisor or None
        ``None``: no automatic switching (use ``mode_schedule``).
    dt : float, optional
        Simulation step. Continuous loops: required. Sampled-data loops: the control
        ``dt`` (taken from the monitor/controllers if omitted).
    delay : bool
        One-sample computation delay (sampled-data loops only): the command computed
        from ``y_k`` reaches the DAC at ``k + 1``. ``u_cmd`` then records the command at
        the DAC, and the monitor is fed that (delayed) command.
    controller_init : {"reset", "keep", "bumpless"}
        New controller state on a switch: zeros; the old state if the dimensions match
        (else zeros); or the least-squares state reproducing the last command
        (``C_new x = u_prev - D_new y``). The monitor keeps running; with a
        mode-dependent monitor (observer library) a *different* observer starts from
        zero (use ``Supervisor(blanking=...)`` to ignore its start-up transient).
    block : int
        Lifted block length ``N``.
    """

    def __init__(
        self,
        plant: control.StateSpace,
        controllers: Mapping,
        monitor: object = None,
        supervisor: Supervisor | None = None,
        *,
        dt: float | None = None,
        delay: bool = False,
        controller_init: str = "reset",
        block: int = 16,
        chunk_blocks: int = 128,
    ) -> None:
        if not isinstance(plant, control.StateSpace):
            raise ModelError(f"plant must be a StateSpace, got {type(plant).__name__}")
        if controller_init not in ("reset", "keep", "bumpless"):
            raise ModelError(
                f"controller_init must be reset/keep/bumpless, got {controller_init!r}"
            )
        self.plant = plant
        self.controllers = controllers
        self.controller_init = controller_init
        self.block = int(block)
        self.chunk_blocks = int(chunk_blocks)
        if self.block < 1 or self.chunk_blocks < 1:
            raise ModelError("block and chunk_blocks must be >= 1")
        self.u_idx = input_indices(plant, "u")
        self.d_idx = input_indices(plant, "d")
        self.n_idx = input_indices(plant, "n")
        self.y_idx = output_indices(plant, "y")
        self.mu, self.my = len(self.u_idx), len(self.y_idx)
        if self.mu == 0 or self.my == 0:
            raise ModelError("plant needs actuator inputs 'u1..' and sensor outputs 'y1..'")
        if self.n_idx and len(self.n_idx) != self.my:
            raise ModelError(f"plant has {len(self.n_idx)} noise inputs but {self.my} sensors")
        # monitors
        self.fault_names: list[str] | None = None
        self._monitor_map: Mapping | None = None
        self._monitor_single: control.StateSpace | None = None
        if monitor is None:
            pass
        elif isinstance(monitor, Mapping) or (
            callable(getattr(monitor, "items", None))
            and not isinstance(getattr(monitor, "monitor", None), control.StateSpace)
        ):  # a mode -> monitor mapping, e.g. ftavc.fdi.ObserverLibrary
            self._monitor_map = {k: self._as_monitor(v) for k, v in monitor.items()}
        else:
            self._monitor_single = self._as_monitor(monitor)
        mons = (
            list(self._monitor_map.values()) if self._monitor_map is not None
            else [self._monitor_single] if self._monitor_single is not None else []
        )
        nk = {m.noutputs for m in mons}
        if len(nk) > 1:
            raise ModelError(f"mode-dependent monitors have different numbers of outputs {nk}")
        self.n_faults = nk.pop() if nk else 0
        # time base
        dts = {d for d in (_sys_dt(m) for m in mons) if d is not None}
        for key in _keys(controllers):
            d = _sys_dt(controllers[key])
            if d is not None:
                dts.add(d)
        if is_discrete(plant):
            dts.add(_sys_dt(plant))
        if len(dts) > 1:
            raise ModelError(f"monitor, controllers and plant have different sample times {dts}")
        self.sampled = bool(dts)
        if self.sampled:
            ctl_dt = dts.pop()
            if dt is not None and abs(dt - ctl_dt) > 1e-12 * ctl_dt:
                raise ModelError(
                    f"sampled-data loop: dt={dt} must equal the control dt={ctl_dt} "
                    "(the plant is discretised by ZOH at the control rate)"
                )
            dt = ctl_dt
            for m in mons:
                if m.nstates and not is_discrete(m):
                    raise ModelError("sampled-data loop: the monitor must be discrete")
        else:
            if dt is None:
                raise ModelError("continuous loop: give the simulation step dt")
            if delay:
                raise ModelError("delay=True needs a sampled-data loop (discrete controllers)")
        check_positive(dt, "dt")
        self.dt = float(dt)
        self.delay = bool(delay)
        # supervisor
        self.supervisor = supervisor
        self.bound: BoundSupervisor | None = None
        if supervisor is not None:
            if self.n_faults == 0:
                raise ModelError("a supervisor needs a monitor")
            self.bound = supervisor.bind(self.fault_names, self.n_faults)
            if any(a >= self.mu for a in self.bound.actuators):
                raise ModelError(
                    f"monitored actuators {self.bound.actuators} exceed the plant's {self.mu}"
                )
            self.fault_names = self.bound.fault_names
        elif self.fault_names is None:
            self.fault_names = [f"f{i + 1}" for i in range(self.n_faults)]
        self._plants: list[tuple] = []
        self._plant_ids: dict[int, int] = {}
        self._cache: dict = {}
        self._plant_index(plant)

    # ------------------------------------------------------------------ inputs
    def _as_monitor(self, obj: object) -> control.StateSpace:
        names = getattr(obj, "fault_names", None)
        sys = getattr(obj, "monitor", obj)
        if not isinstance(sys, control.StateSpace):
            raise ModelError(f"monitor must be a StateSpace or have .monitor, got {type(obj)}")
        if names is not None:
            names = list(names)
            if self.fault_names is not None and names != self.fault_names:
                raise ModelError(f"monitors disagree on fault names: {names} vs {self.fault_names}")
            self.fault_names = names
        return sys

    def _plant_index(self, plant: control.StateSpace) -> int:
        key = id(plant)
        if key in self._plant_ids:
            return self._plant_ids[key]
        if self._plants:
            p0 = self.plant
            if plant.nstates != p0.nstates or list(plant.input_labels) != list(
                p0.input_labels
            ) or list(plant.output_labels) != list(p0.output_labels):
                raise ModelError(
                    "a changed plant must have the nominal plant's states, inputs and outputs"
                )
            if is_discrete(plant) != is_discrete(p0):
                raise ModelError("a changed plant must be in the nominal plant's time domain")
        A, B, C, D = _mats(plant)
        if is_discrete(plant):
            pass
        elif self.sampled:
            A, B = _zoh(A, B, self.dt)
        self._plants.append((A, B, C, D))
        self._plant_ids[key] = len(self._plants) - 1
        self._keep_alive = getattr(self, "_keep_alive", []) + [plant]
        return len(self._plants) - 1

    def _controller(self, mode) -> tuple[np.ndarray, ...]:
        try:
            K = self.controllers[mode]
        except KeyError:
            raise ScenarioError(
                f"the controller library has no controller for fault mode {mode}"
            ) from None
        if not isinstance(K, control.StateSpace):
            raise ModelError(f"controller for mode {mode} is not a StateSpace")
        if K.ninputs != self.my or K.noutputs != self.mu:
            raise ModelError(
                f"controller for mode {mode} maps {K.ninputs} -> {K.noutputs} signals; expected "
                f"all {self.my} sensors -> all {self.mu} actuator commands"
            )
        if K.nstates and self.sampled != is_discrete(K):
            raise ModelError(f"controller for mode {mode} is in the wrong time domain")
        return _mats(K)

    def _monitor(self, mode) -> control.StateSpace | None:
        if self._monitor_map is not None:
            try:
                return self._monitor_map[mode]
            except KeyError:
                raise ScenarioError(f"no monitor (observer) for fault mode {mode}") from None
        return self._monitor_single

    # ------------------------------------------------------------------ configs
    def config(self, mode, plant_id: int, gains: tuple, smask: tuple, dmask: tuple,
               cols: tuple) -> _Config:
        key = (mode, plant_id, gains, smask, dmask, cols)
        cfg = self._cache.get(key)
        if cfg is None:
            cfg = self._build(mode, plant_id, np.array(gains), np.array(smask),
                              np.array(dmask), np.array(cols, dtype=int))
            self._cache[key] = cfg
        return cfg

    def _build(self, mode, plant_id, g, smask, dmask, cols) -> _Config:
        Ap, Bp, Cp, Dp = self._plants[plant_id]
        Ak, Bk, Ck, Dk = self._controller(mode)
        F = self._monitor(mode)
        mu, my = self.mu, self.my
        nd = len(self.d_idx)
        npl, nk = Ap.shape[0], Ak.shape[0]
        if F is not None:
            Af, Bf, Cf, Df = _mats(F)
        else:
            Af, Bf, Cf, Df = (np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)),
                              np.zeros((0, 0)))
        nf = Af.shape[0]
        ndl = mu if self.delay else 0
        nx = npl + nk + nf + ndl
        kz = self.n_faults
        # exogenous: d, noise, p, bias, dither
        ow = np.cumsum([0, nd, my, mu, my, mu])
        nwf = int(ow[-1])
        # algebraic signals s = [ym, uc, ua]
        os_ = np.cumsum([0, my, mu, mu])
        ns = int(os_[-1])
        ox = np.cumsum([0, npl, nk, nf, ndl])
        Ms = np.zeros((ns, ns))
        Nx = np.zeros((ns, nx))
        Nw = np.zeros((ns, nwf))
        S = np.diag(smask)
        Bpu, Dpu = Bp[:, self.u_idx], Dp[self.y_idx][:, self.u_idx]
        Cpy = Cp[self.y_idx]
        ym, uc, ua = (slice(os_[i], os_[i + 1]) for i in range(3))
        xp, xk, xf, xd = (slice(ox[i], ox[i + 1]) for i in range(4))
        wd, wn, wp, wb, wq = (slice(ow[i], ow[i + 1]) for i in range(5))
        Ms[ym, ua] = S @ Dpu
        Nx[ym, xp] = S @ Cpy
        if nd:
            Nw[ym, wd] = S @ Dp[self.y_idx][:, self.d_idx]
        Nw[ym, wn] = S @ (Dp[self.y_idx][:, self.n_idx] if self.n_idx else np.eye(my))
        Nw[ym, wb] = S
        Ms[uc, ym] = Dk
        Nx[uc, xk] = Ck
        Nw[uc, wq] = np.diag(dmask)
        G = np.diag(g)
        if self.delay:
            Nx[ua, xd] = G
        else:
            Ms[ua, uc] = G
        Nw[ua, wp] = np.eye(mu)
        IM = np.eye(ns) - Ms
        if np.linalg.cond(IM) > 1e12:
            raise ModelError(
                "the loop has an ill-posed algebraic loop (I - D_plant D_ctrl singular)"
            )
        Sx = np.linalg.solve(IM, Nx)
        Sw = np.linalg.solve(IM, Nw)
        # dynamics x' = Ax x + As s + Aw w
        Ax = np.zeros((nx, nx))
        As = np.zeros((nx, ns))
        Aw = np.zeros((nx, nwf))
        Ax[xp, xp] = Ap
        As[xp, ua] = Bpu
        if nd:
            Aw[xp, wd] = Bp[:, self.d_idx]
        if self.n_idx:
            Aw[xp, wn] = Bp[:, self.n_idx]
        Ax[xk, xk] = Ak
        As[xk, ym] = Bk
        # outputs z = [r, ym, uc, ua]
        nz = kz + ns
        Zx = np.zeros((nz, nx))
        Zs = np.zeros((nz, ns))
        Zw = np.zeros((nz, nwf))
        Zs[kz:, :] = np.eye(ns)
        if F is not None:
            Ax[xf, xf] = Af
            for j, lab in enumerate(F.input_labels):
                tgt = self._monitor_input(lab)
                if tgt[0] == "w":
                    Aw[xf, ow[0] + tgt[1]] += Bf[:, j]
                    Zw[:kz, ow[0] + tgt[1]] += Df[:, j]
                elif tgt[0] == "u" and self.delay:  # the command at the DAC
                    Ax[xf, ox[3] + tgt[1]] += Bf[:, j]
                    Zx[:kz, ox[3] + tgt[1]] += Df[:, j]
                else:
                    col = (os_[0] if tgt[0] == "y" else os_[1]) + tgt[1]
                    As[xf, col] += Bf[:, j]
                    Zs[:kz, col] += Df[:, j]
            Zx[:kz, xf] = Cf
        if self.delay:
            As[xd, uc] = np.eye(mu)
            Zs[kz + my:kz + my + mu, :] = 0.0  # record the command at the DAC
            Zx[kz + my:kz + my + mu, xd] = np.eye(mu)
        A = Ax + As @ Sx
        B = Aw + As @ Sw
        H = Zx + Zs @ Sx
        J = Zw + Zs @ Sw
        B, J = B[:, cols], J[:, cols]
        # u_app is not an engine output: it is g * u_cmd + p, filled in after the run
        H, J = H[:kz + my + mu], J[:kz + my + mu]
        if self.sampled:
            Phi, Gam = A, B
        else:
            Phi, Gam = _zoh(A, B, self.dt)
        phys = np.r_[np.arange(ox[0], ox[2]), np.arange(ox[3], ox[4])]
        rho = (float(np.max(np.abs(np.linalg.eigvals(Phi[np.ix_(phys, phys)]))))
               if phys.size else 0.0)
        return _Config(np.ascontiguousarray(Phi), np.ascontiguousarray(Gam),
                       np.ascontiguousarray(H), np.ascontiguousarray(J),
                       (npl, nk, nf, ndl), rho < 1.0, rho)

    def _monitor_input(self, lab: str) -> tuple[str, int]:
        if lab.startswith("u") and lab[1:].isdigit():
            k = int(lab[1:]) - 1
            if 0 <= k < self.mu:
                return ("u", k)
        if lab.startswith("y") and lab[1:].isdigit():
            k = int(lab[1:]) - 1
            if 0 <= k < self.my:
                return ("y", k)
        labels = [self.plant.input_labels[i] for i in self.d_idx]
        if lab in labels:
            return ("w", labels.index(lab))
        raise ModelError(
            f"monitor input {lab!r} is not a plant signal (u1..u{self.mu}, y1..y{self.my}, "
            f"or a disturbance {labels})"
        )

    # ------------------------------------------------------------------ run
    def run(
        self,
        duration: float,
        faults: Sequence = (),
        *,
        disturbance: Disturbance | None = None,
        sensor_noise: SensorNoise | None = None,
        seed: int = 0,
        mode_schedule: Sequence[tuple[float, object]] | None = None,
        initial_mode: object = None,
        x0: np.ndarray | None = None,
    ) -> SimulationResult:
        """Simulate ``duration`` seconds; see :func:`simulate`."""
        with single_thread_blas():
            return self._run(duration, faults, disturbance, sensor_noise, seed, mode_schedule,
                             initial_mode, x0)

    def _run(self, duration, faults, disturbance, sensor_noise, seed, mode_schedule,
             initial_mode, x0) -> SimulationResult:
        check_positive(duration, "duration")
        dt = self.dt
        n = int(round(duration / dt)) + 1
        t = np.arange(n) * dt
        mu, my, nd = self.mu, self.my, len(self.d_idx)
        faults = list(faults)
        initial_mode = FaultMode() if initial_mode is None else initial_mode
        # ---- per-sample fault configuration and exogenous inputs
        gains = np.ones((n, mu))
        smask = np.ones((n, my))
        nanmask = np.zeros((n, my), dtype=bool)
        plant_id = np.zeros(n, dtype=np.int64)
        p = np.zeros((n, mu))
        bias = np.zeros((n, my))
        fault_input_kind = []
        plant_names = ["nominal"]
        for ev in faults:
            if not hasattr(ev, "window"):
                raise ScenarioError(f"unknown fault event {ev!r}")
            k0, k1 = ev.window(n, dt)
            if isinstance(ev, _ACTUATOR_EVENTS):
                if not 0 <= ev.actuator < mu:
                    raise ScenarioError(f"{ev.kind}: actuator {ev.actuator} not in 0..{mu - 1}")
            if isinstance(ev, SensorBias | SensorDropout) and not 0 <= ev.sensor < my:
                raise ScenarioError(f"{ev.kind}: sensor {ev.sensor} not in 0..{my - 1}")
            if isinstance(ev, AdditiveFault):
                p[k0:k1, ev.actuator] += ev.values(t[k0:k1])
            elif isinstance(ev, Disconnect):
                gains[k0:k1, ev.actuator] = 0.0
            elif isinstance(ev, Stuck):
                gains[k0:k1, ev.actuator] = 0.0
                p[k0:k1, ev.actuator] += ev.value
            elif isinstance(ev, GainLoss):
                gains[k0:k1, ev.actuator] *= ev.gain
            elif isinstance(ev, SensorBias):
                bias[k0:k1, ev.sensor] += ev.bias
            elif isinstance(ev, SensorDropout):
                smask[k0:k1, ev.sensor] = 0.0
                if ev.value == "nan":
                    nanmask[k0:k1, ev.sensor] = True
            elif isinstance(ev, PlantChange):
                pid = self._plant_index(ev.plant)
                plant_id[k0:k1] = pid
                while len(plant_names) <= pid:
                    plant_names.append("")
                plant_names[pid] = ev.name
            else:
                raise ScenarioError(f"unknown fault event {ev!r}")
            fault_input_kind.append(ev.kind)
        if not np.all(np.isfinite(p)):
            raise ScenarioError("an additive fault signal has non-finite values")
        # exogenous signal streams (independent, seeded)
        ss = np.random.SeedSequence(seed)
        s_dist, s_noise = ss.spawn(2)
        # (column group in the full input vector, generator) -- only the columns that
        # are non-zero somewhere in the run become engine inputs
        if disturbance is not None and not nd:
            raise ScenarioError("a disturbance was given but the plant has no input 'd'")
        probe = self.bound is not None and self.supervisor.policy == "probe"
        dither_amp = np.zeros(mu)
        if probe:
            for c, a in enumerate(self.bound.actuators):
                dither_amp[a] = self.bound.dither_amplitude[c]
        spec = []
        if disturbance is not None:
            spec += [(i, ("d", i)) for i in range(nd)]
        if sensor_noise is not None:
            rms = np.broadcast_to(np.asarray(sensor_noise.rms, dtype=float), (my,))
            spec += [(nd + i, ("n", i)) for i in range(my) if rms[i] != 0]
        spec += [(nd + my + i, ("p", i)) for i in range(mu) if np.any(p[:, i] != 0)]
        spec += [(nd + my + mu + i, ("b", i)) for i in range(my) if np.any(bias[:, i] != 0)]
        spec += [(nd + 2 * my + mu + i, ("q", i)) for i in range(mu) if dither_amp[i] != 0]
        cols = tuple(c for c, _ in spec) or (0,)
        pad = self.block * self.chunk_blocks  # zero rows: whole blocks past the end
        W = np.zeros((n + pad, max(1, len(spec))))
        dist = (band_limited_noise(n, dt, disturbance.band, disturbance.rms, s_dist,
                                   disturbance.order, nd) if disturbance is not None else None)
        noise = (np.random.default_rng(s_noise).standard_normal((n, my))
                 if sensor_noise is not None else None)
        sq = np.sin(2 * np.pi * self.supervisor.probing.frequency_hz * t) if probe else None
        for j, (_, (kind, i)) in enumerate(spec):
            if kind == "d":
                W[:n, j] = dist[:, i]
            elif kind == "n":
                W[:n, j] = noise[:, i] * rms[i]
            elif kind == "p":
                W[:n, j] = p[:, i]
            elif kind == "b":
                W[:n, j] = bias[:, i]
            else:
                W[:n, j] = sq * dither_amp[i]
        nw = W.shape[1]
        # ---- boundaries (scheduled configuration changes)
        change = set()
        for ev in faults:
            if isinstance(ev, Disconnect | Stuck | GainLoss | SensorDropout | PlantChange):
                change.update(k for k in ev.window(n, dt) if 0 < k < n)
        sched = []
        if mode_schedule is not None:
            for ts, m in sorted(mode_schedule, key=lambda e: e[0]):
                ks = min(n, int(np.ceil(ts / dt - 1e-9)))
                sched.append((ks, m))
        bounds = sorted(change | {k for k, _ in sched} | {n})
        forced = mode_schedule is not None or self.bound is None
        # ---- records
        kz = self.n_faults
        nz = kz + my + mu
        Zall = np.zeros((n + pad, nz))  # engine outputs [r, y, u_cmd]
        raw = Zall[:n, :kz]
        ymeas = Zall[:n, kz:kz + my]
        ucmd = Zall[:n, kz + my:nz]
        cres = np.zeros((n, kz))
        bits = np.zeros((n, kz), dtype=np.int8)
        mode_rec = np.zeros(n, dtype=np.int64)
        codes = _ModeCodes(self.mu)
        sup = self.bound.new_state(dt, initial_mode if isinstance(initial_mode, FaultMode)
                                   else None) if self.bound is not None else None
        # ---- initial state
        mode = initial_mode
        for ks, m in sched:
            if ks == 0:
                mode = m
        if sup is not None and isinstance(mode, FaultMode) and mode_schedule is not None:
            sup.force_mode(mode)
        cfg = self._cfg_at(mode, 0, gains, smask, plant_id, probe, cols)
        x = np.zeros(cfg.Phi.shape[0])
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float).ravel()
            if x0.size != cfg.sizes[0]:
                raise ModelError(f"x0 must have {cfg.sizes[0]} plant states, got {x0.size}")
            x[: x0.size] = x0
        N = self.block
        visited = {}
        switch_times: list[int] = []
        pos = 0
        bi = 0
        while pos < n:
            while bounds[bi] <= pos:
                bi += 1
            end = bounds[bi]
            for ks, m in sched:
                if ks == pos and m != mode:
                    x = self._remap(x, mode, m, cfg, pos, ymeas, ucmd, gains, smask, plant_id,
                                    probe, cols)
                    mode = m
                    cfg = self._cfg_at(mode, pos, gains, smask, plant_id, probe, cols)
                    switch_times.append(pos)
                    if sup is not None and isinstance(m, FaultMode):
                        sup.force_mode(m)
            newcfg = self._cfg_at(mode, pos, gains, smask, plant_id, probe, cols)
            if newcfg is not cfg:
                if newcfg.sizes != cfg.sizes:
                    x = _resize(x, cfg.sizes, newcfg.sizes)
                cfg = newcfg
            visited[id(cfg)] = cfg
            L = min(end - pos, N * self.chunk_blocks)
            nb = -(-L // N)
            _, OT, Psi2, PhiN = cfg.lift(N)
            nx_ = x.size
            Wb = W[pos:pos + nb * N].reshape(nb, N * nw)  # W is zero-padded at the end
            F = Wb @ Psi2
            X0 = np.empty((nb + 1, nx_))
            X0[0] = x
            _carry(X0, PhiN, F)
            A = np.empty((nb, nx_ + N * nw))
            A[:, :nx_] = X0[:nb]
            A[:, nx_:] = Wb
            Zv = Zall[pos:pos + nb * N]
            np.matmul(A, OT, out=Zv.reshape(nb, N * nz))
            Z = Zv[:L]
            sl = slice(pos, pos + L)
            if sup is not None:
                isw = sup.scan(Z[:, :kz], cres[sl], bits[sl], mode_rec[sl], forced)
            else:
                isw = -1
                cres[sl] = Z[:, :kz]
            if forced:
                mode_rec[sl] = codes.code(mode)
            Lk = L if isw < 0 else isw + 1
            # state at pos + Lk
            j = Lk // N
            x = X0[j].copy()
            Phi, Gam = cfg.Phi, cfg.Gam
            for q in range(pos + j * N, pos + Lk):
                x = Phi @ x + Gam @ W[q]
            if not np.all(np.isfinite(x)):
                pos += Lk
                break
            if isw >= 0:
                newmode = sup.mode
                nxt = pos + Lk
                x = self._remap(x, mode, newmode, cfg, nxt, ymeas, ucmd, gains, smask, plant_id,
                                probe, cols)
                mode = newmode
                switch_times.append(nxt)
                cfg = self._cfg_at(mode, min(nxt, n - 1), gains, smask, plant_id, probe, cols)
            pos += Lk
        if pos < n:  # diverged: fill the rest with NaN
            for arr in (raw, cres, ymeas, ucmd):
                arr[pos:] = np.nan
        raw, ymeas, ucmd = (np.ascontiguousarray(a) for a in (raw, ymeas, ucmd))
        uapp = gains * ucmd + p
        y_rec = ymeas.copy()
        y_rec[nanmask] = np.nan
        fault_active = np.zeros((n, kz), dtype=bool)
        acts = self.bound.actuators if self.bound is not None else list(range(min(kz, mu)))
        for ev in faults:
            if isinstance(ev, _ACTUATOR_EVENTS) and ev.actuator in acts:
                k0, k1 = ev.window(n, dt)
                fault_active[k0:k1, acts.index(ev.actuator)] = True
        codes.code(initial_mode)
        names = codes.names()
        th_on = self.bound.threshold_on if self.bound is not None else np.full(kz, np.nan)
        th_off = self.bound.threshold_off if self.bound is not None else np.full(kz, np.nan)
        return SimulationResult(
            t=t, y=y_rec, u_cmd=ucmd, u_applied=uapp, residual_raw=raw, residual=cres,
            discrete=bits, mode=mode_rec, mode_names=names, fault_active=fault_active,
            fault_names=list(self.fault_names or []), actuators=list(acts),
            threshold_on=np.asarray(th_on), threshold_off=np.asarray(th_off),
            faults=faults, switch_samples=switch_times,
            nonfinite_samples=int(np.count_nonzero(nanmask)),
            stable_configs=all(c.stable for c in visited.values()),
            max_rho=max(c.rho for c in visited.values()),
            n_configs=len(self._cache), dt=dt, seed=seed,
            meta={"sampled": self.sampled, "delay": self.delay, "policy":
                  None if self.supervisor is None else self.supervisor.policy,
                  "plants": plant_names, "diverged": bool(pos < n) or not np.all(np.isfinite(x))},
        )

    def _cfg_at(self, mode, k, gains, smask, plant_id, probe, cols) -> _Config:
        dmask = tuple(float(probe and isinstance(mode, FaultMode) and a in mode.failed)
                      for a in range(self.mu))
        return self.config(mode, int(plant_id[k]), tuple(gains[k].tolist()),
                           tuple(smask[k].tolist()), dmask, cols)

    def _remap(self, x, old, new, cfg, k, ymeas, ucmd, gains, smask, plant_id, probe, cols):
        """State vector for mode ``new`` at sample ``k`` from the old one (switch rule)."""
        newcfg = self._cfg_at(new, min(k, len(plant_id) - 1), gains, smask, plant_id, probe, cols)
        npl, nk, nf, nd = cfg.sizes
        npl2, nk2, nf2, nd2 = newcfg.sizes
        xp = x[:npl]
        xk = x[npl:npl + nk]
        xf = x[npl + nk:npl + nk + nf]
        xd = x[npl + nk + nf:]
        if self._monitor_map is not None and self._monitor(new) is not self._monitor(old):
            # another observer (own coordinates): it starts from zero; the supervisor's
            # ``blanking`` hides its start-up transient
            xf = np.zeros(nf2)
        if nk2 == 0:
            xk2 = np.zeros(0)
        elif self.controller_init == "keep" and nk2 == nk:
            xk2 = xk
        elif self.controller_init == "bumpless" and k > 0:
            Ak, Bk, Ck, Dk = self._controller(new)
            target = ucmd[k - 1] - Dk @ ymeas[k - 1]
            xk2 = np.linalg.lstsq(Ck, target, rcond=None)[0]
        else:
            xk2 = np.zeros(nk2)
        return np.concatenate([xp, xk2, xf, xd])


@numba.njit(cache=True, nogil=True, fastmath=True)
def _carry(X0, PhiN, F):  # pragma: no cover - compiled
    """Block-end states: ``X0[j + 1] = Phi^N X0[j] + F[j]``."""
    nb, n = F.shape
    for j in range(nb):
        for c in range(n):
            acc = 0.0
            for r in range(n):
                acc += PhiN[c, r] * X0[j, r]
            X0[j + 1, c] = acc + F[j, c]


def _resize(x, sizes, new_sizes):
    out = []
    o = 0
    for s, s2 in zip(sizes, new_sizes):
        part = x[o:o + s]
        out.append(part if s == s2 else np.zeros(s2))
        o += s
    return np.concatenate(out)


def _zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH: ``expm([[A, B], [0, 0]] h)``."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A * h
    M[:n, n:] = B * h
    E = sla.expm(M)
    return E[:n, :n], E[:n, n:]


def _keys(lib) -> list:
    for attr in ("keys", "modes"):
        f = getattr(lib, attr, None)
        if callable(f):
            try:
                return list(f())
            except TypeError:
                pass
    try:
        return [k for k in lib if isinstance(k, FaultMode)] or [FaultMode()]
    except TypeError:
        return [FaultMode()]


class _ModeCodes:
    """Integer codes for fault modes (``FaultMode.code``) and other schedule keys."""

    def __init__(self, m: int) -> None:
        self.m = m
        self.other: dict = {}

    def code(self, key) -> int:
        if isinstance(key, FaultMode):
            return key.code
        if key not in self.other:
            self.other[key] = (1 << self.m) + len(self.other)
        return self.other[key]

    def names(self) -> list[str]:
        from ..modes import mode_from_code

        names = [mode_from_code(c).name for c in range(1 << self.m)]
        names += [str(k) for k in self.other]
        return names


def simulate(plant, controllers, monitor=None, supervisor=None, *, duration: float,
             dt: float | None = None, faults: Sequence = (),
             disturbance: Disturbance | None = None, sensor_noise: SensorNoise | None = None,
             seed: int = 0, mode_schedule=None, initial_mode=None, delay: bool = False,
             controller_init: str = "reset", x0=None, block: int = 16) -> SimulationResult:
    """Simulate the fault-tolerant loop (one-shot :class:`Simulator`).

    Parameters
    ----------
    plant, controllers, monitor, supervisor, dt, delay, controller_init, block
        See :class:`Simulator`.
    duration : float
        Seconds; ``round(duration/dt) + 1`` samples from ``t = 0``.
    faults : sequence of fault events (:mod:`ftavc.simulation.faults`)
    disturbance : Disturbance, optional
        Band-limited noise on the disturbance input(s).
    sensor_noise : SensorNoise, optional
    seed : int
        Seeds every random signal; same scenario + seed -> bit-identical results.
    mode_schedule : sequence of (t, mode), optional
        Externally scheduled switches (the supervisor, if any, only observes).
    initial_mode : FaultMode, optional
    x0 : array, optional
        Initial plant state.
    """
    sim = Simulator(plant, controllers, monitor, supervisor, dt=dt, delay=delay,
                    controller_init=controller_init, block=block)
    return sim.run(duration, faults, disturbance=disturbance, sensor_noise=sensor_noise,
                   seed=seed, mode_schedule=mode_schedule, initial_mode=initial_mode, x0=x0)
