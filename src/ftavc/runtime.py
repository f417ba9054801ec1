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


# Packed buffers (few arguments -> low call overhead):
#   Ib (int64): [nx, my, nd, mu, kz, rows, hold, k, n_guarded, n_out_guard, _,
#                guarded(my), bits(kz), mode_rec(1), istate(3 kz), mode_arr(4), ipar(6),
#                act_bits(kz)]
#   Fb (float): [x(nx), yg(my), ylast(my), d(nd), qamp(mu), out(rows), r(kz), c(kz),
#                fstate(9 kz), fpar(8), th(4 kz), wdt]
_IH = 11


@numba.njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def _fused_product(M, x, yg, dv, qamp, s, out):  # pragma: no cover - compiled
    """``out = M [x; y; d; qamp s]`` (reassociation allowed: SIMD; NaN semantics kept)."""
    nx, ny, nd, nq = x.size, yg.size, dv.size, qamp.size
    for i in range(M.shape[0]):
        acc = 0.0
        for j in range(nx):
            acc += M[i, j] * x[j]
        for j in range(ny):
            acc += M[i, nx + j] * yg[j]
        for j in range(nd):
            acc += M[i, nx + ny + j] * dv[j]
        for j in range(nq):
            acc += M[i, nx + ny + nd + j] * qamp[j] * s
        out[i] = acc


@numba.njit(cache=True, nogil=True)
def _rt_step(M, Fb, Ib, y, d):  # pragma: no cover - compiled
    """Guard -> fused controller/filter product -> supervisor -> state update."""
    nx, ny, nd, nq, kz, rows = Ib[0], Ib[1], Ib[2], Ib[3], Ib[4], Ib[5]
    hold = Ib[6] == 1
    o = 0
    x = Fb[o:o + nx]
    o += nx
    yg = Fb[o:o + ny]
    o += ny
    ylast = Fb[o:o + ny]
    o += ny
    dv = Fb[o:o + nd]
    o += nd
    qamp = Fb[o:o + nq]
    o += nq
    out = Fb[o:o + rows]
    o += rows
    r = Fb[o:o + kz].reshape((1, kz))
    o += kz
    c = Fb[o:o + kz].reshape((1, kz))
    o += kz
    fstate = Fb[o:o + 9 * kz].reshape((9, kz))
    o += 9 * kz
    fpar = Fb[o:o + 8]
    o += 8
    th = Fb[o:o + 4 * kz].reshape((4, kz))
    o += 4 * kz
    wdt = Fb[o]
    p = _IH
    guarded = Ib[p:p + ny]
    p += ny
    b = Ib[p:p + kz].reshape((1, kz))
    p += kz
    m = Ib[p:p + 1]
    p += 1
    istate = Ib[p:p + 3 * kz].reshape((3, kz))
    p += 3 * kz
    mode_arr = Ib[p:p + 4]
    p += 4
    ipar = Ib[p:p + 6]
    p += 6
    act_bits = Ib[p:p + kz]
    for i in range(ny):
        v = y[i]
        if np.isfinite(v):
            yg[i] = v
            ylast[i] = v
            guarded[i] = 0
        else:
            yg[i] = ylast[i] if hold else 0.0
            guarded[i] = 1
            Ib[8] += 1
    for i in range(nd):
        v = d[i]
        if np.isfinite(v):
            dv[i] = v
        else:
            dv[i] = 0.0
            Ib[8] += 1
    s = np.sin(wdt * Ib[7])
    _fused_product(M, x, yg, dv, qamp, s, out)
    for i in range(kz):
        r[0, i] = out[nq + i]
    sw = scan_kernel(r, fstate, istate, mode_arr, fpar, ipar, th, act_bits, False, c, b, m)
    for i in range(nx):
        x[i] = out[nq + kz + i]
    bad = False
    for i in range(nq):
        if not np.isfinite(out[i]):
            bad = True
    if bad:
        for i in range(nq):
            out[i] = 0.0
        Ib[9] += 1
    Ib[7] += 1
    return sw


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
            raise ModelError(
                "the runtime needs a discrete monitor (design it on discretize(sys, dt))"
            )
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
        self._mode = mode
        self.n_switches = 0
        self._pack(mode, x=None, keep_counters=False)
        self.sup.reset(mode)

    def _pack(self, mode: FaultMode, x, keep_counters: bool) -> None:
        """(Re)build the packed buffers for ``mode``, carrying supervisor state over."""
        M, nk, nf = self._fused(mode)
        nx, my, nd, mu, kz, rows = nk + nf, self.my, self.nd, self.mu, self.kz, M.shape[0]
        old = getattr(self, "_Fb", None)
        sup = self.sup
        Fb = np.zeros(nx + 2 * my + nd + mu + rows + 2 * kz + 9 * kz + 8 + 4 * kz + 1)
        Ib = np.zeros(_IH + my + kz + 1 + 3 * kz + 4 + 6 + kz, dtype=np.int64)
        Ib[:7] = [nx, my, nd, mu, kz, rows, int(self.nan_policy == "hold")]
        o = 0
        views = {}
        for name, size in (("x", nx), ("yg", my), ("ylast", my), ("d", nd), ("qamp", mu),
                           ("out", rows), ("r", kz), ("c", kz), ("fstate", 9 * kz),
                           ("fpar", 8), ("th", 4 * kz), ("wdt", 1)):
            views[name] = Fb[o:o + size]
            o += size
        p = _IH
        for name, size in (("guarded", my), ("bits", kz), ("m", 1), ("istate", 3 * kz),
                           ("mode_arr", 4), ("ipar", 6), ("act_bits", kz)):
            views[name] = Ib[p:p + size]
            p += size
        views["fstate"][:] = sup.fstate.ravel()
        views["fpar"][:] = sup.fpar
        views["th"][:] = sup.th.ravel()
        views["wdt"][0] = 2 * np.pi * self._freq * self.dt
        views["istate"][:] = sup.istate.ravel()
        views["mode_arr"][:] = sup.mode_arr
        views["ipar"][:] = sup.ipar
        views["act_bits"][:] = sup.act_bits
        views["qamp"][:] = self._mode_amp(mode)
        if old is not None and keep_counters:
            views["ylast"][:] = self._ylast
            views["c"][:] = self._c.ravel()
            views["bits"][:] = self._b.ravel()
            Ib[7:10] = self._Ib[7:10]
        if x is not None:
            views["x"][:] = x
        sup.fstate = views["fstate"].reshape(9, kz)
        sup.istate = views["istate"].reshape(3, kz)
        sup.mode_arr = views["mode_arr"]
        self._M, self._nk, self._Fb, self._Ib = M, nk, Fb, Ib
        self.x = views["x"]
        self._ylast = views["ylast"]
        self._r = views["r"].reshape(1, kz)
        self._c = views["c"].reshape(1, kz)
        self._b = views["bits"].reshape(1, kz)
        self._guarded = views["guarded"]
        self._out = views["out"]
        self._dbuf = np.zeros(nd)

    # ------------------------------------------------------------------ step
    @property
    def mode(self) -> FaultMode:
        return self._mode

    def step(self, y, d=None) -> np.ndarray:
        """One control sample: sensors ``y`` (and known disturbance ``d``) -> commands."""
        y = np.asarray(y, dtype=float)
        if y.shape != (self.my,):
            y = y.reshape(-1)
            if y.size != self.my:
                raise ModelError(f"y must have {self.my} entries, got {y.size}")
        dv = self._dbuf
        if d is not None and self.nd:
            dv = np.asarray(d, dtype=float).reshape(-1)
            if dv.size != self.nd:
                raise ModelError(f"d must have {self.nd} entries, got {dv.size}")
        sw = _rt_step(self._M, self._Fb, self._Ib, y, dv)
        u = self._out[:self.mu].copy()
        if sw >= 0:
            self._switch(self.sup.mode)
        return u

    @property
    def k(self) -> int:
        """Samples processed since the last reset."""
        return int(self._Ib[7])

    @property
    def last_guarded(self) -> np.ndarray:
        """Which sensor samples of the last step were replaced by the guard."""
        return self._guarded.astype(bool)

    @property
    def nonfinite_count(self) -> int:
        """Sensor/disturbance samples replaced by the guard so far."""
        return int(self._Ib[8])

    @property
    def output_guard_count(self) -> int:
        """Steps whose command was non-finite and replaced by zeros."""
        return int(self._Ib[9])

    @property
    def residual_raw(self) -> np.ndarray:
        return self._r[0].copy()

    @property
    def residual(self) -> np.ndarray:
        """Continuous residual of the last step."""
        return self._c[0].copy()

    @property
    def discrete(self) -> np.ndarray:
        return self._b[0].copy()

    def _mode_amp(self, mode: FaultMode) -> np.ndarray:
        amp = np.zeros(self.mu)
        if self._probe:
            for a in mode.failed:
                if a < self.mu:
                    amp[a] = self._amp[a]
        return amp

    def _switch(self, new: FaultMode) -> None:
        _, nk, _ = self._fused(new)
        xk = self.x[:self._nk]
        xf = self.x[self._nk:]
        xk2 = xk if (self.controller_init == "keep" and nk == self._nk) else np.zeros(nk)
        self._mode = new
        self.n_switches += 1
        self._pack(new, x=np.concatenate([xk2, xf]), keep_counters=True)
