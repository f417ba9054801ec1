"""Parity-relation residual generators and the observer library (Chapter II, eq. 2-6..2-8).

The plant is written in transfer-function form (Gertler, 1998)

.. math::

    y = M(q)\\,u + S(q)\\,p                                                    (2-6)

    r = W(q)\\,[\\,y - M(q)\\,u\\,]                                            (2-7)

    W(q)\\,S(q) = Z(q)                                                        (2-8)

with ``u`` the known inputs, ``p`` the additive actuator faults, ``S`` the
fault-to-output transfer and ``Z`` a diagonal "slow" first-order response, so that
residual ``r_i`` responds to fault ``p_i`` only, as ``Z_i(q) p_i``.

Realisation
-----------
``W = Z S^{-1}`` is built in state space, never by polynomial algebra. For each column
``s_i`` of the (square) fault transfer with relative degree ``rho_i`` (0 when
``D s_i != 0``, else the first ``k`` with ``C A^(k-1) b_i != 0``), let
``p_i(s) = ((s + a_i) / a_i)^rho_i`` (``Z_i = 1 / p_i`` when the order of ``Z_i`` equals
``rho_i``; a higher order is put in series). Then

.. math::

    s_i(s)\\,p_i(s) = C (sI - A)^{-1} p_i(A)\\, b_i + c_{\\rho_i} C A^{\\rho_i - 1} b_i

so ``S diag(p)`` is the biproper system ``(A, [p_i(A) b_i], C, Dt)`` with the decoupling
matrix ``Dt = [c_rho C A^(rho-1) b_i]``. When ``Dt`` is invertible its inverse is
``(A - Bt Dt^-1 C, Bt Dt^-1, -Dt^-1 C, Dt^-1)``: a proper ``W`` whose poles are exactly
the invariant zeros of ``S`` and the poles ``-a_i`` of ``Z``. Discrete time is the same
algebra in the shift ``z`` with ``Z_i = ((1 - rho_i) / (z - rho_i))``, ``rho_i = e^{-T/tau_i}``.

Hence the "instability factor associated with the inversion" (Chapter IV): a
non-minimum-phase zero of ``S`` becomes an unstable pole of ``W``; such designs raise
:class:`~ftavc.exceptions.DesignError` naming the zeros.

Zeros at ``s = 0`` (strain-rate sensing)
----------------------------------------
With strain-rate (current) sensors ``S(s) = s H(s)``: the triple ``(A, [b_1 b_2], C)``
has an invariant zero at ``s = 0`` (``z = 1``) per fault -- a static actuator load is
invisible to a velocity sensor. ``Z S^{-1}`` then contains one integrator per residual.
It cancels exactly in the noise-free error path but integrates noise and model error
(a random walk): the generator is only *marginally* stable. ``dc_zeros`` decides:

* ``"washout"`` (default): the target is shaped, ``Z'(s) = Z(s) s / (s + eps)``
  (discrete ``(z - 1) / (z - e^{-eps T})``), ``eps = 1 / washout_time_constant``. The
  integrators become leaky, ``W' S = Z'`` holds exactly and the generator is stable.
  A step fault gives the first-order rise of ``Z`` followed by a slow decay (time
  constant ``washout_time_constant``, default 20 ``tau``): detection is on the rise, a
  supervisor must latch (see ``docs/parity.md``).
* ``"marginal"``: keep ``W = Z S^{-1}`` with its integrators; the residual tracks a
  step fault with ``Z`` exactly, ``is_stable`` is False, ``is_marginal`` True and the
  poles are listed in ``marginal_poles`` (like the Beard-Jones fixed eigenvalues).
* ``"error"``: raise :class:`DesignError`.

Closed loop and the observer library
------------------------------------
The dissertation designs "fault observers based on the closed loop system for each of
the fault case scenarios". With ``controller`` (a StateSpace from all sensors to all
actuator commands, :mod:`ftavc.controllers` convention), ``M`` is the closed-loop map
from the known exogenous inputs (the disturbance ``d``) to ``y`` and ``S`` the
closed-loop map from the additive actuator faults to ``y``. Static output feedback
leaves the invariant zeros unchanged (row operations on the Rosenbrock matrix), so the
closed-loop design inherits the zeros at ``s = 0``. :class:`ObserverLibrary` holds one
such generator per :class:`~ftavc.modes.FaultMode`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.linalg as sla

from .._validation import as_vector, check_positive, check_statespace, is_discrete
from ..exceptions import DesignError, ModelError
from ..lti import classify, sample_time, stability, zoh
from ..lti.interconnect import closed_loop as lti_closed_loop
from ..lti.interconnect import label_indices, ss_matrices
from ..models.signals import input_indices, output_indices
from ..modes import FaultMode, mode_from_name
from ._linalg import balance_scaling, gap_rank, invariant_zeros, is_negligible

__all__ = [
    "ObserverLibrary",
    "ParityGenerator",
    "ParitySpaceGenerator",
    "closed_loop",
    "design_parity",
    "design_parity_space",
    "fault_loop",
]

DC_ZERO_POLICIES = ("washout", "marginal", "error")


# --------------------------------------------------------------------------- results
@dataclass
class ParityGenerator:
    """A parity-relation residual generator ``r = W(q) [y - M(q) u]`` (eq. 2-7).

    Attributes
    ----------
    monitor : control.StateSpace
        Inputs: the known plant inputs it uses (``u1..um`` commanded actuator signals in
        the open-loop form, ``d`` when known), then ``y1..ym``; outputs ``f1..fk``: the
        residual of each monitored fault in fault units (``r_i -> Z_i(0) p_i``).
    generator : control.StateSpace
        ``W(q)``: primary residual ``e = y - M u`` -> ``r`` (inputs ``e1..em``).
    model : control.StateSpace
        ``M(q)``: known inputs -> predicted ``y``.
    fault_transfer : control.StateSpace
        ``S(q)``: monitored faults ``p1..pk`` -> ``y``.
    decoupled_transfer : control.StateSpace or None
        Transfer of the decoupled (unmonitored / unknown) inputs to ``y``.
    target : control.StateSpace
        The diagonal response achieved, ``W S = Z`` (with the washout factor when used).
    faults : tuple of int
        Monitored actuators (0-based among ``u``).
    fault_names : list of str
        ``"u1"``, ``"u2"``, ... one per monitor output.
    decoupled : list of str
        Input labels whose additive signals the residuals are decoupled from.
    time_constant : ndarray
        ``tau_i`` of ``Z_i = 1 / (tau_i s + 1)``.
    washout_time_constant : float or None
    zeros : ndarray
        Invariant zeros of the (square) fault transfer ``[S, S_decoupled]``.
    marginal_poles : ndarray
        Generator poles on the stability boundary (non-empty only for ``"marginal"``).
    mode : FaultMode or None
        Fault mode of the closed loop it was designed on.
    info : dict
        Diagnostics: ``relative_degree``, ``decoupling_matrix_cond``, ``property_error``
        (max relative ``|W S - Z|`` on a frequency grid), ``decoupling_error``,
        ``boundary_zeros``, ``dc_zeros`` policy, ``closed_loop``, ``projection``.
    """

    monitor: control.StateSpace
    generator: control.StateSpace
    model: control.StateSpace
    fault_transfer: control.StateSpace
    decoupled_transfer: control.StateSpace | None
    target: control.StateSpace
    faults: tuple[int, ...]
    fault_names: list[str]
    decoupled: list[str]
    time_constant: np.ndarray
    washout_time_constant: float | None
    zeros: np.ndarray
    marginal_poles: np.ndarray
    mode: FaultMode | None = None
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def dt(self) -> float | None:
        return None if not is_discrete(self.monitor) else float(self.monitor.dt)

    @property
    def poles(self) -> np.ndarray:
        return np.asarray(self.monitor.poles())

    @property
    def is_marginal(self) -> bool:
        """True when poles sit on the stability boundary (``dc_zeros="marginal"``)."""
        return self.marginal_poles.size > 0

    @property
    def is_stable(self) -> bool:
        """Asymptotic stability of the monitor (boundary poles count as not stable)."""
        return bool(stability(None, self.dt, eigenvalues=self.poles)["stable"])

    def summary(self) -> dict[str, Any]:
        """Plain-data description (JSON friendly)."""
        return {
            "faults": self.fault_names,
            "decoupled": self.decoupled,
            "mode": None if self.mode is None else self.mode.name,
            "dt": self.dt,
            "time_constant": self.time_constant.tolist(),
            "washout_time_constant": self.washout_time_constant,
            "order": self.info.get("order"),
            "relative_degree": self.info.get("relative_degree"),
            "zeros": [[float(z.real), float(z.imag)] for z in self.zeros],
            "marginal_poles": len(self.marginal_poles),
            "stable": self.is_stable,
            "monitor_states": self.monitor.nstates,
            "monitor_inputs": list(self.monitor.input_labels),
            "monitor_outputs": list(self.monitor.output_labels),
            "property_error": self.info.get("property_error"),
            "decoupling_error": self.info.get("decoupling_error"),
            "closed_loop": self.info.get("closed_loop"),
        }

    def __repr__(self) -> str:
        kind = "closed-loop" if self.info.get("closed_loop") else "open-loop"
        state = "stable" if self.is_stable else ("marginal" if self.is_marginal else "UNSTABLE")
        return (f"ParityGenerator({kind}, faults={self.fault_names}, decoupled={self.decoupled}, "
                f"tau={self.time_constant.tolist()}, {state}, {self.monitor.nstates} states, "
                f"|WS-Z|={self.info.get('property_error', float('nan')):.1e})")

    def simulate(
        self, t: np.ndarray, signals: Mapping[str, np.ndarray]
    ) -> np.ndarray:
        """Run :attr:`monitor` on recorded signals (dict label -> samples); returns ``(N, k)``.

        Continuous monitors are discretised exactly (ZOH) at the (uniform) step of ``t``.
        """
        t = as_vector(t, "t")
        missing = [lab for lab in self.monitor.input_labels if lab not in signals]
        if missing:
            raise ModelError(f"signals is missing the monitor inputs {missing}")
        U = np.column_stack([as_vector(signals[lab], f"signals[{lab!r}]", t.size)
                             for lab in self.monitor.input_labels])
        return simulate_lti(self.monitor, t, U)


# --------------------------------------------------------------------------- helpers
def simulate_lti(sys: control.StateSpace, t: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Exact ZOH simulation of ``sys`` from rest on the uniform grid ``t``.

    ``U`` is ``(N, nu)`` or a batch ``(R, N, nu)`` of input records (all simulated
    together, one matrix product per step); returns ``(N, ny)`` or ``(R, N, ny)``.
    Continuous systems are discretised exactly at the step of ``t``.
    """
    t = np.asarray(t, float)
    if t.size < 2:
        raise ModelError("t needs at least two samples")
    h = np.diff(t)
    if not np.allclose(h, h[0], rtol=1e-6, atol=0):
        raise ModelError("t must be uniformly spaced")
    dt = float(h[0])
    n, m = sys.nstates, sys.ninputs
    if is_discrete(sys):
        if not np.isclose(float(sys.dt), dt, rtol=1e-9):
            raise ModelError(f"t has step {dt}, the discrete system has dt={sys.dt}")
        Phi, Gam = np.asarray(sys.A, float), np.asarray(sys.B, float)
    else:
        Phi, Gam = zoh(np.asarray(sys.A, float), np.asarray(sys.B, float).reshape(n, m), dt)
    C, D = np.asarray(sys.C, float), np.asarray(sys.D, float)
    U = np.asarray(U, float)
    single = U.ndim <= 2
    U = U.reshape(1, t.size, m) if single else U
    if U.shape[1:] != (t.size, m):
        raise ModelError(f"U must be (N, {m}) or (R, N, {m}) with N = {t.size}, got {U.shape}")
    R = U.shape[0]
    Y = U @ D.T
    if n:
        GU = U @ Gam.T
        PhiT, CT = Phi.T, C.T
        x = np.zeros((R, n))
        for k in range(t.size):
            Y[:, k] += x @ CT
            x = x @ PhiT + GU[:, k]
    return Y[0] if single else Y


def _ss(A, B, C, D, dt, inputs=None, outputs=None, name=None) -> control.StateSpace:
    A = np.atleast_2d(np.asarray(A, float))
    B = np.asarray(B, float).reshape(A.shape[0], -1) if A.size else np.asarray(B, float)
    kw: dict[str, Any] = {}
    if inputs is not None:
        kw["inputs"] = list(inputs)
    if outputs is not None:
        kw["outputs"] = list(outputs)
    if name is not None:
        kw["name"] = name
    return control.ss(A, B, C, D, 0 if dt is None else dt, **kw)


def closed_loop(plant: control.StateSpace, controller: control.StateSpace) -> control.StateSpace:
    """Closed loop of ``plant`` with ``u = K(q) y + p`` (additive actuator faults ``p``).

    Built by :func:`ftavc.lti.interconnect.closed_loop` (``actuator_faults=True``) and
    relabelled: the commands ``u1..um`` are called ``uc1..ucm`` here.

    Parameters
    ----------
    plant : StateSpace
        Inputs labelled ``d..`` / ``u1..um`` (any order), outputs ``y1..yp``.
    controller : StateSpace
        From all sensors ``y1..yp`` to all actuator commands ``u1..um`` (zero rows for
        removed actuators), the :mod:`ftavc.controllers` convention; a static gain
        ``u = -K y`` is a 0-state system with ``D = -K``.

    Returns
    -------
    StateSpace
        Inputs: the plant's non-actuator inputs (labels kept), then ``p1..pm``; outputs
        ``y1..yp`` followed by the commands ``uc1..ucm``. States: plant, then controller.
    """
    iu = _check_loop(plant, controller)
    cl = lti_closed_loop(plant, _all_to_all(controller, plant, iu), actuator_faults=True)
    outputs = list(plant.output_labels) + [f"uc{j + 1}" for j in range(len(iu))]
    return _ss(cl.A, cl.B, cl.C, cl.D, sample_time(plant), list(cl.input_labels), outputs,
               name="closed_loop")


def _check_loop(plant: control.StateSpace, controller: control.StateSpace) -> list[int]:
    """Named errors for a plant / controller pair that :func:`closed_loop` cannot wire."""
    check_statespace(plant, "plant")
    iu = input_indices(plant, "u")
    iy = output_indices(plant, "y")
    if not iu:
        raise ModelError("plant has no actuator inputs labelled 'u1..um'")
    if len(iy) != plant.noutputs:
        raise ModelError("plant outputs must all be sensors labelled 'y1..yp'")
    K = controller
    if not isinstance(K, control.StateSpace):
        raise ModelError(f"controller must be a python-control StateSpace, got {type(K).__name__}")
    if K.ninputs != plant.noutputs or K.noutputs != len(iu):
        raise ModelError(
            f"controller must map all {plant.noutputs} sensors to all {len(iu)} actuators, "
            f"got {K.ninputs} inputs and {K.noutputs} outputs"
        )
    if is_discrete(plant) != is_discrete(K) or (
        is_discrete(plant) and not np.isclose(float(plant.dt), float(K.dt))
    ):
        raise ModelError(
            f"plant (dt={plant.dt}) and controller (dt={K.dt}) must share the time base"
        )
    return iu


def _all_to_all(K: control.StateSpace, plant: control.StateSpace,
                iu: list[int]) -> control.StateSpace:
    """``K`` with its inputs labelled by the plant's sensors and outputs by its actuators, in
    order (the all-sensors-to-all-actuators convention, whatever ``K``'s own labels)."""
    Ak, Bk, Ck, Dk = ss_matrices(K)
    return _ss(Ak, Bk, Ck, Dk, sample_time(plant), list(plant.output_labels),
               [plant.input_labels[i] for i in iu])


def _column_relative_degree(A, b, C, d, tol) -> int:
    """0 when ``d != 0``, else the first ``k`` with ``C A^(k-1) b != 0`` (scale-free test)."""
    nb = np.linalg.norm(b)
    if np.linalg.norm(d) > 0 and (nb == 0 or not is_negligible(
            np.linalg.norm(d), np.linalg.norm(C) * nb, tol, "the feed-through d (rel. degree)")):
        return 0
    if nb == 0:
        return -1
    v = b / nb
    cn = max(np.linalg.norm(C), 1e-300)
    for k in range(1, A.shape[0] + 1):
        if not is_negligible(np.linalg.norm(C @ v), cn, 1e-9, "C A^(k-1) b (relative degree)"):
            return k
        v = A @ v
        nv = np.linalg.norm(v)
        if nv == 0:
            return -1
        v = v / nv
    return -1


def _poly_of_matrix(
    A: np.ndarray, roots: Sequence[float], lead: float, b: np.ndarray
) -> np.ndarray:
    """``lead * prod (A - r I) b`` (monic factors scaled by ``lead``)."""
    v = b.copy()
    for r in roots:
        v = A @ v - r * v
    return lead * v


def _first_order(a: float, dt: float | None, order: int) -> control.StateSpace:
    """``(a / (s + a))^order`` or ``((1 - rho) / (z - rho))^order`` as a StateSpace."""
    if dt is None:
        one = control.ss([[-a]], [[a]], [[1.0]], [[0.0]])
    else:
        rho = np.exp(-a * dt)
        one = control.ss([[rho]], [[1 - rho]], [[1.0]], [[0.0]], dt)
    out = control.ss([], [], [], [[1.0]], 0 if dt is None else dt)
    for _ in range(order):
        out = control.series(out, one)
    return out


def _diag(blocks: Sequence[control.StateSpace], dt: float | None) -> control.StateSpace:
    if not blocks:
        return control.ss([], [], [], np.zeros((0, 0)), 0 if dt is None else dt)
    out = blocks[0]
    for b in blocks[1:]:
        out = control.append(out, b)
    return out


def _eval(sys: control.StateSpace, x: complex) -> np.ndarray:
    A, B, C, D = (np.asarray(m, complex) for m in (sys.A, sys.B, sys.C, sys.D))
    if A.size == 0:
        return D.reshape(sys.noutputs, sys.ninputs)
    return C @ np.linalg.solve(x * np.eye(A.shape[0]) - A, B) + D


# --------------------------------------------------------------------------- design
def design_parity(
    sys: control.StateSpace,
    faults: Sequence[int] | None = None,
    *,
    time_constant: float | Sequence[float] = 0.05,
    controller: control.StateSpace | None = None,
    known_inputs: Sequence[str] | None = None,
    decouple: Sequence[str] | str | None = "auto",
    dc_zeros: str = "washout",
    washout_time_constant: float | None = None,
    order: int | Sequence[int] | None = None,
    boundary_tol: float | None = None,
    mode: FaultMode | None = None,
) -> ParityGenerator:
    """Design the parity residual generator ``W = Z S^{-1}`` (eq. 2-7, 2-8).

    Parameters
    ----------
    sys : StateSpace
        Plant, continuous or discrete, inputs labelled ``d``/``d1..`` and ``u1..um``,
        outputs ``y1..yp`` (:mod:`ftavc.models` convention).
    faults : sequence of int, optional
        Monitored actuators (0-based among ``u``); all actuators by default.
    time_constant : float or sequence
        ``tau_i`` of the first-order target ``Z_i = 1 / (tau_i s + 1)`` (seconds);
        "slow" relative to the plant. Discrete: ``Z_i = (1 - rho)/(z - rho)``,
        ``rho = exp(-T / tau_i)``.
    controller : StateSpace, optional
        Design on the closed loop ``u = K(q) y + p`` (observer-library form). Then
        ``M`` is the closed-loop map known-disturbance -> ``y`` and the monitor does not
        use the actuator commands.
    known_inputs : sequence of str, optional
        Plant input labels the filter knows. Default: every ``d`` input and (open-loop
        form) every ``u`` input. Unknown disturbances are decoupled.
    decouple : "auto", sequence of str or None
        Extra input labels whose additive signals the residuals must ignore. ``"auto"``
        adds the unmonitored actuators (then nothing else) until ``S`` is square;
        unknown disturbances are always decoupled.
    dc_zeros : {"washout", "marginal", "error"}
        What to do with invariant zeros at ``s = 0`` / ``z = 1`` (strain-rate sensing).
    washout_time_constant : float, optional
        Leak of the integrators for ``"washout"`` (default ``20 * max(tau)``).
    order : int or sequence, optional
        Order of each ``Z_i`` (default: its column's relative degree, at least 1).
    boundary_tol : float, optional
        Zeros with ``|Re s| <= tol`` (``||z| - 1| <= tol``) count as on the boundary.
        Default ``1e-7 * max(1, spectral radius of A)`` (``1e-7`` discrete).
    mode : FaultMode, optional
        Recorded on the result (set by :class:`ObserverLibrary`).

    Returns
    -------
    ParityGenerator

    Raises
    ------
    DesignError
        ``S`` is wide (more faults + decoupled inputs than sensors), rank deficient
        (singular decoupling matrix), has zeros with ``Re s > 0`` (non-minimum phase:
        unstable inversion), boundary zeros other than ``s = 0``, or boundary zeros with
        ``dc_zeros="error"``; or the closed loop is unstable.
    ModelError
        Malformed arguments.

    Examples
    --------
    >>> from ftavc.models import preset
    >>> g = design_parity(preset("m1", n_modes=3).statespace(), [0, 1])
    >>> g.monitor.input_labels, g.monitor.output_labels, g.decoupled
    (['u1', 'u2', 'u3', 'd', 'y1', 'y2', 'y3'], ['f1', 'f2'], ['u3'])
    >>> g.is_stable, g.zeros.size, bool(g.info["property_error"] < 1e-8)
    (True, 3, True)
    """
    check_statespace(sys)
    if dc_zeros not in DC_ZERO_POLICIES:
        raise ModelError(f"dc_zeros must be one of {DC_ZERO_POLICIES}, got {dc_zeros!r}")
    dt = sample_time(sys)
    u_labels, faults_t, tau = _check_faults(sys, faults, time_constant)
    base, labels = _design_model(sys, controller, mode, u_labels, faults_t, dt)
    known = _known_inputs(sys, base, labels, known_inputs, controller is not None)
    dec = _decoupled_inputs(sys, base, labels, known, decouple, u_labels, faults_t)
    k, q, ny = len(faults_t), len(faults_t) + len(dec), sys.noutputs
    fault_names = [u_labels[f] for f in faults_t]
    dec_names = [u_labels[int(lab[1:]) - 1] if lab.startswith("p") and lab[1:].isdigit()
                 and controller is not None else lab for lab in dec]
    names = fault_names + dec_names
    if q > ny:
        raise DesignError(
            f"S(q) is non-square ({ny} sensors x {q} columns: faults {fault_names}"
            + (f" + decoupled {dec_names}" if dec else "")
            + "): W S = Z needs a left inverse, which does not exist with more columns than "
            "sensors"
        )
    in_labels = list(base.input_labels)
    A, Bb, C, Db = (np.asarray(x, float) for x in (base.A, base.B, base.C, base.D))
    cols = [in_labels.index(lab) for lab in labels["fault"] + dec]
    Bs, Ds = Bb[:, cols], Db[:, cols]
    kidx = [in_labels.index(lab) for lab in known]
    model = _ss(A, Bb[:, kidx], C, Db[:, kidx], dt, known, list(sys.output_labels), "M")
    rho, ords = _orders(A, Bs, C, Ds, order, k, names)
    # decoupled columns get a target too (its rows are dropped); use the fastest tau
    a_all = np.concatenate([1.0 / tau, np.full(q - k, 1.0 / tau.min())])
    inv = _invert(A, Bs, C, Ds, rho, a_all, dt, names)
    zeros = _classify_zeros(A, Bs, C, Ds, inv, dt, boundary_tol, dc_zeros, names)
    W = _ss(inv["Aw"], inv["Bw"], inv["Cw"], inv["Dw"], dt)
    # series extra filters for Z orders above the relative degree
    extra = [_first_order(a_all[j], dt, int(ords[j] - rho[j])) for j in range(q)]
    Wk = control.series(W, _diag(extra, dt))[list(range(k)), :]
    tw = None
    marginal = np.zeros(0, complex)
    if zeros["dc"].size and dc_zeros == "washout":
        tw = 20.0 * float(tau.max()) if washout_time_constant is None else float(
            washout_time_constant)
        check_positive(tw, "washout_time_constant")
    elif zeros["dc"].size:
        marginal = np.sort_complex(np.asarray(zeros["dc"], complex))
    target = _target(tau, ords, k, tw, dt)
    S = _ss(A, Bs[:, :k], C, Ds[:, :k], dt, [f"p{f + 1}" for f in faults_t],
            list(sys.output_labels), "S")
    Sdec = _ss(A, Bs[:, k:], C, Ds[:, k:], dt, dec_names, list(sys.output_labels), "S_dec") \
        if q > k else None
    Wk, prop = _verified_generator(Wk, S, Sdec, target, dt, tw, zeros["boundary_tol"])
    Wk = _ss(Wk.A, Wk.B, Wk.C, Wk.D, dt, [f"e{i + 1}" for i in range(ny)],
             [f"f{f + 1}" for f in faults_t], "W")
    monitor = _assemble_monitor(model, Wk, dt, known, list(sys.output_labels), faults_t)
    sv = inv["sv"]
    info: dict[str, Any] = {
        "relative_degree": rho,
        "order": [int(o) for o in ords[:k]],
        "decoupling_matrix_cond": float(sv[0] / sv[-1]),
        "boundary_zeros": np.sort_complex(np.asarray(zeros["boundary"], complex)),
        "boundary_tol": float(zeros["boundary_tol"]),
        "dc_zeros": dc_zeros,
        "closed_loop": controller is not None,
        "projection": inv["projection"],
        "known_inputs": known,
    }
    info.update(prop)
    return ParityGenerator(
        monitor=monitor, generator=Wk, model=model, fault_transfer=S,
        decoupled_transfer=Sdec, target=target, faults=faults_t, fault_names=fault_names,
        decoupled=dec_names, time_constant=tau.copy(), washout_time_constant=tw,
        zeros=np.sort_complex(np.asarray(zeros["zeros"], complex)), marginal_poles=marginal,
        mode=mode, info=info,
    )


# ---- the named steps of design_parity
def _check_faults(sys: control.StateSpace, faults: Sequence[int] | None,
                  time_constant: float | Sequence[float]
                  ) -> tuple[list[str], tuple[int, ...], np.ndarray]:
    """Step 1 (arguments): actuator labels, the monitored actuators, one ``tau`` per fault."""
    iu = input_indices(sys, "u")
    if not iu:
        raise ModelError("sys has no actuator inputs labelled 'u1..um'")
    if len(output_indices(sys, "y")) != sys.noutputs:
        raise ModelError("all outputs of sys must be sensors labelled 'y1..yp'")
    n_act = len(iu)
    u_labels = [sys.input_labels[i] for i in iu]
    faults_t = tuple(range(n_act)) if faults is None else tuple(int(f) for f in faults)
    if not faults_t:
        raise ModelError("faults is empty: nothing to monitor")
    if len(set(faults_t)) != len(faults_t) or any(f < 0 or f >= n_act for f in faults_t):
        raise ModelError(f"faults must be distinct actuator indices in 0..{n_act - 1}, "
                         f"got {list(faults_t)}")
    k = len(faults_t)
    tau = np.broadcast_to(as_vector(time_constant, "time_constant"), (k,)).astype(float) \
        if np.ndim(time_constant) == 0 else as_vector(time_constant, "time_constant", k)
    check_positive(tau, "time_constant")
    return u_labels, faults_t, tau


def _design_model(sys, controller, mode, u_labels, faults_t, dt):
    """Step 2: the model the generator inverts, the plant (open loop) or the closed loop
    ``u = K y + p`` (eq. 2-6 with ``S`` from the faults ``p``), which must be stable.

    Returns the model (sensor outputs only) and the label sets ``fault`` (its fault
    inputs), ``default_known`` and ``actuator`` (plant actuator label -> model input)."""
    iu = input_indices(sys, "u")
    other = [lab for i, lab in enumerate(sys.input_labels) if i not in iu]
    dist = [other[i] for i in label_indices(other, "d")]
    if controller is None:
        return sys, {"fault": [u_labels[f] for f in faults_t], "default_known": u_labels + dist,
                     "actuator": dict(zip(u_labels, u_labels))}
    base = closed_loop(sys, controller)
    ecl = np.linalg.eigvals(np.asarray(base.A)) if base.nstates else np.zeros(0)
    unstable = ecl[[lab != "stable" for lab in classify(ecl, dt is not None, 0.0)]]
    if unstable.size:
        raise DesignError(
            f"the closed loop (mode {mode.name if mode else '?'}) is not asymptotically "
            f"stable: poles {np.round(unstable, 6).tolist()}"
        )
    labels = {"fault": [f"p{f + 1}" for f in faults_t], "default_known": dist,
              "actuator": {u: f"p{j + 1}" for j, u in enumerate(u_labels)}}
    return base[list(range(sys.noutputs)), :], labels  # keep the sensors only


def _known_inputs(sys, base, labels, known_inputs, closed: bool) -> list[str]:
    """Step 3a: the inputs the monitor reads, in the monitor's order (u's, then the others;
    docs/CONVENTIONS.md)."""
    in_labels = list(base.input_labels)
    u_labels = list(labels["actuator"])
    if known_inputs is None:
        known = labels["default_known"]
    else:
        known = [str(lab) for lab in known_inputs]
        bad = [lab for lab in known if lab not in sys.input_labels]
        if bad:
            raise ModelError(f"known_inputs {bad} are not inputs of sys {sys.input_labels}")
        if closed:
            known = [lab for lab in known if lab in in_labels]
    return [lab for lab in in_labels if lab in known and lab in u_labels] + [
        lab for lab in in_labels if lab in known and lab not in u_labels]


def _decoupled_inputs(sys, base, labels, known, decouple, u_labels, faults_t) -> list[str]:
    """Step 3b: the inputs the residuals are decoupled from (unknown exogenous inputs, then
    unmonitored actuators while ``S`` is not square, or the user's list)."""
    in_labels = list(base.input_labels)
    act = labels["actuator"]
    # sensor-noise inputs ('n1..', add_noise_inputs) are neither known nor decoupled
    noise_labels = {sys.input_labels[i] for i in input_indices(sys, "n")}
    dec = [lab for lab in in_labels if lab not in known and lab not in noise_labels
           and lab not in act.values()]
    if decouple is None:
        return dec
    if isinstance(decouple, str):
        if decouple != "auto":
            raise ModelError(f"decouple must be 'auto', None or a list of labels, got {decouple!r}")
        unmonitored = [act[u_labels[j]] for j in range(len(u_labels)) if j not in faults_t]
        for lab in unmonitored:
            if len(faults_t) + len(dec) >= sys.noutputs:
                break
            dec.append(lab)
        return dec
    for lab in decouple:
        lab2 = act.get(str(lab), str(lab))
        if lab2 not in in_labels:
            raise ModelError(f"decouple label {lab!r} is not an input of the design model")
        if lab2 in labels["fault"]:
            raise ModelError(f"decouple label {lab!r} is a monitored fault")
        if lab2 not in dec:
            dec.append(lab2)
    return dec


def _orders(A, Bs, C, Ds, order, k: int, names: list[str]) -> tuple[list[int], np.ndarray]:
    """Step 4: relative degree ``rho_i`` of each column of ``S`` (in exactly balanced
    coordinates) and the order of each target ``Z_i`` (at least ``rho_i``)."""
    bal = balance_scaling(A)  # structure tests in balanced coordinates (exact similarity)
    Ab, Bb_s, Cb_s = A * (1 / bal)[:, None] * bal[None, :], Bs / bal[:, None], C * bal[None, :]
    rho = []
    for j in range(Bs.shape[1]):
        r = _column_relative_degree(Ab, Bb_s[:, j], Cb_s, Ds[:, j], 1e-12)
        if r < 0:
            raise DesignError(f"S(q) column of {names[j]!r} is identically zero: the input "
                              "does not reach the sensors (undetectable)")
        rho.append(r)
    rho_a = np.array(rho)
    if order is None:
        return rho, np.maximum(rho_a, 1)
    ords = np.broadcast_to(np.asarray(order, int), (k,)) if np.ndim(order) == 0 else \
        np.asarray(order, int)
    if ords.size != k:
        raise ModelError(f"order must have {k} entries (one per fault), got {ords.size}")
    if np.any(ords < rho_a[:k]):
        bad = [names[j] for j in range(k) if ords[j] < rho_a[j]]
        raise DesignError(
            f"order {ords.tolist()} below the relative degree {rho_a[:k].tolist()} of "
            f"S for {bad}: W = Z S^-1 would be improper"
        )
    return rho, np.concatenate([ords, np.maximum(rho_a[k:], 1)])


def _invert(A, Bs, C, Ds, rho, a_all, dt, names) -> dict[str, Any]:
    """Step 5: ``W = (S diag(p))^-1`` in state space (module docstring): ``Bt = [p_i(A) b_i]``,
    the decoupling matrix ``Dt``, its inverse (after projecting a tall ``S``)."""
    q, ny = Bs.shape[1], C.shape[0]
    roots, leads = [], []
    for j in range(q):
        if dt is None:
            roots.append([-a_all[j]] * rho[j])
            leads.append(a_all[j] ** (-rho[j]))
        else:
            rz = np.exp(-a_all[j] * dt)
            roots.append([rz] * rho[j])
            leads.append((1 - rz) ** (-rho[j]))
    Bt = np.column_stack([_poly_of_matrix(A, roots[j], leads[j], Bs[:, j]) for j in range(q)])
    # conditioning of the inversion: p_i(A) b_i amplifies by ~ (|A| tau)^rho_i
    bal = balance_scaling(A)
    Ab, Bb_s = A * (1 / bal)[:, None] * bal[None, :], Bs / bal[:, None]
    amp = max(float(np.linalg.norm(_poly_of_matrix(Ab, roots[j], leads[j], Bb_s[:, j]))
                    / max(np.linalg.norm(Bb_s[:, j]), 1e-300)) for j in range(q))
    if amp > 1e8:
        raise DesignError(
            f"inverting S(q) is numerically ill-conditioned: relative degrees {rho} give an "
            f"amplification p_i(A) b_i of {amp:.2g} (> 1e8) and its zeros cannot be trusted. "
            "For a filter common to all sensors (anti-aliasing F(s) I) design on the "
            "unfiltered model: W(q) then gives r = F(q) Z(q) p on the filtered error"
        )
    Dt = np.column_stack([Ds[:, j] if rho[j] == 0 else
                          leads[j] * C @ np.linalg.matrix_power(A, rho[j] - 1) @ Bs[:, j]
                          for j in range(q)])
    projection = None
    Cp, Dtp = C, Dt
    if q < ny:
        # tall: project the sensors on q combinations that make the decoupling matrix I
        projection = np.linalg.pinv(Dt)
        Cp, Dtp = projection @ C, projection @ Dt
    sv = np.linalg.svd(Dtp, compute_uv=False)
    if gap_rank(sv, 1e-10, "the decoupling matrix of S(q)") < sv.size:
        raise DesignError(
            f"S(q) is rank deficient at high frequency: the decoupling matrix "
            f"[c C A^(rho-1) b_i] of {names} (relative degrees {rho}) has "
            f"rank {int(np.sum(sv > 1e-10 * sv[0]))} < {q}; no proper W with diagonal Z exists"
        )
    Dti = np.linalg.inv(Dtp)
    Bw, Dw = Bt @ Dti, Dti.copy()
    if projection is not None:
        Bw, Dw = Bw @ projection, Dw @ projection
    return {"Aw": A - Bt @ Dti @ Cp, "Bw": Bw, "Cw": -Dti @ Cp, "Dw": Dw, "Cp": Cp,
            "projection": projection, "sv": sv}


def _classify_zeros(A, Bs, C, Ds, inv, dt, boundary_tol, dc_zeros, names) -> dict[str, Any]:
    """Step 6: invariant zeros of ``S`` (the poles of ``W`` besides the target's): refuse
    non-minimum-phase and non-DC boundary zeros, find the DC zeros (``s = 0`` / ``z = 1``)."""
    q, ny = Bs.shape[1], C.shape[0]
    projection = inv["projection"]
    zer = invariant_zeros(A, Bs, C, Ds) if q == ny else invariant_zeros(
        A, Bs, inv["Cp"], projection @ Ds)
    Aw = inv["Aw"]
    wpoles = np.linalg.eigvals(Aw) if Aw.size else np.zeros(0, complex)
    if boundary_tol is None:
        rad = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 1.0
        boundary_tol = 1e-7 * max(1.0, rad) if dt is None else 1e-7
    if dt is None:
        unstable = wpoles[wpoles.real > boundary_tol]
        boundary = wpoles[np.abs(wpoles.real) <= boundary_tol]
        dc = boundary[np.abs(boundary) <= boundary_tol]
    else:
        mag = np.abs(wpoles)
        unstable = wpoles[mag > 1 + boundary_tol]
        boundary = wpoles[np.abs(mag - 1) <= boundary_tol]
        dc = boundary[np.abs(boundary - 1) <= boundary_tol]
    var = "s" if dt is None else "z"
    if unstable.size:
        what = "tall S projected on its decoupling directions, " if projection is not None else ""
        raise DesignError(
            f"S(q) of {names} has non-minimum-phase zeros at {var} = "
            f"{_fmt(unstable)} ({what}the instability factor of the inversion): W = Z S^-1 "
            "would be unstable"
        )
    if boundary.size > dc.size:
        others = np.array([b for b in boundary if not np.any(np.isclose(b, dc))])
        raise DesignError(
            f"S(q) has zeros on the stability boundary at {var} = {_fmt(others)}: W = Z S^-1 "
            "would have undamped poles there"
        )
    if dc.size and dc_zeros == "error":
        raise DesignError(
            f"S(q) has {dc.size} invariant zero(s) at {var} = {'0' if dt is None else '1'} "
            "(strain-rate sensing: a static fault is invisible); W = Z S^-1 would integrate. "
            "Use dc_zeros='washout' or 'marginal'"
        )
    return {"zeros": zer, "boundary": boundary, "dc": dc, "boundary_tol": boundary_tol}


def _target(tau, ords, k: int, tw: float | None, dt) -> control.StateSpace:
    """Step 7a: the diagonal target ``Z`` (eq. 2-8), with the washout factor when used."""
    zt = [_first_order(1.0 / tau[j], dt, int(ords[j])) for j in range(k)]
    if tw is not None:
        hp = _highpass(1.0 / tw, dt)
        zt = [control.series(z, hp) for z in zt]
    return _diag(zt, dt)


def _verified_generator(Wk, S, Sdec, target, dt, tw, boundary_tol):
    """Step 7b: the generator (washed out when ``tw`` is set) and the check of its defining
    property ``W S = Z`` (eq. 2-8) and of the decoupling ``W S_dec = 0``."""
    if tw is None:
        return Wk, _check_property(Wk, S, Sdec, target, dt)
    # two realisations, equal in exact arithmetic (with / without an exact power-of-two
    # balancing of A_W): keep the one that satisfies W S = Z' better
    best = None
    for balance in (False, True):
        cand = _washout(Wk, dt, 1.0 / tw, boundary_tol, balance)
        chk = _check_property(cand, S, Sdec, target, dt)
        score = chk["property_error"] + chk["decoupling_error"]
        if best is None or score < best[0]:
            best = (score, cand, chk)
    assert best is not None
    return best[1], best[2]


def _fmt(z: np.ndarray) -> str:
    return "[" + ", ".join(f"{complex(v).real:.6g}{complex(v).imag:+.6g}j" if abs(
        complex(v).imag) > 0 else f"{complex(v).real:.6g}" for v in z) + "]"


def _highpass(eps: float, dt: float | None) -> control.StateSpace:
    """``s / (s + eps)`` or ``(z - 1) / (z - e^{-eps T})``."""
    if dt is None:
        return control.ss([[-eps]], [[1.0]], [[-eps]], [[1.0]])
    r = np.exp(-eps * dt)
    return control.ss([[r]], [[1.0]], [[r - 1.0]], [[1.0]], dt)


def _washout(
    W: control.StateSpace, dt: float | None, eps: float, tol: float, balance: bool = True
) -> control.StateSpace:
    """Exact ``HP(q) W(q)`` with the DC poles of ``W`` cancelled (leaky integrators).

    ``A_W`` is block-diagonalised (ordered real Schur form + Sylvester equation) into the
    DC block ``T11`` (eigenvalues at ``s = 0`` / ``z = 1``) and the rest. With ``T11``
    semisimple, ``W = C1 B1 / s + R(s)`` and ``HP W = C1 B1 / (s + eps) + HP R``.
    """
    A, B, C, D = (np.asarray(m, float) for m in (W.A, W.B, W.C, W.D))
    # exact power-of-two similarity: |A| ~ 1e8 -> ~omega_max
    sc = balance_scaling(A) if balance else np.ones(A.shape[0])
    A, B, C = A * (1 / sc)[:, None] * sc[None, :], B / sc[:, None], C * sc[None, :]
    n = A.shape[0]
    c = 0.0 if dt is None else 1.0
    T, U, sdim = sla.schur(A, output="real", sort=lambda x: abs(x - c) <= tol)
    k0 = int(sdim)
    T11, T12, T22 = T[:k0, :k0], T[:k0, k0:], T[k0:, k0:]
    if np.linalg.norm(T11 - c * np.eye(k0)) > 1e3 * tol * max(1.0, np.sqrt(k0)):
        raise DesignError(
            "the zeros at DC are not semisimple (Jordan block): a first-order washout cannot "
            "cancel them; use dc_zeros='marginal'"
        )
    X = sla.solve_sylvester(T11, -T22, -T12) if k0 and n - k0 else np.zeros((k0, n - k0))
    V = U @ np.block([[np.eye(k0), X], [np.zeros((n - k0, k0)), np.eye(n - k0)]])
    Vi = np.block([[np.eye(k0), -X], [np.zeros((n - k0, k0)), np.eye(n - k0)]]) @ U.T
    Bv, Cv = Vi @ B, C @ V
    B1, B2, C1, C2 = Bv[:k0], Bv[k0:], Cv[:, :k0], Cv[:, k0:]
    if dt is None:
        a1 = -eps * np.eye(k0)
    else:
        a1 = np.exp(-eps * dt) * np.eye(k0)
    lead = control.ss(a1, B1, C1, np.zeros_like(D), 0 if dt is None else dt) if k0 else None
    R = _ss(T22, B2, C2, D, dt)
    m = W.noutputs
    hp = _diag([_highpass(eps, dt)] * m, dt)
    out = control.series(R, hp)
    if lead is not None:
        out = control.parallel(out, lead)
    return out


def _assemble_monitor(model, W, dt, known, ylabels, faults_t) -> control.StateSpace:
    """``r = W [y - M v]`` with inputs ``[v, y]``; states ``[x_M, x_W]``."""
    Am, Bm, Cm, Dm = (np.asarray(m, float) for m in (model.A, model.B, model.C, model.D))
    Aw, Bw, Cw, Dw = (np.asarray(m, float) for m in (W.A, W.B, W.C, W.D))
    nm, nw = Am.shape[0], Aw.shape[0]
    nv, ny = len(known), len(ylabels)
    Bm = Bm.reshape(nm, nv)
    Dm = Dm.reshape(ny, nv)
    A = np.block([[Am, np.zeros((nm, nw))], [-Bw @ Cm, Aw]])
    B = np.block([[Bm, np.zeros((nm, ny))], [-Bw @ Dm, Bw]])
    C = np.hstack([-Dw @ Cm, Cw])
    D = np.hstack([-Dw @ Dm, Dw])
    if nv == 0:
        A, B, C = Aw, Bw, Cw
        D = Dw
    return _ss(A, B, C, D, dt, list(known) + list(ylabels), [f"f{i + 1}" for i in
               range(len(faults_t))], "parity_monitor")


def _check_property(W, S, Sdec, target, dt) -> dict[str, float]:
    """Max relative ``|W S - Z|`` and ``|W S_dec|`` on a log grid (defining property)."""
    if dt is None:
        poles = np.abs(np.asarray(S.poles()))
        wmax = max(10.0, 10 * float(poles.max()) if poles.size else 10.0)
        pts = 1j * np.logspace(-2, np.log10(wmax), 60)
    else:
        pts = np.exp(1j * np.linspace(1e-3, np.pi * 0.999, 60))
    err = 0.0
    dec = 0.0
    for x in pts:
        WS = _eval(W, x) @ _eval(S, x)
        Zx = _eval(target, x)
        ref = max(np.max(np.abs(Zx)), 1e-300)
        err = max(err, float(np.max(np.abs(WS - Zx)) / ref))
        if Sdec is not None:
            dec = max(dec, float(np.max(np.abs(_eval(W, x) @ _eval(Sdec, x))) / ref))
    return {"property_error": err, "decoupling_error": dec}


# --------------------------------------------------------------------------- library
class ObserverLibrary:
    """One parity generator per fault mode, each designed on that mode's closed loop.

    "Fault observers were designed based on the closed loop system for each of the
    fault case scenarios. This set of observers is referred to as the observer library."
    (Chapter II, Fault-Tolerant Control; Figure 2-3). The supervisor selects
    ``library[mode]`` with the same :class:`~ftavc.modes.FaultMode` that selects the
    controller.

    Parameters
    ----------
    plant : StateSpace
        Design model (``d``, ``u1..um`` -> ``y1..yp``).
    controllers : mapping FaultMode -> StateSpace, or a controller library
        Anything with ``items()`` or with ``modes`` and ``__getitem__`` (e.g.
        :class:`ftavc.controllers.ControllerLibrary`). Each controller maps all sensors to
        all actuator commands.
    faults : sequence of int, optional
        Monitored actuators (the same for every mode; default: the union of the failed
        actuators of the modes, or all actuators).
    closed_loop : bool
        ``True`` (default, the dissertation) designs on each mode's closed loop; ``False``
        designs the open-loop generator once and shares it (mode independent).
    **design_kwargs
        Passed to :func:`design_parity` (``time_constant``, ``dc_zeros``, ...).
    """

    def __init__(
        self,
        plant: control.StateSpace,
        controllers: Any,
        faults: Sequence[int] | None = None,
        *,
        closed_loop: bool = True,
        **design_kwargs: Any,
    ) -> None:
        check_statespace(plant, "plant")
        pairs = _controller_items(controllers)
        if not pairs:
            raise ModelError("controllers is empty")
        if faults is None:
            failed = sorted({i for m, _ in pairs for i in m.failed})
            faults = failed or list(range(len(input_indices(plant, "u"))))
        self.plant = plant
        self.faults = tuple(int(f) for f in faults)
        self.closed_loop = bool(closed_loop)
        self._gen: dict[FaultMode, ParityGenerator] = {}
        shared = None
        for m, K in pairs:
            if self.closed_loop:
                try:
                    g = design_parity(plant, self.faults, controller=K, mode=m, **design_kwargs)
                except DesignError as exc:
                    raise DesignError(f"mode {m.name}: {exc}") from exc
            else:
                if shared is None:
                    shared = design_parity(plant, self.faults, **design_kwargs)
                g = shared
            self._gen[m] = g

    @property
    def modes(self) -> list[FaultMode]:
        return list(self._gen)

    @property
    def fault_names(self) -> list[str]:
        return next(iter(self._gen.values())).fault_names

    def __getitem__(self, mode: FaultMode | str | int) -> ParityGenerator:
        m = _as_mode(mode)
        if m not in self._gen:
            raise KeyError(f"no observer for mode {m.name}; library has "
                           f"{[x.name for x in self._gen]}")
        return self._gen[m]

    def __contains__(self, mode: object) -> bool:
        try:
            return _as_mode(mode) in self._gen  # type: ignore[arg-type]
        except (ModelError, TypeError):
            return False

    def __iter__(self):
        return iter(self._gen)

    def __len__(self) -> int:
        return len(self._gen)

    def items(self):
        return self._gen.items()

    def monitor(self, mode: FaultMode | str | int) -> control.StateSpace:
        return self[mode].monitor

    def __repr__(self) -> str:
        kind = "closed-loop" if self.closed_loop else "shared open-loop"
        return (f"ObserverLibrary({kind}, faults={self.fault_names}, "
                f"modes={[m.name for m in self._gen]})")

    def summary(self) -> list[dict[str, Any]]:
        """Per mode: stability, zeros at the boundary, defining-property error."""
        out = []
        for m, g in self._gen.items():
            out.append({
                "mode": m.name, "stable": g.is_stable, "marginal": g.is_marginal,
                "states": g.monitor.nstates, "inputs": list(g.monitor.input_labels),
                "property_error": g.info["property_error"],
                "boundary_zeros": len(g.info["boundary_zeros"]),
            })
        return out


def _as_mode(mode: Any) -> FaultMode:
    if isinstance(mode, FaultMode):
        return mode
    if isinstance(mode, str):
        return mode_from_name(mode)
    if isinstance(mode, int | np.integer):
        from ..modes import mode_from_code

        return mode_from_code(int(mode))
    if isinstance(mode, Iterable):
        return FaultMode(tuple(mode))
    raise ModelError(f"cannot read a fault mode from {mode!r}")


def _controller_items(controllers: Any) -> list[tuple[FaultMode, control.StateSpace]]:
    if isinstance(controllers, Mapping):
        items = list(controllers.items())
    elif hasattr(controllers, "items") and callable(controllers.items):
        items = list(controllers.items())
    elif hasattr(controllers, "modes"):
        modes = controllers.modes() if callable(controllers.modes) else controllers.modes
        items = [(m, controllers[m]) for m in modes]
    else:
        raise ModelError(
            "controllers must be a mapping FaultMode -> StateSpace or a ControllerLibrary"
        )
    out = []
    for m, K in items:
        K = getattr(K, "controller", K)
        K = getattr(K, "statespace", K) if not isinstance(K, control.StateSpace) else K
        if callable(K) and not isinstance(K, control.StateSpace):
            K = K()
        if not isinstance(K, control.StateSpace):
            raise ModelError(f"controller for mode {m} is not a StateSpace ({type(K).__name__})")
        out.append((_as_mode(m), K))
    return out



def fault_loop(
    plant: control.StateSpace,
    controller: control.StateSpace,
    monitor: control.StateSpace,
) -> control.StateSpace:
    """Closed loop + residual generator as one LTI system (for exact simulation).

    ``u = K(q) y + p`` drives ``plant``; ``monitor`` receives the commanded signals
    ``u1..um`` (i.e. ``K y``, without the fault), the disturbance inputs it knows (by
    label) and the sensors plus sensor noise ``y + n`` (the noise reaches the FDI filter
    only, as in Figure 2-10).

    Returns
    -------
    StateSpace
        Inputs ``[plant non-actuator inputs (d...), p1..pm, n1..np]``; outputs
        ``[y1..yp, uc1..ucm, f1..fk]``. Discretise it exactly (ZOH) to simulate.
    """
    iu = _check_loop(plant, controller)
    if not isinstance(monitor, control.StateSpace):
        raise ModelError(f"monitor must be a python-control StateSpace, got "
                         f"{type(monitor).__name__}")
    ny, m = plant.noutputs, len(iu)
    other = [lab for i, lab in enumerate(plant.input_labels) if i not in iu]
    ylab = list(plant.output_labels)
    # sensor noise as a plant augmentation: inputs n reach only the monitor's copy of the
    # sensors, the outputs "_ym.." = y + n (not sensor labels: the controller reads y)
    noisy = [f"_ym{j + 1}" for j in range(ny)]
    A, B, C, D = (np.asarray(x, float) for x in (plant.A, plant.B, plant.C, plant.D))
    n = A.shape[0]
    aug = _ss(A, np.hstack([B, np.zeros((n, ny))]), np.vstack([C, C]),
              np.block([[D, np.zeros((ny, ny))], [D, np.eye(ny)]]), sample_time(plant),
              list(plant.input_labels) + [f"_n{j + 1}" for j in range(ny)], ylab + noisy)
    bad = [lab for lab in monitor.input_labels
           if lab not in ylab and lab not in plant.input_labels]
    if bad:
        raise ModelError(f"monitor input {bad[0]!r} is not a plant signal")
    rename = dict(zip(ylab, noisy))
    mon = _ss(monitor.A, monitor.B, monitor.C, monitor.D, sample_time(plant),
              [rename.get(lab, lab) for lab in monitor.input_labels],
              list(monitor.output_labels))
    cl = lti_closed_loop(aug, _all_to_all(controller, plant, iu), mon, actuator_faults=True)
    no = len(other)
    # columns [other, noise, p] -> [other, p, noise]; rows [y, y + n, u_c, f] -> [y, u_c, f]
    cols = list(range(no)) + list(range(no + ny, no + ny + m)) + list(range(no, no + ny))
    rows = list(range(ny)) + list(range(2 * ny, cl.noutputs))
    Bc, Cc, Dc = (np.asarray(x, float) for x in (cl.B, cl.C, cl.D))
    inputs = other + [f"p{j + 1}" for j in range(m)] + [f"n{j + 1}" for j in range(ny)]
    outputs = ylab + [f"uc{j + 1}" for j in range(m)] + list(monitor.output_labels)
    return _ss(cl.A, Bc[:, cols], Cc[rows], Dc[np.ix_(rows, cols)], sample_time(plant),
               inputs, outputs, "fault_loop")


# --------------------------------------------------------------------------- parity space
@dataclass
class ParitySpaceGenerator:
    """Chow-Willsky parity-space residuals over a window of ``window + 1`` samples.

    ``r_i[k] = v_i (Y_k - T_u U_k)`` with ``Y_k = [y_{k-s}; ..; y_k]``, ``v_i`` in the
    left null space of ``[O, T_others]`` (``O`` the observability matrix of the window,
    ``T_others`` the Toeplitz matrices of the other faults and the decoupled inputs) and
    of maximal sensitivity to fault ``i``.

    Attributes
    ----------
    monitor : control.StateSpace
        FIR system (``window * (n_known + p)`` delay states; inputs as for
        :class:`ParityGenerator`), outputs ``f1..fk``: each residual scaled so that the
        peak of its response to a unit step of its own fault is 1.
    vectors : list of ndarray
        Parity vectors ``v_i`` (length ``p (s + 1)``), unit norm before scaling.
    isolation : ndarray ``(k, k + n_dec)``
        Peak ``|r_i|`` for a unit step on fault ``j`` (then on each decoupled input): the
        explicit isolation property (identity, up to rounding, on the fault block; zero
        on the decoupled block).
    step_response : ndarray ``(k, s + 2)``
        Own-fault step response of each residual from the onset sample; the last entry
        is the steady value (``v T_f 1``: zero when ``S`` has a zero at ``z = 1``).
    null_dimension : list of int
        Dimension of the admissible parity space of each residual.
    """

    monitor: control.StateSpace
    vectors: list[np.ndarray]
    isolation: np.ndarray
    step_response: np.ndarray
    null_dimension: list[int]
    window: int
    faults: tuple[int, ...]
    fault_names: list[str]
    decoupled: list[str]
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def dt(self) -> float:
        return float(self.monitor.dt)


def _toeplitz(C: np.ndarray, Phi: np.ndarray, B: np.ndarray, D: np.ndarray, s: int) -> np.ndarray:
    p, m = C.shape[0], B.shape[1]
    mk = [D] + [C @ np.linalg.matrix_power(Phi, i) @ B for i in range(s)]
    T = np.zeros((p * (s + 1), m * (s + 1)))
    for i in range(s + 1):
        for j in range(i + 1):
            T[i * p:(i + 1) * p, j * m:(j + 1) * m] = mk[i - j]
    return T


def design_parity_space(
    sys: control.StateSpace,
    faults: Sequence[int] | None = None,
    *,
    window: int = 6,
    known_inputs: Sequence[str] | None = None,
    decouple: Sequence[str] | None = None,
    rtol: float = 1e-9,
) -> ParitySpaceGenerator:
    """Discrete parity-space residual generator (Chow & Willsky, 1984), structured for isolation.

    Parameters
    ----------
    sys : StateSpace
        Discrete plant (``discretize``); actuator faults enter through the exact ZOH
        ``Gamma`` columns.
    faults : sequence of int
        Monitored actuators (0-based); all by default.
    window : int
        ``s``: the relation spans ``s + 1`` samples. Residual ``i`` must be blind to the
        state, the other faults and the decoupled inputs, so the admissible space has
        dimension ``p (s + 1) - rank [O, T_others]``; it must be > 0.
    known_inputs : sequence of str
        Default: every ``u`` and ``d`` input. Other non-fault inputs are decoupled.
    decouple : sequence of str
        Extra inputs to decouple (e.g. ``["u3"]``: an unmonitored actuator's fault).

    Raises
    ------
    DesignError
        Continuous model, or a fault that no parity vector of this window isolates
        (``v T_f_i = 0`` on the admissible space; try a longer window).
    """
    check_statespace(sys)
    if not is_discrete(sys):
        raise ModelError("design_parity_space needs a discrete model (use discretize)")
    if int(window) < 1:
        raise ModelError(f"window must be >= 1, got {window}")
    s = int(window)
    dt = float(sys.dt)
    iu = input_indices(sys, "u")
    u_labels = [sys.input_labels[i] for i in iu]
    faults_t = tuple(range(len(iu))) if faults is None else tuple(int(f) for f in faults)
    if not faults_t or any(f < 0 or f >= len(iu) for f in faults_t) or len(set(faults_t)) != len(
            faults_t):
        raise ModelError(f"faults must be distinct actuator indices in 0..{len(iu) - 1}")
    labels = list(sys.input_labels)
    if known_inputs is None:
        dist = {labels[i] for i in label_indices(labels, "d")}
        known = [lab for lab in labels if lab in u_labels or lab in dist]
    else:
        known = [str(x) for x in known_inputs]
        bad = [x for x in known if x not in labels]
        if bad:
            raise ModelError(f"known_inputs {bad} are not inputs of sys")
    known = [lab for lab in labels if lab in known and lab in u_labels] + [
        lab for lab in labels if lab in known and lab not in u_labels]
    fault_lab = [u_labels[f] for f in faults_t]
    dec = [lab for lab in labels if lab not in known and lab not in u_labels]
    for lab in decouple or ():
        if lab not in labels:
            raise ModelError(f"decouple label {lab!r} is not an input of sys")
        if lab in fault_lab:
            raise ModelError(f"decouple label {lab!r} is a monitored fault")
        if lab not in dec:
            dec.append(lab)
    Phi, G, C, D = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
    p = C.shape[0]
    O = np.vstack([C @ np.linalg.matrix_power(Phi, i) for i in range(s + 1)])
    col = {lab: labels.index(lab) for lab in labels}
    Tf = {lab: _toeplitz(C, Phi, G[:, [col[lab]]], D[:, [col[lab]]], s) for lab in
          fault_lab + dec}
    kidx = [col[lab] for lab in known]
    Tu = _toeplitz(C, Phi, G[:, kidx], D[:, kidx], s)
    vecs, dims = [], []
    for lab in fault_lab:
        others = [Tf[x] for x in fault_lab + dec if x != lab]
        N = np.hstack([O] + others)
        cn = np.linalg.norm(N, axis=0)
        N = N[:, cn > 0] / cn[cn > 0]  # column scaling: same left null space, sane ranks
        Uq, sv, _ = np.linalg.svd(N)
        rank = gap_rank(sv, rtol, f"[O, T_others] (window {s})")
        V0 = Uq[:, rank:].T  # rows: orthonormal basis of the left null space
        dims.append(V0.shape[0])
        if V0.shape[0] == 0:
            raise DesignError(
                f"no parity relation of window {s} is blind to the state and to "
                f"{[x for x in fault_lab + dec if x != lab]}: rank [O, T_others] = {rank} = "
                f"{p * (s + 1)} rows; use a longer window"
            )
        Mi = V0 @ Tf[lab]
        u1, s1, _ = np.linalg.svd(Mi)
        if s1.size == 0 or is_negligible(s1[0], max(1.0, np.linalg.norm(Tf[lab])), rtol,
                                         f"the parity response to {lab!r}"):
            raise DesignError(
                f"fault {lab!r} is not isolable with window {s}: every admissible parity "
                "vector is blind to it; use a longer window"
            )
        vecs.append(u1[:, 0] @ V0)

    def step_resp(v: np.ndarray, T: np.ndarray) -> np.ndarray:
        # r after m+1 samples of a unit step (m = 0..s), then the steady value
        out = [float(v @ T @ np.r_[np.zeros(s - m), np.ones(m + 1)]) for m in range(s + 1)]
        return np.array(out)

    k = len(fault_lab)
    scale = []
    steps = np.zeros((k, s + 2))
    for i, lab in enumerate(fault_lab):
        sr = step_resp(vecs[i], Tf[lab])
        j = int(np.argmax(np.abs(sr)))
        scale.append(1.0 / sr[j])
        steps[i, : s + 1] = sr / sr[j]
        steps[i, s + 1] = steps[i, s]  # steady: the full window is inside the fault
    iso = np.zeros((k, k + len(dec)))
    for i in range(k):
        for j, lab in enumerate(fault_lab + dec):
            iso[i, j] = np.max(np.abs(step_resp(vecs[i] * scale[i], Tf[lab])))
    # FIR realisation: state = [w_{k-s}; ..; w_{k-1}], w = [u_known; y]
    q = len(known) + p
    H = np.zeros((k, q * (s + 1)))
    for i in range(k):
        v = vecs[i] * scale[i]
        vu = v @ Tu
        for j in range(s + 1):
            H[i, j * q: j * q + len(known)] = -vu[j * len(known):(j + 1) * len(known)]
            H[i, j * q + len(known):(j + 1) * q] = v[j * p:(j + 1) * p]
    ns = s * q
    A = np.zeros((ns, ns))
    A[: ns - q, q:] = np.eye(ns - q)
    B = np.zeros((ns, q))
    B[ns - q:] = np.eye(q)
    mon = _ss(A, B, H[:, :ns], H[:, ns:], dt, known + list(sys.output_labels),
              [f"f{f + 1}" for f in faults_t], "parity_space_monitor")
    return ParitySpaceGenerator(
        monitor=mon, vectors=vecs, isolation=iso, step_response=steps, null_dimension=dims,
        window=s, faults=faults_t, fault_names=fault_lab, decoupled=dec,
        info={"observability_rank": int(np.linalg.matrix_rank(O)), "known_inputs": known},
    )
