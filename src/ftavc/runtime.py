"""Per-sample fault-tolerant control loop: the deployable object.

:class:`FaultTolerantRuntime` runs, once per control sample, the residual generator
(discrete monitor), the supervisor (conditioning, thresholds, automaton) and the
controller selected for the current fault mode::

    u = rt.step(y, d=None)

Order inside a step (sample ``k``): guard ``y_k`` -> ``u_k`` from the controller of the
mode in force (plus the probing dither on removed actuators) -> residual ``r_k`` from the
monitor (driven by the *commanded* ``u_k`` and ``y_k``) -> supervisor update (a new
mode applies from ``k + 1``) -> state updates. Per mode, the controller and the filter
are fused into one matrix so a step is a single matrix-vector product (numba).

NaN guard: a non-finite sensor (or disturbance) sample is replaced before it reaches
the filter or the controller — by the last good value (``nan_policy="hold"``) or by 0
(``"zero"``, default: strain-rate signals are zero-mean) — and counted
(``nonfinite_count``, ``last_guarded``). A non-finite command (only possible if the
caller corrupts the state) is replaced by zeros and counted in ``output_guard_count``.
"""

from __future__ import annotations

from collections.abc import Mapping

import control
import numba
import numpy as np

from ._validation import is_discrete
from .exceptions import ModelError
from .modes import FaultMode
from .supervisor.core import Supervisor, scan_kernel

__all__ = ["FaultTolerantRuntime"]


@numba.njit(cache=True, nogil=True)
def _fused_step(M, x, y, d, q, out):  # pragma: no cover - compiled
    nx = x.size
    ny = y.size
    nd = d.size
    nq = q.size
    rows = M.shape[0]
    for i in range(rows):
        s = 0.0
        for j in range(nx):
            s += M[i, j] * x[j]
        for j in range(ny):
            s += M[i, nx + j] * y[j]
        for j in range(nd):
            s += M[i, nx + ny + j] * d[j]
        for j in range(nq):
            s += M[i, nx + ny + nd + j] * q[j]
        out[i] = s


class FaultTolerantRuntime:
    """Filter + supervisor + controller library, one call per control sample.

    Parameters
    ----------
    controllers : Mapping[FaultMode, StateSpace]
        Discrete (``dt``) or static controllers, all sensors -> all actuator commands.
    monitor : filter object or StateSpace
        Discrete residual generator (``.monitor`` convention), same ``dt``.
    supervisor : Supervisor
    dt : float, optional
        Control period (taken from the monitor if omitted).
    nan_policy : {"zero", "hold"}
    controller_init : {"reset", "keep"}
        New controller state on a switch.
    initial_mode : FaultMode
    """

    def __init__(self, controllers: Mapping, monitor: object, supervisor: Supervisor, *,
                 dt: float | None = None, nan_policy: str = "zero",
                 controller_init: str = "reset", initial_mode: FaultMode | None = None) -> None:
        if nan_policy not in ("zero", "hold"):
            raise ModelError(f"nan_policy must be 'zero' or 'hold', got {nan_policy!r}")
        if controller_init not in ("reset", "keep"):
            raise ModelError(f"controller_init must be 'reset' or 'keep', got {controller_init!r}")
        names = getattr(monitor, "fault_names", None)
        F = getattr(monitor, "monitor", monitor)
        if not isinstance(F, control.StateSpace):
            raise ModelError("monitor must be a StateSpace or have .monitor")
        if F.nstates and not is_discrete(F):
            raise ModelError("the runtime needs a discrete monitor (design it on discretize(sys, dt))")
        fdt = float(F.dt) if is_discrete(F) and F.dt is not True else None
        if dt is None:
            dt = fdt
        if dt is None or dt <= 0:
            raise ModelError("give the control period dt")
        if fdt is not None and abs(fdt - dt) > 1e-12 * dt:
            raise ModelError(f"monitor dt={fdt} differs from dt={dt}")
        self.dt = float(dt)
        self.nan_policy = nan_policy
        self.controller_init = controller_init
        self.controllers = controllers
        self._F = F
        self.bound = supervisor.bind(names, F.noutputs)
        self.fault_names = self.bound.fault_names
        self.kz = F.noutputs
        self.u_labels = [lab for lab in F.input_labels if lab.startswith("u") and lab[1:].isdigit()]
        self.y_labels = [lab for lab in F.input_labels if lab.startswith("y") and lab[1:].isdigit()]
        self.d_labels = [lab for lab in F.input_labels
                         if lab not in self.u_labels and lab not in self.y_labels]
        first = controllers[initial_mode or FaultMode()]
        self.mu, self.my = first.noutputs, first.ninputs
        self.nd = len(self.d_labels)
        self._mats: dict = {}
        self._probe = supervisor.policy == "probe"
        self._freq = supervisor.probing.frequency_hz
        self._amp = np.zeros(self.mu)
        for c, a in enumerate(self.bound.actuators):
            if a >= self.mu:
                raise ModelError(f"monitored actuator {a} exceeds the {self.mu} actuators")
            self._amp[a] = self.bound.dither_amplitude[c]
        self.sup = self.bound.new_state(self.dt, initial_mode)
        self._r = np.zeros((1, self.kz))
        self._c = np.zeros((1, self.kz))
        self._b = np.zeros((1, self.kz), dtype=np.int8)
        self._m = np.zeros(1, dtype=np.int64)
        self.reset(initial_mode)

    # ------------------------------------------------------------------ setup
    def _fused(self, mode: FaultMode):
        got = self._mats.get(mode)
        if got is not None:
            return got
        K = self.controllers[mode]
        if K.nstates and not is_discrete(K):
            raise ModelError(f"controller for mode {mode} is continuous; the runtime is discrete")
        if K.ninputs != self.my or K.noutputs != self.mu:
            raise ModelError(f"controller for mode {mode} has the wrong shape")
        nk = K.nstates
        Ak = np.asarray(K.A, float).reshape(nk, nk)
        Bk = np.asarray(K.B, float).reshape(nk, self.my)
        Ck = np.asarray(K.C, float).reshape(self.mu, nk)
        Dk = np.asarray(K.D, float).reshape(self.mu, self.my)
        F = self._F
        nf = F.nstates
        Af = np.asarray(F.A, float).reshape(nf, nf)
        Bf = np.asarray(F.B, float).reshape(nf, F.ninputs)
        Cf = np.asarray(F.C, float).reshape(self.kz, nf)
        Df = np.asarray(F.D, float).reshape(self.kz, F.ninputs)
        labels = list(F.input_labels)
        ju = [labels.index(f"u{i + 1}") if f"u{i + 1}" in labels else -1 for i in range(self.mu)]
        jy = [labels.index(f"y{i + 1}") if f"y{i + 1}" in labels else -1 for i in range(self.my)]
        jd = [labels.index(lab) for lab in self.d_labels]

        def cols(Mx, idx):
            out = np.zeros((Mx.shape[0], len(idx)))
            for c, j in enumerate(idx):
                if j >= 0:
                    out[:, c] = Mx[:, j]
            return out

        Bfu, Bfy, Bfd = cols(Bf, ju), cols(Bf, jy), cols(Bf, jd)
        Dfu, Dfy, Dfd = cols(Df, ju), cols(Df, jy), cols(Df, jd)
        nx = nk + nf
        nv = nx + self.my + self.nd + self.mu
        # v = [xk, xf, y, d, q];  uc = Ck xk + Dk y + q
        U = np.zeros((self.mu, nv))
        U[:, :nk] = Ck
        U[:, nx:nx + self.my] = Dk
        U[:, nx + self.my + self.nd:] = np.eye(self.mu)
        R = np.zeros((self.kz, nv))
        R[:, nk:nx] = Cf
        R[:, nx:nx + self.my] += Dfy
        R[:, nx + self.my:nx + self.my + self.nd] = Dfd
        R += Dfu @ U
        X = np.zeros((nx, nv))
        X[:nk, :nk] = Ak
        X[:nk, nx:nx + self.my] = Bk
        X[nk:, nk:nx] = Af
        X[nk:, nx:nx + self.my] += Bfy
        X[nk:, nx + self.my:nx + self.my + self.nd] = Bfd
        X[nk:] += Bfu @ U
        M = np.ascontiguousarray(np.vstack([U, R, X]))
        self._mats[mode] = (M, nk, nf)
        return self._mats[mode]

    def reset(self, mode: FaultMode | None = None) -> None:
        """Zero all states, counters and the supervisor; start in ``mode``."""
        mode = mode or FaultMode()
        self.sup.reset(mode)
        self._mode = mode
        M, nk, nf = self._fused(mode)
        self._M, self._nk = M, nk
        self.x = np.zeros(nk + nf)
        self._out = np.zeros(M.shape[0])
        self._ylast = np.zeros(self.my)
        self._d0 = np.zeros(self.nd)
        self._q = np.zeros(self.mu)
        self.k = 0
        self.nonfinite_count = 0
        self.output_guard_count = 0
        self.last_guarded = np.zeros(self.my, dtype=bool)
        self.residual_raw = np.zeros(self.kz)
        self.residual = np.zeros(self.kz)
        self.discrete = np.zeros(self.kz, dtype=np.int8)
        self.n_switches = 0

    # ------------------------------------------------------------------ step
    @property
    def mode(self) -> FaultMode:
        return self._mode

    def step(self, y, d=None) -> np.ndarray:
        """One control sample: sensors ``y`` (and known disturbance ``d``) -> commands."""
        y = np.asarray(y, dtype=float).reshape(-1)
        if y.size != self.my:
            raise ModelError(f"y must have {self.my} entries, got {y.size}")
        bad = ~np.isfinite(y)
        if bad.any():
            y = y.copy()
            y[bad] = self._ylast[bad] if self.nan_policy == "hold" else 0.0
            self.nonfinite_count += int(bad.sum())
        self.last_guarded = bad
        self._ylast = y
        if self.nd:
            dv = self._d0 if d is None else np.asarray(d, dtype=float).reshape(-1)
            if dv.size != self.nd:
                raise ModelError(f"d must have {self.nd} entries, got {dv.size}")
            if not np.all(np.isfinite(dv)):
                dv = np.where(np.isfinite(dv), dv, 0.0)
                self.nonfinite_count += 1
        else:
            dv = self._d0
        if self._probe and self._mode.failed:
            s = np.sin(2 * np.pi * self._freq * self.k * self.dt)
            self._q[:] = 0.0
            for a in self._mode.failed:
                if a < self.mu:
                    self._q[a] = self._amp[a] * s
        elif self._q.any():
            self._q[:] = 0.0
        out = self._out
        _fused_step(self._M, self.x, y, dv, self._q, out)
        mu, kz = self.mu, self.kz
        u = out[:mu].copy()
        self._r[0] = out[mu:mu + kz]
        sw = scan_kernel(self._r, self.sup.fstate, self.sup.istate, self.sup.mode_arr,
                         self.sup.fpar, self.sup.ipar, self.sup.th, self.sup.act_bits, False,
                         self._c, self._b, self._m)
        self.x[:] = out[mu + kz:]
        self.residual_raw = self._r[0].copy()
        self.residual = self._c[0].copy()
        self.discrete = self._b[0].copy()
        if sw >= 0:
            self._switch(self.sup.mode)
        self.k += 1
        if not np.all(np.isfinite(u)):
            u[:] = 0.0
            self.output_guard_count += 1
        return u

    def _switch(self, new: FaultMode) -> None:
        M, nk, nf = self._fused(new)
        xk = self.x[:self._nk]
        xf = self.x[self._nk:]
        xk2 = xk if (self.controller_init == "keep" and nk == self._nk) else np.zeros(nk)
        self.x = np.concatenate([xk2, xf])
        self._M, self._nk = M, nk
        self._out = np.zeros(M.shape[0])
        self._mode = new
        self.n_switches += 1
