"""Stability of the switched fault-tolerant loop: checked, not hoped for.

The dissertation (Ch. II "Stability of Fault-Tolerant Control", Ch. III) leaves the
stability of the switched loop open: "the existence of a common quadratic Lyapunov
function for a switched system is still lacking" and "demonstrated (although not proven)
that the system is stable when switching ... slower than the system dynamics". This
module builds the switched system the simulator actually runs and checks it four ways:

(a) :func:`mode_stability`       every closed loop stable (eigenvalues, margins);
(b) :func:`common_lyapunov`      a common quadratic Lyapunov function (LMI, cvxpy):
                                 proves stability under *arbitrary* switching;
(c) :func:`dwell_time_bound`     a guaranteed minimum dwell time from per-mode
                                 Lyapunov functions (Hespanha-Morse / Liberzon:
                                 ``tau > ln(mu) / lambda0``, jump maps included in mu);
(d) :func:`falsify_switching`    spectral radius of products over dwell-constrained
                                 periodic switching sequences: a value > 1 is a
                                 concrete destabilising sequence.

The switched system is over *pairs* (true plant fault configuration, active controller):
the supervisor sits in the old mode for the detection delay, so the loop "actuator u1
disconnected, nominal controller still active" is a mode of its own. The residual
generator (Beard-Jones filter, parity observers) is *excluded*: it runs in cascade (its
states never feed plant or controller, so the full closed-loop matrix is block
triangular and its spectrum is the loop's plus the filter's), and with strain-rate
sensing it has fixed, marginal eigenvalues at ``s = 0`` (``z = 1``) that no design can
move. No strict Lyapunov function exists for a system with a marginal block, and none
is needed: the loop's stability is a property of the plant-controller block; the
filter's boundedness is an input-output question (its ``s = 0`` modes integrate their
input, which the supervisor's DC block handles).
"""

from __future__ import annotations

import itertools
import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.linalg as sla

from .._validation import check_positive, is_discrete
from ..exceptions import ModelError
from ..lti import solve_lyapunov
from ..models.signals import input_indices, output_indices
from ..modes import FaultMode

__all__ = [
    "CheckRecord",
    "LoopMode",
    "SwitchedSystem",
    "SwitchingReport",
    "check_switching_stability",
    "closed_loop_modes",
    "common_lyapunov",
    "cvxpy_available",
    "dwell_time_bound",
    "falsify_switching",
    "mode_stability",
]

PROVEN, NOT_PROVEN, UNSTABLE = "proven", "not proven", "unstable"
SCENARIOS = ("matched", "reconfiguration", "all")
CONTROLLER_INIT = ("reset", "keep", "bumpless")


def cvxpy_available() -> bool:
    """True when the optional LMI dependency ``cvxpy`` can be imported."""
    try:
        import cvxpy  # noqa: F401
    except ImportError:  # pragma: no cover - depends on the environment
        return False
    return True


# =========================================================================== systems
@dataclass
class LoopMode:
    """One closed loop of the switched system.

    ``plant_mode`` is the true fault configuration (failed actuators apply 0),
    ``controller_mode`` the active controller; ``n_plant`` / ``n_controller`` the state
    split ``x = [x_plant, x_controller]``.
    """

    name: str
    A: np.ndarray
    plant_mode: FaultMode | None = None
    controller_mode: FaultMode | None = None
    n_plant: int = 0
    n_controller: int = 0
    S: np.ndarray | None = None  # [y; u_cmd] = S x (algebraic loop solved)

    @property
    def n(self) -> int:
        return int(self.A.shape[0])


@dataclass
class SwitchedSystem:
    """A family of LTI loops ``x' = A_i x`` (or ``x+ = A_i x``) with jump maps.

    Parameters
    ----------
    modes : list of LoopMode
    dt : float or None
        ``None``: continuous time. Otherwise the matrices are discrete (sample ``dt``).
    jumps : dict, optional
        ``(i, j) -> J`` state map applied when switching from mode ``i`` to ``j``
        (``x_j = J x_i``); missing entries are the identity (same dimension required).
    edges : list of (i, j), optional
        Allowed transitions. Default: every ordered pair ``i != j``.
    """

    modes: list[LoopMode]
    dt: float | None = None
    jumps: dict = field(default_factory=dict)
    edges: list | None = None
    info: dict = field(default_factory=dict)

    @classmethod
    def from_matrices(cls, matrices: Sequence, dt: float | None = None,
                      names: Sequence[str] | None = None, jumps: Mapping | None = None,
                      edges: Sequence | None = None) -> SwitchedSystem:
        """A switched system from plain matrices (textbook examples, other tools)."""
        mats = [np.atleast_2d(np.asarray(a, float)) for a in matrices]
        if not mats:
            raise ModelError("a switched system needs at least one matrix")
        for k, a in enumerate(mats):
            if a.ndim != 2 or a.shape[0] != a.shape[1] or not np.all(np.isfinite(a)):
                raise ModelError(f"matrix {k} must be square and finite, got shape {a.shape}")
        if dt is not None:
            check_positive(dt, "dt")
        nm = list(names) if names is not None else [f"A{k + 1}" for k in range(len(mats))]
        return cls([LoopMode(n, a, n_plant=a.shape[0]) for n, a in zip(nm, mats)],
                   None if dt is None else float(dt), dict(jumps or {}),
                   None if edges is None else [tuple(e) for e in edges])

    @property
    def discrete(self) -> bool:
        return self.dt is not None

    @property
    def names(self) -> list[str]:
        return [m.name for m in self.modes]

    def __len__(self) -> int:
        return len(self.modes)

    def allowed(self) -> list[tuple[int, int]]:
        if self.edges is not None:
            return list(self.edges)
        r = range(len(self.modes))
        return [(i, j) for i in r for j in r if i != j]

    def jump(self, i: int, j: int) -> np.ndarray:
        J = self.jumps.get((i, j))
        if J is not None:
            return J
        ni, nj = self.modes[i].n, self.modes[j].n
        if ni != nj:
            raise ModelError(f"no jump map from {self.modes[i].name} ({ni} states) to "
                             f"{self.modes[j].name} ({nj} states)")
        return np.eye(ni)

    def transition(self, i: int, hold: float | int) -> np.ndarray:
        """State transition of mode ``i`` over ``hold`` (seconds; samples if discrete)."""
        A = self.modes[i].A
        if self.discrete:
            return np.linalg.matrix_power(A, int(hold))
        return sla.expm(A * float(hold))

    def discretize(self, dt: float) -> SwitchedSystem:
        """Exact discretisation ``expm(A_i dt)`` of a continuous switched system."""
        if self.discrete:
            raise ModelError("the switched system is already discrete")
        check_positive(dt, "dt")
        modes = [LoopMode(m.name, sla.expm(m.A * dt), m.plant_mode, m.controller_mode,
                          m.n_plant, m.n_controller, m.S) for m in self.modes]
        return SwitchedSystem(modes, float(dt), dict(self.jumps), self.edges,
                              dict(self.info, discretized_from="continuous"))


# =========================================================================== loops
def _mats(sys: control.StateSpace) -> tuple[np.ndarray, ...]:
    n = sys.nstates
    return (np.asarray(sys.A, float).reshape(n, n),
            np.asarray(sys.B, float).reshape(n, sys.ninputs),
            np.asarray(sys.C, float).reshape(sys.noutputs, n),
            np.asarray(sys.D, float).reshape(sys.noutputs, sys.ninputs))


def _library_modes(library) -> list[FaultMode]:
    for attr in ("keys", "modes"):
        f = getattr(library, attr, None)
        if callable(f):
            try:
                keys = list(f())
                break
            except TypeError:
                continue
    else:
        keys = list(library)
    modes = [k for k in keys if isinstance(k, FaultMode)]
    if not modes:
        raise ModelError("the controller library has no FaultMode keys")
    return sorted(set(modes), key=lambda m: (len(m.failed), m.failed))


def _pairs(modes: list[FaultMode], scenario: str) -> list[tuple[FaultMode, FaultMode]]:
    """(true plant configuration, active controller) pairs of a scenario."""
    if scenario == "matched":
        return [(m, m) for m in modes]
    out = []
    for ctrl in modes:
        for pl in modes:
            if scenario == "all" or set(ctrl.failed) <= set(pl.failed):
                out.append((pl, ctrl))
    # a controller that does not command an actuator does not care whether it works:
    # (F, M) with F within M is the loop (M, M); keep one per distinct loop
    seen, uniq = set(), []
    for pl, ctrl in out:
        key = (tuple(sorted(set(pl.failed) - set(ctrl.failed))), ctrl)
        if scenario == "all" or key not in seen:
            seen.add(key)
            uniq.append((pl, ctrl))
    return uniq


def _interconnect(Ap, Bpu, Cpy, Dpu, K, g):
    """Closed loop ``[x_p; x_k]`` of plant and controller, applied input ``g * u_cmd``."""
    Ak, Bk, Ck, Dk = K
    npl, nk = Ap.shape[0], Ak.shape[0]
    my, mu = Cpy.shape[0], Bpu.shape[1]
    G = np.diag(g)
    # algebraic signals s = [y; u_cmd]:  y = Cp xp + Dpu G uc,  uc = Ck xk + Dk y
    Ms = np.zeros((my + mu, my + mu))
    Ms[:my, my:] = Dpu @ G
    Ms[my:, :my] = Dk
    Nx = np.zeros((my + mu, npl + nk))
    Nx[:my, :npl] = Cpy
    Nx[my:, npl:] = Ck
    IM = np.eye(my + mu) - Ms
    if np.linalg.cond(IM) > 1e12:
        raise ModelError("ill-posed algebraic loop: I - D_plant D_controller is singular")
    S = np.linalg.solve(IM, Nx)
    A = np.zeros((npl + nk, npl + nk))
    A[:npl, :npl] = Ap
    A[:npl] += Bpu @ G @ S[my:]
    A[npl:, npl:] = Ak
    A[npl:] += Bk @ S[:my]
    return A, S


def closed_loop_modes(plant: control.StateSpace, library, scenario: str = "reconfiguration",
                      *, dt: float | None = None, controller_init: str = "reset",
                      monitored: Sequence[int] | None = None) -> SwitchedSystem:
    """Closed-loop matrices of every relevant (plant fault configuration, controller) pair.

    Parameters
    ----------
    plant : StateSpace
        Plant with actuator inputs ``u1..um`` and sensors ``y1..ym`` (other inputs, e.g.
        ``d`` and noise, are exogenous and ignored). Continuous, or discrete.
    library : mapping FaultMode -> StateSpace
        The controller library (``ftavc.controllers.ControllerLibrary`` or a dict):
        every controller from all sensors to all actuator commands.
    scenario : {"matched", "reconfiguration", "all"}
        ``"matched"``: loops (M, M) only. ``"reconfiguration"``: also every loop in
        which faults have occurred that the active controller does not know yet
        (plant F strictly containing controller M: the detection delay). ``"all"``:
        every pair (also wrong isolation and repaired actuators).
    dt : float, optional
        Sample time of a sampled-data loop (plant ZOH at ``dt``). Taken from the
        controllers when they are discrete. With continuous (or continuous static)
        controllers and a continuous plant the loop is continuous; use
        :meth:`SwitchedSystem.discretize` for its exact discretisation.
    controller_init : {"reset", "keep", "bumpless"}
        Jump map at a controller switch, the simulator's rule
        (``ftavc.simulation.Simulator(controller_init=...)``): new controller state zero;
        old state kept if the dimensions match; or the least-squares state reproducing
        the last command, ``C_new x_k = u_cmd - D_new y``. A change of the plant
        configuration alone (fault onset / repair) keeps the state (identity).
    monitored : sequence of int, optional
        Restrict to modes whose failed actuators are all in ``monitored``.

    Returns
    -------
    SwitchedSystem
        Modes named ``"plant <F> / ctrl <M>"``. Every transition between two loops is
        allowed (conservative: the graph does not encode which fault events can follow
        which); a controller change applies the jump map, a plant change alone does not.
    """
    if not isinstance(plant, control.StateSpace):
        raise ModelError(f"plant must be a StateSpace, got {type(plant).__name__}")
    if scenario not in SCENARIOS:
        raise ModelError(f"scenario must be one of {SCENARIOS}, got {scenario!r}")
    if controller_init not in CONTROLLER_INIT:
        raise ModelError(f"controller_init must be one of {CONTROLLER_INIT}, got "
                         f"{controller_init!r}")
    iu, iy = input_indices(plant, "u"), output_indices(plant, "y")
    if not iu or not iy:
        raise ModelError("plant needs actuator inputs 'u1..' and sensor outputs 'y1..'")
    mu, my = len(iu), len(iy)
    modes = _library_modes(library)
    if monitored is not None:
        mon = {int(a) for a in monitored}
        modes = [m for m in modes if set(m.failed) <= mon]
    for m in modes:
        if any(a >= mu for a in m.failed):
            raise ModelError(f"fault mode {m} names an actuator the plant does not have "
                             f"({mu} actuators)")
    ctrls = {}
    dts = set()
    for m in modes:
        K = library[m]
        if not isinstance(K, control.StateSpace):
            raise ModelError(f"controller for mode {m} is not a StateSpace")
        if K.ninputs != my or K.noutputs != mu:
            raise ModelError(f"controller for mode {m} maps {K.ninputs} -> {K.noutputs} "
                             f"signals; expected all {my} sensors -> all {mu} actuators")
        if is_discrete(K):
            if K.dt is True:
                raise ModelError(f"controller for mode {m} is discrete with dt=True")
            dts.add(float(K.dt))
        ctrls[m] = _mats(K)
    if is_discrete(plant):
        if plant.dt is True:
            raise ModelError("plant is discrete with unspecified dt=True")
        dts.add(float(plant.dt))
    if dt is not None:
        check_positive(dt, "dt")
        if dts and any(abs(d - dt) > 1e-12 * dt for d in dts):
            raise ModelError(f"dt={dt} differs from the controllers'/plant's sample time {dts}")
        dts.add(float(dt))
    if len(dts) > 1:
        raise ModelError(f"controllers and plant have different sample times {sorted(dts)}")
    sampled = bool(dts)
    Ap, Bp, Cp, Dp = _mats(plant)
    Bpu, Cpy, Dpu = Bp[:, iu], Cp[iy], Dp[np.ix_(iy, iu)]
    h = dts.pop() if sampled else None
    if sampled and not is_discrete(plant):
        n = Ap.shape[0]
        M = np.zeros((n + mu, n + mu))
        M[:n, :n], M[:n, n:] = Ap * h, Bpu * h
        E = sla.expm(M)
        Ap, Bpu = E[:n, :n], E[:n, n:]
    for m, K in ctrls.items():
        if K[0].shape[0] and not sampled and is_discrete(library[m]):
            raise ModelError(f"controller for mode {m} is in the wrong time domain")
    loops: list[LoopMode] = []
    for pl, ctrl in _pairs(modes, scenario):
        g = np.ones(mu)
        g[list(pl.failed)] = 0.0
        A, S = _interconnect(Ap, Bpu, Cpy, Dpu, ctrls[ctrl], g)
        loops.append(LoopMode(f"plant {pl.name} / ctrl {ctrl.name}", A, pl, ctrl,
                              Ap.shape[0], ctrls[ctrl][0].shape[0], S))
    jumps = {}
    for i, li in enumerate(loops):
        for j, lj in enumerate(loops):
            if i != j and li.controller_mode != lj.controller_mode:
                jumps[(i, j)] = _jump(li, lj, ctrls[lj.controller_mode], controller_init, my)
    info = {"scenario": scenario, "controller_init": controller_init,
            "time_domain": "discrete (sampled-data, plant ZOH)" if sampled else "continuous",
            "plant_states": int(Ap.shape[0]), "modes": [m.name for m in modes],
            "excluded": "residual generator (cascade; marginal fixed eigenvalues at s=0)"}
    return SwitchedSystem(loops, h, jumps, None, info)


def _jump(li: LoopMode, lj: LoopMode, Kj, rule: str, my: int) -> np.ndarray:
    """State map at a controller switch from loop ``li`` to ``lj`` (simulator's rule)."""
    npl, nk_i, nk_j = li.n_plant, li.n_controller, lj.n_controller
    J = np.zeros((npl + nk_j, npl + nk_i))
    J[:npl, :npl] = np.eye(npl)
    if nk_j == 0:
        return J
    if rule == "keep" and nk_i == nk_j:
        J[npl:, npl:] = np.eye(nk_j)
    elif rule == "bumpless":
        _, _, Ck, Dk = Kj
        S = li.S  # [y; u_cmd] of the old loop as a function of its state
        target = S[my:] - Dk @ S[:my]
        J[npl:, :] = np.linalg.pinv(Ck) @ target
    return J


# =========================================================================== records
def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if math.isfinite(f) else (None if math.isnan(f) else ("inf" if f > 0 else "-inf"))
    if isinstance(v, (np.integer, int)) and not isinstance(v, bool):
        return int(v)
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, FaultMode):
        return v.name
    return v if v is None or isinstance(v, str) else str(v)


@dataclass
class CheckRecord:
    """Result of one check: ``verdict`` in {"proven", "not proven", "unstable"} (or
    ``"not checked: ..."``), a one-line ``message`` and the numbers in ``details``.
    Matrices (e.g. the Lyapunov matrices) are kept in ``data``, outside the summary."""

    name: str
    verdict: str
    message: str
    details: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict, repr=False)

    def summary(self) -> dict:
        return _jsonable({"check": self.name, "verdict": self.verdict,
                          "message": self.message, **self.details})


# =========================================================================== (a)
def mode_stability(system: SwitchedSystem, tol: float = 1e-9) -> CheckRecord:
    """(a) Every loop stable: spectral abscissa < 0 (radius < 1 if discrete), margins.

    Continuous margin: decay rate ``-max Re(lambda)`` [1/s] and minimum damping ratio;
    discrete: ``1 - rho``.
    """
    rows = []
    worst = None
    for m in system.modes:
        ev = np.linalg.eigvals(m.A) if m.n else np.zeros(0)
        if system.discrete:
            rho = float(np.max(np.abs(ev), initial=0.0))
            margin = 1.0 - rho
            row = {"mode": m.name, "spectral_radius": rho, "margin": margin}
        else:
            absc = float(np.max(ev.real, initial=-np.inf))
            margin = -absc
            wn = np.abs(ev)
            zeta = float(np.min(np.where(wn > 0, -ev.real / np.where(wn > 0, wn, 1), 1.0),
                                initial=1.0))
            row = {"mode": m.name, "abscissa": absc, "margin": margin,
                   "min_damping_ratio": zeta}
        rows.append(row)
        if worst is None or margin < worst["margin"]:
            worst = row
    unstable = [r["mode"] for r in rows if r["margin"] <= tol]
    if unstable:
        # how fast: e-folding time of the fastest-growing unstable loop (continuous
        # [ms]; discrete: samples x dt) -- compare with the detection delay
        efold = {}
        for r in rows:
            if r["margin"] <= tol:
                if system.discrete:
                    grow = math.log(max(r["spectral_radius"], 1.0)) / system.dt
                else:
                    grow = -r["margin"]
                efold[r["mode"]] = 1e3 / grow if grow > 0 else math.inf
        worst = min(efold, key=efold.get)
        return CheckRecord("mode_stability", UNSTABLE,
                           f"{len(unstable)} of {len(rows)} loops unstable: {unstable} "
                           f"(fastest: {worst}, amplitude x e every {efold[worst]:.3g} ms)",
                           {"modes": rows, "unstable": unstable, "e_folding_ms": efold})
    unit = "" if system.discrete else " 1/s"
    return CheckRecord("mode_stability", PROVEN,
                       f"all {len(rows)} loops stable; smallest margin {worst['margin']:.4g}"
                       f"{unit} ({worst['mode']})", {"modes": rows, "unstable": []})


# =========================================================================== coordinates
def _real_modal_basis(A: np.ndarray, max_cond: float = 1e8) -> np.ndarray:
    """Real modal basis of ``A`` (blocks ``[[s, w], [-w, s]]``); balancing as fallback."""
    n = A.shape[0]
    if n == 0:
        return np.eye(0)
    w, V = np.linalg.eig(A)
    cols = []
    for k in range(n):
        tol = 1e-12 * max(1.0, abs(w[k]))
        v = V[:, k] / np.linalg.norm(V[:, k])
        if w[k].imag > tol:
            # Re and Im scaled together: the block stays [[s, w], [-w, s]] (normal)
            cols += [math.sqrt(2) * v.real, math.sqrt(2) * v.imag]
        elif w[k].imag >= -tol:
            cols.append(v.real / np.linalg.norm(v.real))
    T = np.column_stack(cols) if len(cols) == n else None
    if T is None or not np.all(np.isfinite(T)) or np.linalg.cond(T) > max_cond:
        _, (sc, _) = sla.matrix_balance(A, permute=False, separate=True)
        T = np.diag(sc)
    return T


@dataclass
class _Coords:
    """Well-conditioned coordinates ``x = T_i z`` and time scale for the LMIs."""

    A: list  # transformed (and time-scaled if continuous) matrices
    T: list
    scale: float  # continuous: A_tilde = T^-1 A T / scale


def _coordinates(system: SwitchedSystem, common: bool) -> _Coords:
    mats = [m.A for m in system.modes]
    if common:
        T0 = _real_modal_basis(mats[0])
        Ts = [T0] * len(mats)
    else:
        Ts = [_real_modal_basis(a) for a in mats]
    At = [np.linalg.solve(T, a @ T) for a, T in zip(mats, Ts)]
    scale = 1.0
    if not system.discrete:
        scale = max(max(float(np.max(np.abs(np.linalg.eigvals(a))) if a.size else 0.0)
                         for a in mats), 1e-300)
        At = [a / scale for a in At]
    return _Coords(At, Ts, scale)


def _lyap_margin(A: np.ndarray, P: np.ndarray, discrete: bool) -> float:
    """Largest eigenvalue of ``A'P + PA`` (``A'PA - P``) relative to ``lambda_max(P)``."""
    M = A.T @ P @ A - P if discrete else A.T @ P + P @ A
    return float(np.max(np.linalg.eigvalsh((M + M.T) / 2)) / np.max(np.linalg.eigvalsh(P)))


# =========================================================================== (b)
def common_lyapunov(system: SwitchedSystem, *, solver: str | None = None,
                    include_jumps: bool = True, rel_margin: float = 1e-11,
                    max_states: int = 80, decay_max_states: int = 12,
                    dual_max_states: int = 12) -> CheckRecord:
    """(b) Common quadratic Lyapunov function: ``A_i' P + P A_i < 0`` for all i.

    Discrete: ``A_i' P A_i - P < 0``. With non-identity jump maps the condition
    ``J' P J <= P`` is added (``V`` must not increase at a switch). Solved as an LMI
    with cvxpy (Clarabel, else SCS) in a common real modal basis of the first loop,
    time-scaled (both leave feasibility unchanged): ``I <= P <= kappa I``,
    ``A_i' P + P A_i <= -eps I``, minimise ``kappa``. Any returned ``P`` is validated
    independently (numpy eigenvalues of ``P`` and of every Lyapunov matrix, in the
    original coordinates too); the solver's status alone is never trusted.

    For continuous loops of at most ``decay_max_states`` states the found P is then
    improved to (nearly) the largest common decay rate ``alpha`` (bisection on the GEVP
    ``A_i' P + P A_i <= -2 alpha P``), reported as ``common_decay_rate_per_s`` (the
    guaranteed decay of ``V`` under arbitrary switching).

    When the LMI is infeasible (no jumps, at most ``dual_max_states`` states) the
    theorem of alternatives is used to *prove* that no CQLF exists: matrices
    ``Z_i >= 0`` with ``sum_i (A_i Z_i + Z_i A_i') > 0`` (discrete:
    ``sum_i (A_i Z_i A_i' - Z_i) > 0``) contradict any ``P > 0`` (``<P, sum ...> > 0``).
    The certificate is projected onto the PSD cone and checked with numpy
    (``details["no_cqlf_certificate"]``). The switching verdict stays "not proven":
    no CQLF does not mean unstable.

    Validation threshold: every ``lambda_max(A_i'P + PA_i) / lambda_max(P)`` must be
    below ``-rel_margin`` (1e-11). By Weyl's inequality the round-off of forming and
    diagonalising ``A'P + PA`` shifts it by at most ~``n eps ||A||`` (~1e-14 here, with
    ``||A|| ~ 1`` after time scaling), so 1e-11 is a margin of ~1000x.

    Verdict: "proven" (validated CQLF: stable under arbitrary switching, jumps
    included), "unstable" (a loop itself is unstable), "not proven" (infeasible, or a P
    that fails validation), "not checked: ..." (cvxpy missing, dimensions differ).
    """
    name = "common_lyapunov"
    a = mode_stability(system)
    if a.verdict == UNSTABLE:
        return CheckRecord(name, UNSTABLE, "no CQLF: " + a.message,
                           {"unstable": a.details["unstable"]})
    dims = {m.n for m in system.modes}
    if len(dims) != 1:
        return CheckRecord(name, "not checked: loops have different state dimensions",
                           f"state dimensions {sorted(dims)}; a common P needs one state space",
                           {})
    n = dims.pop()
    if n > max_states:
        return CheckRecord(name, f"not checked: {n} states > max_states={max_states}",
                           "LMI too large for this setting", {"n": n})
    if not cvxpy_available():
        return CheckRecord(name, "not checked: cvxpy missing",
                           "install the optional dependency cvxpy for the LMI checks", {})
    import cvxpy as cp

    co = _coordinates(system, common=True)
    T = co.T[0]
    Tinv = np.linalg.inv(T)
    jumps = []
    if include_jumps:
        for (i, j) in system.allowed():
            J = system.jump(i, j)
            if not np.allclose(J, np.eye(n)):
                jumps.append(((i, j), Tinv @ J @ T))
    t0 = time.perf_counter()
    P = cp.Variable((n, n), symmetric=True)
    kappa = cp.Variable()
    # right-hand side -W with W > 0: the LMI is homogeneous in P, so any W gives the same
    # feasibility; W = the first loop's own decay in its modal basis (diag(-Re lambda_k),
    # for which P = I solves it) balances slow and fast modes (a plain -I left the
    # 40-state beam problem at the solver's precision, dual optimum ~ -3e-8)
    W = _rhs_weight(co.A[0], system.discrete)
    I = np.eye(n)
    cons = [P >> I, P << kappa * I]
    for At in co.A:
        M = At.T @ P @ At - P if system.discrete else At.T @ P + P @ At
        cons.append((M + M.T) / 2 << -W)
    for _, Jt in jumps:
        M = Jt.T @ P @ Jt - P
        cons.append((M + M.T) / 2 << 0)
    prob = cp.Problem(cp.Minimize(kappa), cons)
    status, used = _solve(prob, solver)
    t_solve = time.perf_counter() - t0
    det = {"n": n, "n_loops": len(system), "n_jump_constraints": len(jumps), "solver": used,
           "solver_status": status, "solve_time_s": t_solve}
    if P.value is None:
        msg = f"no CQLF found (solver {used}: {status})"
        if not jumps and n <= dual_max_states:
            cert = _dual_certificate(co.A, system.discrete, solver)
            det["no_cqlf_certificate"] = cert is not None
            if cert is not None:
                det["certificate_min_eig"] = cert["min_eig"]
                T = co.T[0]
                zdata = {"Z": [T @ Z @ T.T for Z in cert["Z"]]}  # original coordinates
                msg = ("no CQLF exists: dual certificate Z_i >= 0 with sum of "
                       f"{'A Z A^T - Z' if system.discrete else 'A Z + Z A^T'} > 0 "
                       f"validated (min eigenvalue {cert['min_eig']:.3g})")
                return CheckRecord(name, NOT_PROVEN, msg, det, zdata)
        return CheckRecord(name, NOT_PROVEN, msg, det)
    Pt = (P.value + P.value.T) / 2
    ok, val = _validate_common(system, co, Pt, jumps, rel_margin)
    det.update(val)
    if ok and n <= decay_max_states and not system.discrete:
        Pd, alpha = _max_common_decay(co, jumps, Pt, solver, system.discrete)
        if Pd is not None:
            Pt = Pd
            ok, val = _validate_common(system, co, Pt, jumps, rel_margin)
            det.update(val)
    if ok:
        rate = _rates(co.A, [Pt] * len(co.A), system.discrete)
        det["common_decay_rate_per_s"] = min(rate) * (1.0 / system.dt if system.discrete
                                                       else co.scale)
        Porig = Tinv.T @ Pt @ Tinv
        Porig = (Porig + Porig.T) / 2
        return CheckRecord(name, PROVEN,
                           f"CQLF found and validated (V decays >= "
                           f"{det['common_decay_rate_per_s']:.4g} 1/s under any switching; "
                           f"cond(P) {val['cond_P']:.3g})",
                           det, {"P": Porig, "P_scaled": Pt, "T": T})
    return CheckRecord(name, NOT_PROVEN,
                       f"solver returned P ({status}) but it fails validation: "
                       f"worst margin {val['worst_lyapunov_margin']:.3g}", det, {"P_scaled": Pt})


def _rhs_weight(A0: np.ndarray, discrete: bool) -> np.ndarray:
    """Positive diagonal weight from the first loop's symmetric part (modal basis)."""
    M = -(A0.T @ A0 - np.eye(A0.shape[0])) if discrete else -(A0 + A0.T) / 2
    d = np.diag(M).copy()
    top = float(np.max(d)) if d.size and np.max(d) > 0 else 1.0
    return np.diag(np.clip(d, 1e-3 * top, None) / top)


def _dual_certificate(mats, discrete: bool, solver: str | None):
    """Theorem-of-alternatives certificate that no common quadratic P exists."""
    import cvxpy as cp

    n = mats[0].shape[0]
    Z = [cp.Variable((n, n), symmetric=True) for _ in mats]
    t = cp.Variable()
    tot = 0
    for A, Zi in zip(mats, Z):
        tot = tot + (A @ Zi @ A.T - Zi if discrete else A @ Zi + Zi @ A.T)
    cons = [Zi >> 0 for Zi in Z] + [sum(cp.trace(Zi) for Zi in Z) == 1,
                                     (tot + tot.T) / 2 >> t * np.eye(n), t <= 1.0]
    status, _ = _solve(cp.Problem(cp.Maximize(t), cons), solver)
    if not status.startswith("optimal") or any(Zi.value is None for Zi in Z):
        return None
    # exact check: project each Z_i onto the PSD cone, recompute the sum
    S = np.zeros((n, n))
    Zs = []
    for A, Zi in zip(mats, Z):
        w, V = np.linalg.eigh((Zi.value + Zi.value.T) / 2)
        Zp = (V * np.clip(w, 0.0, None)) @ V.T
        Zs.append(Zp)
        S += A @ Zp @ A.T - Zp if discrete else A @ Zp + Zp @ A.T
    lam = float(np.min(np.linalg.eigvalsh((S + S.T) / 2)))
    ok = lam > 1e-12 * max(1.0, float(np.max(np.abs(S))))
    return {"min_eig": lam, "Z": Zs} if ok else None


def _max_common_decay(co, jumps, P0, solver, discrete, n_bisect: int = 10):
    """Bisection on the common decay rate of ``V = x'Px`` (continuous loops)."""
    import cvxpy as cp

    n = P0.shape[0]
    rates = _rates(co.A, [P0] * len(co.A), discrete)
    lo = min(rates) / 2  # V-rate of the feasible P0, as the GEVP's alpha
    hi = min(-float(np.max(np.linalg.eigvals(a).real)) for a in co.A)
    best = None
    for _ in range(n_bisect):
        mid = (lo + hi) / 2
        P = cp.Variable((n, n), symmetric=True)
        cons = [P >> np.eye(n)]
        for At in co.A:
            M = At.T @ P + P @ At + 2 * mid * P
            cons.append((M + M.T) / 2 << 0)
        for _, Jt in jumps:
            M = Jt.T @ P @ Jt - P
            cons.append((M + M.T) / 2 << 0)
        prob = cp.Problem(cp.Minimize(cp.trace(P)), cons)
        status, _ = _solve(prob, solver)
        Pv = None if P.value is None else (P.value + P.value.T) / 2
        r = None if Pv is None else _rates(co.A, [Pv] * len(co.A), discrete)
        if status.startswith("optimal") and r is not None and min(r) > 0:
            best, lo = (Pv, min(r) / 2), max(lo, min(min(r) / 2, mid))
            if min(r) / 2 < mid * 0.9:  # solver tolerance: do not chase it
                hi = mid
        else:
            hi = mid
        if hi - lo < 1e-3 * hi:
            break
    return (None, None) if best is None else best


def _solve(prob, solver: str | None) -> tuple[str, str]:
    import cvxpy as cp

    order = [solver] if solver else ["CLARABEL", "SCS"]
    last = "no solver"
    for s in order:
        if s not in cp.installed_solvers():
            last = f"{s} not installed"
            continue
        try:
            prob.solve(solver=s)
            return str(prob.status), s
        except cp.error.SolverError as exc:  # try the next solver
            last = f"{s} failed: {exc}"
    return last, "none"


def _validate_common(system, co, Pt, jumps, rel_margin):
    evP = np.linalg.eigvalsh(Pt)
    margins = [_lyap_margin(a, Pt, system.discrete) for a in co.A]
    jm = [float(np.max(np.linalg.eigvalsh(Jt.T @ Pt @ Jt - Pt)) / evP[-1]) for _, Jt in jumps]
    # original coordinates (independent of the transformation)
    Tinv = np.linalg.inv(co.T[0])
    Po = Tinv.T @ Pt @ Tinv
    Po = (Po + Po.T) / 2
    orig = [_lyap_margin(m.A, Po, system.discrete) for m in system.modes]
    # the verdict uses the well-conditioned coordinates (a congruence: signs of the
    # eigenvalues are those of the original problem, Sylvester); the original-coordinate
    # numbers are reported (they carry the round-off of badly scaled models)
    ok = evP[0] > 0 and max(margins) < -rel_margin and all(x <= 1e-9 for x in jm)
    return bool(ok), {"min_eig_P": float(evP[0]), "cond_P": float(evP[-1] / evP[0]),
                      "worst_lyapunov_margin": float(max(margins)),
                      "lyapunov_margins": margins,
                      "worst_margin_original_coordinates": float(max(orig)),
                      "worst_jump_margin": float(max(jm)) if jm else None}


# =========================================================================== (c)
def _per_mode_lyapunov(A: np.ndarray, frac: float, discrete: bool):
    """``P`` with ``V' <= -lam V`` (``V+ <= r V``) for a fraction of the best rate."""
    n = A.shape[0]
    ev = np.linalg.eigvals(A)
    if discrete:
        rho = max(float(np.max(np.abs(ev))), 1e-300)
        gamma = rho ** frac  # in (rho, 1): A / gamma is Schur
        P = solve_lyapunov((A / gamma).T, np.eye(n), True, equation="per-mode Stein")
        # A'PA = gamma^2 (P - I) <= gamma^2 P: V decays by exp(-lam) per sample
        return (P + P.T) / 2, -2.0 * frac * math.log(rho)
    absc = float(np.max(ev.real))
    lam = -2.0 * frac * absc  # V decay rate
    P = solve_lyapunov((A + lam / 2 * np.eye(n)).T, np.eye(n), False,
                       equation="per-mode Lyapunov")
    return (P + P.T) / 2, lam


def _rates(mats, Ps, discrete: bool) -> list[float] | None:
    """Exact decay rate of each ``V_i = x' P_i x`` along loop i (generalised eigenvalues):
    continuous ``-lambda_max(A'P + PA, P)``; discrete ``-ln lambda_max(A'PA, P)``."""
    out = []
    for A, P in zip(mats, Ps):
        P = (P + P.T) / 2
        if np.linalg.eigvalsh(P)[0] <= 0:
            return None
        if discrete:
            M = A.T @ P @ A
            g = float(np.max(sla.eigh((M + M.T) / 2, P, eigvals_only=True)))
            out.append(-math.log(g) if g > 0 else math.inf)
        else:
            M = A.T @ P + P @ A
            out.append(-float(np.max(sla.eigh((M + M.T) / 2, P, eigvals_only=True))))
    return out


def _mu(Ps, jumps_t, edges):
    worst, arg = 1.0, None
    for (i, j), Jt in zip(edges, jumps_t):
        # sup V_j(J x) / V_i(x) = lambda_max(J' P_j J, P_i)
        M = Jt.T @ Ps[j] @ Jt
        val = float(np.max(sla.eigh((M + M.T) / 2, Ps[i], eigvals_only=True)))
        if val > worst:
            worst, arg = val, (i, j)
    return worst, arg


def dwell_time_bound(system: SwitchedSystem, *, fractions: Sequence[float] | None = None,
                     common_P: np.ndarray | None = None, use_lmi: bool | None = None,
                     lmi_max_vars: int = 60) -> CheckRecord:
    """(c) Guaranteed minimum dwell time (Hespanha-Morse / Liberzon, jumps included).

    Per loop ``i`` a quadratic ``V_i = x' P_i x`` with ``V_i' <= -lambda_i V_i``
    (discrete: ``V_i(x+) <= e^{-lambda_i} V_i(x)`` per sample); at a switch ``i -> j``
    with jump map ``J``: ``V_j(J x) <= mu V_i(x)``, ``mu = max lambda_max(J' P_j J, P_i)``
    over the allowed transitions. Every switching signal whose dwell between switches
    is at least ``tau* = ln(mu) / lambda0`` (``lambda0 = min lambda_i``) is stable
    (``tau*`` in seconds; discrete: samples times ``dt``).

    ``P_i`` is chosen to make the bound small: a family of shifted Lyapunov equations
    ``(A_i + lam/2 I)' P + P (A_i + lam/2 I) = -I`` in a common real modal basis, over
    a grid of decay fractions ``lam / (2 alpha_i)``; the CQLF (if given) as a
    candidate; and, when cvxpy is available and ``use_lmi`` (default: only when the
    loops have at most ``lmi_max_vars`` Lyapunov unknowns in all, sum of n(n+1)/2), an
    LMI (bisection on ``mu`` for each of 5 decay rates: ``A_i' P_i + P_i A_i <= -lam
    P_i``, ``J' P_j J <= mu P_i``; about 60 solves). The smallest validated bound wins;
    the method is reported.
    """
    name = "dwell_time_bound"
    a = mode_stability(system)
    if a.verdict == UNSTABLE:
        return CheckRecord(name, UNSTABLE, "no dwell time stabilises: " + a.message,
                           {"tau_seconds": None})
    edges = system.allowed()
    dims = {m.n for m in system.modes}
    co = _coordinates(system, common=len(dims) == 1)
    jumps_t = [np.linalg.solve(co.T[j], system.jump(i, j) @ co.T[i]) for (i, j) in edges]
    fr = (list(fractions) if fractions is not None
          else list(np.r_[np.linspace(0.05, 0.95, 19), 0.98]))
    best = {"tau": math.inf}
    t0 = time.perf_counter()
    def consider(Ps, method, frac=None):
        nonlocal best
        rates = _rates(co.A, Ps, system.discrete)
        if rates is None or min(rates) <= 0:
            return
        lam0 = min(rates)
        mu, arg = _mu(Ps, jumps_t, edges) if edges else (1.0, None)
        tau = math.log(mu) / lam0 if mu > 1 + 1e-9 else 0.0  # equal P's: round-off
        if (tau, -lam0) < (best["tau"], -best.get("lambda0", 0.0)):
            best = {"tau": tau, "mu": mu, "lambda0": lam0, "fraction": frac, "arg": arg,
                    "method": method, "P": Ps}

    for f in fr:
        consider([_per_mode_lyapunov(At, f, system.discrete)[0] for At in co.A],
                 "shifted Lyapunov equations", f)
    # modal energy: P_i = T_i^-T T_i^-1 (identity in loop i's own real modal basis, where
    # A_i is block diagonal [[s, w], [-w, s]]: decays at the loop's full rate)
    modal = []
    for At in co.A:
        Ti = _real_modal_basis(At)
        Tinv = np.linalg.inv(Ti)
        modal.append(Tinv.T @ Tinv)
    consider(modal, "modal Lyapunov functions")
    if common_P is not None and len(dims) == 1:
        T = co.T[0]
        Pt = T.T @ common_P @ T
        consider([Pt] * len(system), "common Lyapunov function")
    lmi_note = None
    n_vars = sum(m.n * (m.n + 1) // 2 for m in system.modes)
    if use_lmi is None:
        use_lmi = cvxpy_available() and n_vars <= lmi_max_vars
    if use_lmi:
        if not cvxpy_available():
            lmi_note = "not checked: cvxpy missing"
        else:
            res = _dwell_lmi(system, co, jumps_t, edges, best)
            if res is not None and res["tau"] < best["tau"]:
                best = res
            lmi_note = "run"
    # cross-check with the controller library's own bound (ftavc.controllers.switching,
    # identity jumps only, shifted Lyapunov equations): reported, not used (no P_i to
    # validate against the jump maps)
    cross = None
    if len(dims) == 1 and all(np.allclose(system.jump(i, j), np.eye(system.modes[i].n))
                              for (i, j) in edges):
        try:
            from ..controllers.switching import dwell_time as _ctrl_dwell
        except ImportError:  # pragma: no cover - the controllers package changed
            _ctrl_dwell = None
        if _ctrl_dwell is not None:
            dw = _ctrl_dwell([m.A for m in system.modes], system.discrete)
            val = float(dw.get("dwell", math.inf))
            cross = val * system.dt if system.discrete else val
    elapsed = time.perf_counter() - t0
    scale = co.scale
    tau = best["tau"]
    if system.discrete:
        samples = tau
        tau_s = samples * system.dt
        lam_si = best["lambda0"] / system.dt
    else:
        tau_s = tau / scale
        samples = None
        lam_si = best["lambda0"] * scale
    Pi = [np.linalg.solve(T.T, np.linalg.solve(T.T, P.T).T) for P, T in zip(best["P"], co.T)]
    arg = best["arg"]
    det = {"tau_seconds": tau_s, "tau_samples": samples, "mu": best["mu"],
           "lambda0_per_s": lam_si, "method": best["method"],
           "decay_fraction": best["fraction"],
           "worst_transition": None if arg is None else
           [system.modes[arg[0]].name, system.modes[arg[1]].name],
           "lmi": lmi_note, "time_s": elapsed,
           "controllers_switching_dwell_s": cross}
    msg = (f"any switching with dwell >= {tau_s * 1e3:.4g} ms is stable "
           f"(mu = {best['mu']:.4g}, lambda0 = {lam_si:.4g} 1/s, {best['method']})")
    return CheckRecord(name, PROVEN, msg, det, {"P": Pi})


def _dwell_lmi(system, co, jumps_t, edges, best, n_rates: int = 5, n_bisect: int = 12):
    """LMI refinement: for a few decay rates, the smallest ``mu`` by bisection."""
    import cvxpy as cp

    n_loops = len(co.A)
    if system.discrete:
        rates = [float(np.max(np.abs(np.linalg.eigvals(a)))) for a in co.A]
        top = -2 * math.log(max(rates))  # V rate per sample
    else:
        top = 2 * min(-float(np.max(np.linalg.eigvals(a).real)) for a in co.A)
    out = None
    for f in np.linspace(0.2, 0.95, n_rates):
        lam = f * top
        lo, hi = 0.0, math.log(max(best["mu"], 1.0 + 1e-9)) * 1.05 + 1e-3
        found = None
        for _ in range(n_bisect):
            mid = (lo + hi) / 2
            Ps = _dwell_feasible(cp, system, co, jumps_t, edges, lam, math.exp(mid), n_loops)
            if Ps is not None:
                hi, found = mid, (Ps, math.exp(mid))
            else:
                lo = mid
            if hi - lo < 1e-3 * max(hi, 1e-3):
                break
        if found is None:
            continue
        Ps, _ = found
        # validate and recompute mu and the rates from the returned matrices
        okrates = _rates(co.A, Ps, system.discrete)
        if okrates is None or min(okrates) <= 0:
            continue
        lam0 = min(okrates)
        mu, arg = _mu(Ps, jumps_t, edges)
        tau = math.log(mu) / lam0 if mu > 1 else 0.0
        if out is None or tau < out["tau"]:
            out = {"tau": tau, "mu": mu, "lambda0": lam0, "fraction": float(f), "arg": arg,
                   "method": "LMI (validated)", "P": Ps}
    return out


def _dwell_feasible(cp, system, co, jumps_t, edges, lam, mu, n_loops):
    Pv = [cp.Variable((a.shape[0], a.shape[0]), symmetric=True) for a in co.A]
    cons = []
    for At, P in zip(co.A, Pv):
        I = np.eye(At.shape[0])
        cons.append(P >> I)
        if system.discrete:
            M = At.T @ P @ At - math.exp(-lam) * P
        else:
            M = At.T @ P + P @ At + lam * P
        cons.append((M + M.T) / 2 << 0)
    for (i, j), Jt in zip(edges, jumps_t):
        M = Jt.T @ Pv[j] @ Jt - mu * Pv[i]
        cons.append((M + M.T) / 2 << 0)
    prob = cp.Problem(cp.Minimize(sum(cp.trace(P) for P in Pv)), cons)
    status, _ = _solve(prob, None)
    if status not in ("optimal", "optimal_inaccurate") or any(P.value is None for P in Pv):
        return None
    Ps = [(P.value + P.value.T) / 2 for P in Pv]
    # accept only what the numbers confirm (small tolerance for the solver)
    for At, P in zip(co.A, Ps):
        M = At.T @ P @ At - math.exp(-lam) * P if system.discrete else At.T @ P + P @ At + lam * P
        if np.max(np.linalg.eigvalsh((M + M.T) / 2)) > 1e-7 * np.max(np.linalg.eigvalsh(P)):
            return None
    return Ps


# =========================================================================== (d)
def _cycles(n_modes: int, edges: set, max_len: int):
    """Cycles (i1..ik) along allowed edges, one representative per rotation."""
    for k in range(2, max_len + 1):
        for seq in itertools.product(range(n_modes), repeat=k):
            if seq[0] != min(seq):
                continue
            if any((seq[t], seq[(t + 1) % k]) not in edges for t in range(k)):
                continue
            rots = [seq[t:] + seq[:t] for t in range(k)]
            if seq != min(rots) or any(seq == rots[t] for t in range(1, k)):
                continue  # not canonical, or a repetition of a shorter cycle
            yield seq


def falsify_switching(system: SwitchedSystem, min_dwell: float, *, max_length: int = 4,
                      dwell_multiples: Sequence[float] = (1.0, 1.5, 2.0, 3.0),
                      tol: float = 1e-9) -> CheckRecord:
    """(d) Search for a destabilising dwell-constrained periodic switching sequence.

    For every cycle of allowed transitions ``i1 -> i2 -> ... -> ik -> i1`` (k = 2 ..
    ``max_length``) and every hold ``h = c * min_dwell`` (``c`` in ``dwell_multiples``;
    same hold in every mode of the cycle, and independent holds for 2-cycles), the
    monodromy matrix ``M = J_{k1} Phi_k(h) ... J_{21} Phi_1(h)`` is formed
    (``Phi = expm(A h)``, or ``A^N`` for discrete loops with ``N = round(h / dt)``,
    at least 1 sample). ``rho(M) > 1`` means that periodic switching grows without
    bound: an *unstable switching sequence*, reported with the sequence and holds.

    Verdict "unstable" if one is found, else "not proven" (a search is not a proof).
    """
    name = "falsify_switching"
    check_positive(min_dwell, "min_dwell")
    edges = set(system.allowed())
    if system.discrete:
        base = max(1, int(round(min_dwell / system.dt)))
        holds = sorted({max(base, int(round(c * base))) for c in dwell_multiples})
        to_s = system.dt
    else:
        holds = sorted({float(c * min_dwell) for c in dwell_multiples})
        to_s = 1.0
    a = mode_stability(system)
    t0 = time.perf_counter()
    phis = {(i, h): system.transition(i, h) for i in range(len(system)) for h in holds}
    worst = {"rho": -1.0, "growth_per_s": -math.inf}
    n_checked = 0
    unstable = None
    for seq in _cycles(len(system), edges, max_length):
        k = len(seq)
        hold_sets = [tuple([h] * k) for h in holds]
        if k == 2:
            hold_sets = [hs for hs in itertools.product(holds, repeat=2)]
        for hs in hold_sets:
            M = np.eye(system.modes[seq[0]].n)
            for t in range(k):
                i, j = seq[t], seq[(t + 1) % k]
                M = system.jump(i, j) @ (phis[(i, hs[t])] @ M)
            rho = float(np.max(np.abs(np.linalg.eigvals(M))))
            n_checked += 1
            period = sum(hs) * to_s
            growth = math.log(max(rho, 1e-300)) / period
            if growth > worst["growth_per_s"]:
                worst = {"rho": rho, "sequence": [system.modes[i].name for i in seq],
                         "holds_s": [h * to_s for h in hs], "growth_per_s": growth}
            if rho > 1 + tol and (unstable is None or growth > unstable["growth_per_s"]):
                unstable = {"rho": rho, "sequence": [system.modes[i].name for i in seq],
                            "holds_s": [h * to_s for h in hs], "growth_per_s": growth}
    det = {"min_dwell_s": float(min_dwell), "holds_s": [h * to_s for h in holds],
           "max_length": max_length, "n_products": n_checked, "worst": worst,
           "time_s": time.perf_counter() - t0}
    if a.verdict == UNSTABLE:
        det["unstable_sequence"] = {"sequence": a.details["unstable"][:1], "rho": None}
        return CheckRecord(name, UNSTABLE, "a loop is unstable by itself: " + a.message, det)
    if unstable is not None:
        det["unstable_sequence"] = unstable
        seq = " -> ".join(unstable["sequence"])
        return CheckRecord(name, UNSTABLE,
                           f"unstable switching sequence found: {seq} (holds "
                           f"{[round(h * 1e3, 4) for h in unstable['holds_s']]} ms, "
                           f"rho = {unstable['rho']:.6g})", det)
    return CheckRecord(name, NOT_PROVEN,
                       f"no unstable sequence among {n_checked} dwell-constrained cycles "
                       f"(worst growth {worst['growth_per_s']:.4g} 1/s, rho = {worst['rho']:.6g}: "
                       f"{' -> '.join(worst.get('sequence', []))})",
                       det)


# =========================================================================== report
@dataclass
class SwitchingReport:
    """All four checks for one controller library and supervisor dwell."""

    system: SwitchedSystem
    min_dwell: float
    checks: dict
    verdict: str
    message: str
    #: where ``min_dwell`` came from: ``"argument"``, ``"supervisor.min_dwell"`` (the
    #: dwell the supervisor enforces) or ``"supervisor.debounce"`` (fallback; a
    #: debounce does not enforce a dwell between switches of different faults)
    dwell_source: str = "argument"

    def summary(self) -> dict:
        """JSON-safe dictionary (``json.dumps`` works on it)."""
        out = {"verdict": self.verdict, "message": self.message,
               "min_dwell_s": self.min_dwell, "dwell_source": self.dwell_source,
               "system": _jsonable(self.system.info),
               "loops": self.system.names,
               "checks": {k: v.summary() for k, v in self.checks.items()}}
        return _jsonable(out)

    def to_json(self, **kw) -> str:
        return json.dumps(self.summary(), **kw)

    def report(self) -> str:
        """Short printable report."""
        info = self.system.info
        dom = info.get("time_domain", "discrete" if self.system.discrete else "continuous")
        lines = [f"switching stability: {self.verdict}", f"  {self.message}",
                 f"  dwell {self.min_dwell * 1e3:.4g} ms from {self.dwell_source}",
                 f"  {len(self.system)} loops ({info.get('scenario', '-')}, {dom})"]
        for k, c in self.checks.items():
            lines.append(f"  ({k}) {c.name:<18} {c.verdict:<14} {c.message}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.report()


def check_switching_stability(plant, library=None, min_dwell: float | None = None, *,
                              scenario: str = "reconfiguration", dt: float | None = None,
                              controller_init: str = "reset", supervisor=None,
                              monitored: Sequence[int] | None = None, max_length: int = 4,
                              solver: str | None = None, lmi_max_states: int = 80,
                              dwell_lmi: bool | None = None) -> SwitchingReport:
    """Run checks (a)-(d) and compare the configured minimum dwell with the bound.

    Parameters
    ----------
    plant : StateSpace or SwitchedSystem
        The plant (with ``library``), or an already built :class:`SwitchedSystem`.
    library : mapping FaultMode -> StateSpace
    min_dwell : float, optional
        Minimum time [s] between switches the supervisor guarantees. Default: the
        ``supervisor``'s ``min_dwell`` if it is > 0 (the dwell its automaton enforces,
        ``ftavc.supervisor.Supervisor``), else its ``debounce``. An explicit value wins.
        The source is reported in ``SwitchingReport.dwell_source``.
    scenario, dt, controller_init, monitored
        See :func:`closed_loop_modes`.
    max_length : int
        Longest cycle of the falsification search.
    lmi_max_states : int
        Largest loop for the CQLF LMI (a 40-state beam takes minutes with Clarabel).
    dwell_lmi : bool, optional
        LMI refinement of the dwell bound (default: small problems only, see
        :func:`dwell_time_bound`).

    Returns
    -------
    SwitchingReport
        ``verdict``: "proven" (CQLF, or ``min_dwell >= tau*``), "unstable" (a loop or a
        dwell-constrained sequence is unstable), "not proven" otherwise.
    """
    if isinstance(plant, SwitchedSystem):
        system = plant
    else:
        if library is None:
            raise ModelError("give the controller library")
        system = closed_loop_modes(plant, library, scenario, dt=dt,
                                   controller_init=controller_init, monitored=monitored)
    source = "argument"
    if min_dwell is None:
        if supervisor is None:
            raise ModelError("give min_dwell or a supervisor (its min_dwell or debounce is used)")
        enforced = float(getattr(supervisor, "min_dwell", 0.0) or 0.0)
        if enforced > 0:
            min_dwell, source = enforced, "supervisor.min_dwell"
        else:
            min_dwell, source = float(supervisor.debounce), "supervisor.debounce"
    check_positive(min_dwell, "min_dwell")
    a = mode_stability(system)
    b = common_lyapunov(system, solver=solver, max_states=lmi_max_states)
    c = dwell_time_bound(system, common_P=b.data.get("P") if b.verdict == PROVEN else None,
                         use_lmi=dwell_lmi)
    d = falsify_switching(system, min_dwell, max_length=max_length)
    checks = {"a": a, "b": b, "c": c, "d": d}
    tau = c.details.get("tau_seconds")
    if UNSTABLE in (a.verdict, d.verdict):
        verdict = UNSTABLE
        msg = (a.message if a.verdict == UNSTABLE else d.message)
    elif b.verdict == PROVEN:
        verdict = PROVEN
        msg = "common quadratic Lyapunov function: stable under arbitrary switching"
    elif tau is not None and min_dwell >= tau:
        verdict = PROVEN
        msg = (f"configured minimum dwell {min_dwell * 1e3:.4g} ms >= guaranteed bound "
               f"{tau * 1e3:.4g} ms")
    else:
        verdict = NOT_PROVEN
        msg = (f"configured minimum dwell {min_dwell * 1e3:.4g} ms < guaranteed bound "
               f"{tau * 1e3:.4g} ms; no CQLF ({b.verdict}); falsification found no "
               "unstable sequence")
    if source == "supervisor.debounce" and verdict != UNSTABLE and b.verdict != PROVEN:
        msg += (" (dwell taken from the supervisor's debounce, which does not enforce a "
                "minimum time between switches: set Supervisor(min_dwell=...))")
    return SwitchingReport(system, float(min_dwell), checks, verdict, msg, source)
