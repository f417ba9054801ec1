"""Constant-gain static output feedback (Levine and Athans, 1970): eq. 2-4/2-5, 3-5/3-6.

The control law ``u = -K y`` (eq. 2-4 / 3-5) minimises the expected cost

.. math::

    E[J] = E \\int_0^\\infty (x^T Q x + u^T R u)\\,dt = \\operatorname{tr}(P X_0),
    \\qquad E[x_0 x_0^T] = X_0,

with ``Q`` from :func:`ftavc.controllers.state_weight` (eq. 2-5 / 3-6). With the
closed-loop matrix ``A_c = A - B K C`` the Levine-Athans necessary conditions are

continuous time::

    A_c^T P + P A_c + Q + C^T K^T R K C = 0          (cost matrix)
    A_c L + L A_c^T + X_0 = 0                        (state covariance)
    dJ/dK = 2 (R K C L C^T - B^T P L C^T) = 0        (stationarity)

discrete time (sum over samples, ``A, B`` the ZOH model)::

    A_c^T P A_c - P + Q + C^T K^T R K C = 0
    A_c L A_c^T - L + X_0 = 0
    dJ/dK = 2 ((R + B^T P B) K C L C^T - B^T P A L C^T) = 0

Step rule: Newton steps on the exact Hessian (continuous time: one Lyapunov solve per
entry of ``K`` via the adjoint identity, :mod:`ftavc.controllers._sof_problem`); when the
Hessian is indefinite, the eigenvalue-modified Newton step ``-V |Lambda|^{-1} V^T g``;
as the fallback the Anderson-Moore / Moerder-Calise direction ``D = Kbar - K`` with
``Kbar = R_e^{-1} B^T P (A) L C^T (C L C^T)^{-1}`` (``R_e = R`` or ``R + B^T P B``), a
descent direction (``<dJ/dK, D> = -1/2 tr(G^T R_e^{-1} G M^{-1}) < 0``). Each is scaled
by a backtracking (Armijo) line search on the cost that rejects every step leaving the
set of stabilising gains (after an unstable trial the next one aims below the crossing
of the most unstable eigenvalue) and starts from the last accepted step of its kind.
The cost therefore never increases. All computations run in diagonally balanced
state coordinates (exact powers of two, which leave ``K``, ``J`` and ``dJ/dK``
unchanged), which matters on 20-mode beams where ``A`` spans eight decades.

Measured (plate4, one BLAS thread, Dec 2026): the 4-controller library at 100 states
went from 9.0 s (133 Hessians of ``2 m p`` LAPACK ``dtrsyl`` solves each, 95 of 148
steps Anderson-Moore because the Hessian was indefinite) to 1.7 s; see
``benchmarks/scale.py --sof-sizes``. At 400 states the library took 1087 s wall / 913 s
CPU, 1023 s of it in the u1-failed design running to ``max_iter = 2000`` in an
ill-conditioned valley; with the cost-plateau stop (:func:`._sof_search._plateau`, that
design then stops *not converged* after 130 iterations) 111 s wall / 92 s CPU (load ~2).
The discrete library on the same plate sampled at 5 kHz (well posed with the default
sensor noise, ``sensor_noise="auto"``) converges in every mode (15/8/7/6 iterations) in
30.4 s CPU (was 360 s: complex Schur form by real Schur + ``rsf2csf``, the blocked
triangular Stein solver :func:`ftavc.lti._stein.stein_triangular`, and the discrete
Hessian in the continuous one's form with ``m p`` instead of ``2 m p`` Stein solves, in
the eigenvector basis by default; 52.5 s on the Schur path).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from .._validation import check_statespace, is_discrete
from ..exceptions import DesignError, ModelError
from ..lti import gap_rank
from ..models.signals import input_indices
from ._sof_noise import add_sensor_noise, check_sensor_noise, resolve_sensor_noise
from ._sof_problem import _Problem
from ._sof_search import _iterate, _stabilising_start
from ._sof_shaping import shape_disturbance
from .weights import check_weight

__all__ = [
    "OutputFeedbackResult",
    "check_stabilisable",
    "collocation_matrix",
    "output_feedback",
    "static_controller",
]


# --------------------------------------------------------------------------- helpers
def static_controller(
    K: np.ndarray,
    dt: float | bool | None = None,
    inputs: list[str] | None = None,
    outputs: list[str] | None = None,
    name: str = "sof",
) -> control.StateSpace:
    """A static gain ``u = -K y`` as a 0-state StateSpace with ``D = -K`` (project convention)."""
    K = np.atleast_2d(np.asarray(K, float))
    m, p = K.shape
    kw: dict[str, Any] = {"name": name}
    if inputs is not None:
        kw["inputs"] = list(inputs)
    if outputs is not None:
        kw["outputs"] = list(outputs)
    args = (np.zeros((0, 0)), np.zeros((0, p)), np.zeros((m, 0)), 0.0 - K)
    if dt is None or dt is False or dt == 0:
        return control.ss(*args, **kw)
    return control.ss(*args, dt, **kw)


def static_library(
    K: np.ndarray,
    monitored: Sequence[int],
    dt: float | bool | None = None,
    inputs: list[str] | None = None,
    outputs: list[str] | None = None,
) -> dict:
    """One static gain per fault mode: ``K`` with the failed actuators' rows zeroed.

    The simplest controller library (e.g. decentralised velocity feedback
    ``K = k I`` on collocated pairs), keyed by :class:`ftavc.modes.FaultMode` over every
    subset of ``monitored``; each entry is :func:`static_controller` of the masked gain.

    Examples
    --------
    >>> import numpy as np
    >>> lib = static_library(0.05 * np.eye(3), monitored=[0, 1])
    >>> [m.name for m in lib]
    ['none', 'u1', 'u2', 'u1+u2']
    """
    from ..modes import all_modes

    K = np.atleast_2d(np.asarray(K, float))
    out = {}
    for mode in all_modes(monitored):
        Km = K.copy()
        Km[list(mode.failed), :] = 0.0
        out[mode] = static_controller(Km, dt, inputs, outputs, name=f"static_{mode.name}")
    return out


def collocation_matrix(input_labels: list[str], output_labels: list[str]) -> np.ndarray | None:
    """``E`` with ``E[i, j] = 1`` when input ``u<k>`` and output ``y<k>`` share ``k``.

    For the beam's collocated pairs ``u = -c E y`` is velocity feedback (passive in
    continuous time with strain-rate sensing). ``None`` when no label pairs up.
    """
    def num(lab: str, prefix: str) -> int | None:
        rest = lab[len(prefix):]
        return int(rest) if lab.startswith(prefix) and rest.isdigit() else None

    E = np.zeros((len(input_labels), len(output_labels)))
    for i, li in enumerate(input_labels):
        ki = num(li, "u")
        for j, lj in enumerate(output_labels):
            if ki is not None and num(lj, "y") == ki:
                E[i, j] = 1.0
    return E if E.any() else None


def check_stabilisable(A: np.ndarray, B: np.ndarray, C: np.ndarray, discrete: bool,
                       what: str = "plant") -> None:
    """PBH test on every open-loop eigenvalue outside the stability region.

    Raises :class:`DesignError` naming the eigenvalue when it is uncontrollable from
    ``B`` (not stabilisable) or unobservable from ``C`` (not detectable) -- no output
    feedback, static or dynamic, can then stabilise the loop.
    """
    n = A.shape[0]
    eig = np.linalg.eigvals(A)
    bad = np.abs(eig) >= 1.0 - 1e-12 if discrete else eig.real >= -1e-12 * max(
        1.0, float(np.max(np.abs(eig)))
    )
    scale = max(np.linalg.norm(A), 1.0)
    for lam in eig[bad]:
        for M, kind, mat in ((B, "stabilisable", "actuators"), (C.T, "detectable", "sensors")):
            pbh = np.hstack([A.T if kind == "detectable" else A, M]) - np.hstack(
                [lam * np.eye(n), np.zeros_like(M)]
            )
            s = np.linalg.svd(pbh, compute_uv=False)
            if s[-1] <= 1e-10 * max(scale, np.linalg.norm(M)):
                where = f"z = {lam:.6g}" if discrete else f"s = {lam:.6g}"
                how = "uncontrollable from" if kind == "stabilisable" else "unobservable from"
                raise DesignError(
                    f"{what} is not {kind}: the unstable mode at {where} is {how} the "
                    f"{mat} in use (PBH rank test)"
                )


# --------------------------------------------------------------------------- result
@dataclass
class OutputFeedbackResult:
    """Result of :func:`output_feedback`.

    Attributes
    ----------
    gain : ndarray
        ``K`` (``m x p``) for ``u = -K y``.
    record : dict
        Convergence record: ``iterations``, ``cost`` (final), ``cost_history`` (one per
        accepted iterate, non-increasing), ``rel_gradient`` and its history,
        ``converged`` (relative gradient <= ``tol``, or a positive definite Hessian whose
        Newton decrement is below the cost's numerical accuracy: stationary to working
        precision), ``stop_reason``, ``closed_loop_poles``, ``max_real_part`` (ct) or
        ``spectral_radius`` (dt), ``start`` (how the stabilising start was found),
        ``lyapunov_residual``, ``function_evaluations``, ``hessians`` (how many exact
        Hessians took the eigenvector and the Schur path), ``time_s``, ``structure``
        (``"full"``, ``"diagonal"`` or ``"mask"``), ``structure_mask`` (free entries)
        and ``free_entries``; with a structure ``rel_gradient`` is the projected one.
    """

    gain: np.ndarray
    record: dict[str, Any]
    dt: float | bool | None = None
    input_labels: list[str] = field(default_factory=list)
    output_labels: list[str] = field(default_factory=list)

    @property
    def cost(self) -> float:
        return float(self.record["cost"])

    @property
    def converged(self) -> bool:
        return bool(self.record["converged"])

    def controller(self) -> control.StateSpace:
        """The gain as a 0-state StateSpace ``y -> u`` with ``D = -K`` (carries ``dt``)."""
        return static_controller(self.gain, self.dt, inputs=self.output_labels,
                                 outputs=self.input_labels)


# --------------------------------------------------------------------------- main
def _structure_mask(structure: object, E: np.ndarray | None, m: int,
                    p: int) -> tuple[np.ndarray | None, str]:
    """Free-entry mask of ``K`` (``None``: full) and the structure's name."""
    if structure is None or (isinstance(structure, str) and structure == "full"):
        return None, "full"
    if isinstance(structure, str):
        if structure != "diagonal":
            raise ModelError("structure must be None, 'full', 'diagonal' or a boolean "
                             f"mask, got {structure!r}")
        if E is not None:
            mask = E > 0
        elif m == p:
            mask = np.eye(m, dtype=bool)
        else:
            raise ModelError(
                f"structure='diagonal' needs collocated u<k>/y<k> labels or a square "
                f"plant, got m={m} actuators and p={p} sensors"
            )
        return mask, "diagonal"
    arr = np.asarray(structure)
    if arr.shape != (m, p) or not (arr.dtype == bool or np.isin(arr, (0, 1)).all()):
        raise ModelError(f"structure mask must be a boolean {m} x {p} array, got shape "
                         f"{arr.shape} dtype {arr.dtype}")
    mask = arr.astype(bool)
    if not mask.any():
        raise ModelError("structure mask has no free entry")
    return (None, "full") if mask.all() else (mask, "mask")


def _plant_matrices(sys: control.StateSpace, Q: object, R: object, X0: object | None):
    """``(A, B, C, cols, Q, R, X0)`` of the actuator inputs, every argument checked."""
    iu = input_indices(sys, "u")
    cols = iu if iu and len(iu) < sys.ninputs else list(range(sys.ninputs))
    A = np.asarray(sys.A, float)
    B = np.asarray(sys.B, float)[:, cols]
    C = np.asarray(sys.C, float)
    D = np.asarray(sys.D, float)[:, cols]
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if m == 0 or p == 0:
        raise ModelError(f"sys needs at least one actuator and one sensor, got m={m}, p={p}")
    if np.max(np.abs(D), initial=0.0) > 0:
        raise ModelError(
            "output_feedback needs zero feed-through from the actuators to the sensors "
            f"(max |D| = {np.max(np.abs(D)):.3g}); use h2_controller for such plants"
        )
    Qm = check_weight(Q, "Q", n)
    Rm = check_weight(R, "R", m, positive=True)
    X0m = np.eye(n) if X0 is None else check_weight(X0, "X0", n)
    rank_c = gap_rank(np.linalg.svd(C, compute_uv=False), 1e-10, "C")
    if rank_c < p:
        raise ModelError(f"C has rank {rank_c} < {p} sensors: drop a redundant sensor")
    return A, B, C, cols, Qm, Rm, X0m


def _design_model(sys: control.StateSpace, Q: object, X0: object | None,
                  band_hz: float | None, filt: control.StateSpace | None,
                  sensor_noise: object, noise_band_hz: float | None):
    """``(sys, Q, X0, record entries)`` of the design model: the plant, augmented with
    the disturbance filter (:mod:`._sof_shaping`) and/or the sensor-noise states
    (:mod:`._sof_noise`); every argument is checked before any design work."""
    extra: dict[str, Any] = {}
    auto = isinstance(sensor_noise, str) and sensor_noise == "auto"
    if not auto:
        sensor_noise, _ = resolve_sensor_noise(sensor_noise, sys, None, noise_band_hz)
    noisy = auto or sensor_noise is not None or noise_band_hz is not None
    if noisy and not auto:  # validate first: named errors before the shaping or any solve
        check_sensor_noise(sensor_noise, sys.noutputs, noise_band_hz, is_discrete(sys))
    if auto and noise_band_hz is not None:
        check_sensor_noise(1.0, sys.noutputs, noise_band_hz, is_discrete(sys))
    if band_hz is not None or filt is not None:
        if X0 is not None:
            raise ModelError("with a shaped disturbance X0 is B_w B_w^T of the augmented "
                             "model: leave X0 = None")
        shaped = shape_disturbance(sys, band_hz, filt)
        Q = shaped.weight(check_weight(Q, "Q", sys.nstates))
        sys, X0 = shaped.sys, shaped.covariance()
        extra["shaping"] = dict(shaped.info)
    if auto:  # AUTO_NOISE_FRACTION of the open-loop sensor RMS (None: noise-free)
        X0 = None if X0 is None else check_weight(X0, "X0", sys.nstates)
        sensor_noise, _ = resolve_sensor_noise("auto", sys, X0, noise_band_hz)
        noisy = sensor_noise is not None
    if noisy:
        n = sys.nstates
        nz = add_sensor_noise(sys, sensor_noise, noise_band_hz)
        X0 = nz.covariance(None if X0 is None else check_weight(X0, "X0", n))
        Q = nz.weight(check_weight(Q, "Q", n))
        sys = nz.sys
        extra["sensor_noise"] = dict(nz.info, auto=auto)
    return sys, Q, X0, extra


def hessian_method(option: str, discrete: bool, noisy: bool) -> str:
    """The Hessian path of option ``hessian``: ``"auto"`` is ``"eigen"`` for a discrete
    design with sensor noise (well posed: both paths reach the same gains, the eigen one
    faster), ``"schur"`` otherwise (degenerate optima follow rounding)."""
    if option != "auto":
        return option
    return "eigen" if discrete and noisy else "schur"


def output_feedback(
    sys: control.StateSpace,
    Q: object,
    R: object,
    X0: object | None = None,
    K0: object | None = None,
    *,
    structure: object = None,
    disturbance_band_hz: float | None = None,
    disturbance_filter: control.StateSpace | None = None,
    sensor_noise: object = "auto",
    noise_band_hz: float | None = None,
    **options: Any,
) -> OutputFeedbackResult:
    """Levine-Athans optimal static output feedback ``u = -K y`` (eq. 2-4/2-5, 3-5/3-6).

    Parameters
    ----------
    sys : StateSpace
        Plant seen by the controller, continuous or discrete by ``sys.dt``: its inputs
        are the actuators in use, its outputs the sensors fed back. When the inputs are
        labelled and include non-actuator signals (``d``, ``n1``...), only the ``u``
        inputs are used. The actuator-to-sensor feed-through must be zero.
    Q : array_like
        ``n x n`` positive semi-definite state weight (:func:`state_weight`).
    R : scalar or array_like
        ``m x m`` positive definite control weight (scalar -> ``R * I``).
    X0 : array_like, optional
        Initial-state covariance ``E[x0 x0^T]`` (default identity), positive
        semi-definite with ``C X0 C^T``-type excitation of every sensor.
    K0 : array_like, optional
        Stabilising start. Default: the lowest-cost stabilising gain among ``K = 0``
        (open loop stable) and collocated velocity feedback ``c E`` scaled down until
        stable; failing those, a stabilisation sub-problem; :class:`DesignError` if
        none is found. Must respect ``structure``.
    structure : None, "diagonal" or bool array (m x p), optional
        Structural constraint on ``K`` (default ``None``: full gain). ``"diagonal"``:
        decentralised collocated feedback ``u_k = -k_k y_k`` (pairs by the labels
        ``u<k>``/``y<k>``, else ``K[i, i]`` of a square plant); an array: ``True``
        marks the free entries, the others are held at zero. Only the free entries
        are optimised: gradient, Anderson-Moore and Newton steps are projected onto
        them, and ``tol`` applies to the projected relative gradient (a constrained
        stationary point). With collocated strain-rate pairs a diagonal gain with
        ``k_k > 0`` is passive in continuous time: the loop stays stable when any
        subset of the actuators is disconnected (undetected failures).
    disturbance_band_hz : float, optional
        Band-limited disturbance criterion (:mod:`ftavc.controllers._sof_shaping`): the
        design model is ``sys`` augmented with a 2nd-order Butterworth low-pass (unit DC
        gain, corner ``disturbance_band_hz``) on its ``d`` inputs, ``Q`` acts on the
        plant states only and ``X0 = B_w B_w^T`` (``w`` white into the filter), so the
        cost is the squared H2 norm from ``w`` through the filter to the weighted
        outputs. ``sys`` must have ``d`` inputs and ``X0`` must be ``None``.
        ``record["shaping"]`` describes the filter and ``record["plant_loop"]`` the
        stability of the plant's own loop (the augmented loop's poles are the plant
        loop's plus the filter's).
    disturbance_filter : StateSpace, optional
        A user shaping filter instead of the Butterworth one (stable; SISO or square
        over the ``d`` inputs; ZOH-discretised at a discrete plant's ``dt``).
    sensor_noise : "auto", None, float or array_like (p,), optional
        Default ``"auto"``: discrete plants (and continuous ones with ``noise_band_hz``)
        get 1e-3 of each sensor's open-loop RMS under ``X0``
        (:func:`ftavc.controllers._sof_noise.auto_sensor_noise`), which makes the
        discrete criterion well posed on collocated structures (without it the optimum
        can put a pole within rounding of ``z = -1``; measured in docs/controllers.md);
        continuous plants without a band stay noise-free (the dissertation's criterion).
        ``None``, ``"none"`` or ``0``: noise-free.
        Sensor-noise criterion (:mod:`ftavc.controllers._sof_noise`): RMS of a noise
        ``v`` on each sensor (one value: all), entering as ``u = -K (y + v)``; the design
        model gets ``p`` noise states (``y = C x + x_v``, ``Q`` zero and ``X0`` the
        noise covariance on them), so the cost is ``E[x^T Q x + u^T R u]`` of the loop
        driven by ``X0`` and the noise, ``tr(R K V K^T)`` included. It removes the
        degenerate noise-free optima on collocated plates (high gains; discrete poles
        at ``z -> -1``). Discrete plants: white at the sample rate (or band-limited by
        ``noise_band_hz``); continuous plants need ``noise_band_hz``. Composes with
        ``disturbance_band_hz`` (noise states after the filter states).
        ``record["sensor_noise"]`` describes it, ``record["plant_loop"]`` the plant's
        own loop. Not the ``noise`` of :func:`generalized_plant` (H2 design).
    noise_band_hz : float, optional
        First-order bandwidth (Hz) of the sensor noise: ``x_v' = -a x_v + sigma
        sqrt(2 a) w``, ``a = 2 pi noise_band_hz`` (stationary RMS ``sigma``; exactly
        sampled for a discrete plant).
    **options
        ``tol`` (1e-7): stop when the relative gradient
        ``||R_e K M - B^T P (A) L C^T|| / max(||R_e K M||, ||B^T P (A) L C^T||) <= tol``;
        ``max_iter`` (2000); ``max_time`` (s, None); ``step``: ``"line_search"``
        (default) or ``"fixed"`` (plain Anderson-Moore fixed-point iteration
        ``K <- K + relax (Kbar - K)``, kept as the obvious alternative for benchmarks;
        its cost may rise and it stops if the loop goes unstable); ``relax`` (1.0);
        ``c1`` (1e-4, Armijo constant); ``newton`` (True) and ``newton_switch`` (1.0:
        Newton steps while the relative gradient is below it); ``modified_newton``
        (True: eigenvalue-modified Newton for an indefinite Hessian, else the
        Anderson-Moore step); ``step_memory`` (True: each line search starts at 4x the
        last accepted step of its kind); ``plateau_tol`` (1e-8) and ``plateau_window``
        (10): stop, *not* converged, when over the last ``plateau_window`` iterations
        the cost fell by less than ``plateau_tol * J`` and the relative gradient stayed
        above a tenth of its best earlier value (an ill-conditioned valley where the
        search would creep to ``max_iter``; ``plateau_tol=None`` disables the test);
        ``hessian``: ``"auto"`` (default: ``"eigen"`` for a discrete design with sensor
        noise, ``"schur"`` otherwise), ``"schur"`` (``m p`` triangular Lyapunov or Stein
        solves) or ``"eigen"`` (the same equations solved in the eigenvector basis of
        the Schur factor, equal to ~1e-14; continuous 2-4x, discrete ~25x faster per
        Hessian at 400 states; the Schur path is the fallback when that basis is
        ill-conditioned). Continuous designs keep the Schur path because their plate
        optima are degenerate and the rounding-level difference changes the path (400
        states: the nominal design goes down a high-gain valley). Discrete designs
        with the default ``sensor_noise="auto"`` are well posed and both paths reach
        the same gains (plate at 5 kHz, 100-400 states: same iterations, margins and
        gains; the 400-state library 30.4 s against 52.5 s CPU, see
        ``benchmarks/scale.py --sof-dt``); noise-free (``sensor_noise=None``) the
        discrete nominal plate design at 100 states stalls on the eigen path with a
        pole on the unit circle, so pass ``hessian="schur"`` there.

    Returns
    -------
    OutputFeedbackResult
        ``gain`` and ``record`` (see :class:`OutputFeedbackResult`).

    Raises
    ------
    ModelError
        Wrong shapes, indefinite ``Q``/``X0``, non-positive ``R``, ``D != 0``.
    DesignError
        Plant not stabilisable/detectable, or no stabilising static gain found.

    Examples
    --------
    >>> from ftavc.models import preset
    >>> from ftavc.controllers import output_feedback, state_weight
    >>> sys = preset("m1", n_modes=3).statespace()
    >>> res = output_feedback(sys, state_weight(sys, Ws=1.0), R=1.0)
    >>> res.record["converged"], res.gain.shape
    (True, (3, 3))
    """
    t0 = time.perf_counter()
    opts = {"tol": 1e-7, "max_iter": 2000, "max_time": None, "step": "line_search",
            "relax": 1.0, "c1": 1e-4,
            "newton": True, "newton_switch": 1.0, "modified_newton": True,
            "step_memory": True, "plateau_tol": 1e-8, "plateau_window": 10,
            "hessian": "auto"}
    unknown = set(options) - set(opts)
    if unknown:
        raise ModelError(f"unknown output_feedback option(s): {sorted(unknown)}")
    opts.update(options)
    w, ptol = opts["plateau_window"], opts["plateau_tol"]
    if not isinstance(w, (int, np.integer)) or w < 1 or (ptol is not None and not (
            isinstance(ptol, (int, float, np.floating)) and np.isfinite(ptol) and ptol >= 0)):
        raise ModelError("plateau_window must be an integer >= 1 and plateau_tol None or a "
                         f"finite number >= 0, got {w!r} and {ptol!r}")
    if opts["hessian"] not in ("auto", "eigen", "schur"):
        raise ModelError(f"hessian must be 'auto', 'eigen' or 'schur', got "
                         f"{opts['hessian']!r}")
    if opts["step"] not in ("line_search", "fixed"):
        raise ModelError(f"step must be 'line_search' or 'fixed', got {opts['step']!r}")
    sys = check_statespace(sys)
    discrete = is_discrete(sys)
    n_plant = sys.nstates
    sys, Q, X0, extra = _design_model(sys, Q, X0, disturbance_band_hz, disturbance_filter,
                                      sensor_noise, noise_band_hz)
    labels_in = list(sys.input_labels)
    A, B, C, cols, Qm, Rm, X0m = _plant_matrices(sys, Q, R, X0)
    m, p = B.shape[1], C.shape[0]
    check_stabilisable(A, B, C, discrete)
    E = collocation_matrix([labels_in[i] for i in cols], list(sys.output_labels))
    free, struct_name = _structure_mask(structure, E, m, p)
    prob = _Problem(A, B, C, Qm, Rm, X0m, discrete, free)
    prob.hessian_method = hessian_method(opts["hessian"], discrete, "sensor_noise" in extra)
    if free is not None and E is not None:
        E = E * free
        E = E if E.any() else None
    record: dict[str, Any] = {"method": "levine-athans", "discrete": discrete,
                              "dt": float(sys.dt) if discrete and sys.dt is not True else None,
                              "step_rule": opts["step"], "tol": float(opts["tol"]),
                              "inputs": [labels_in[i] for i in cols],
                              "outputs": list(sys.output_labels),
                              "structure": struct_name,
                              "structure_mask": (np.ones((m, p), bool) if free is None
                                                 else free.copy()),
                              "free_entries": int(m * p if free is None else free.sum())}
    ev = _stabilising_start(prob, K0, E, record)
    cond_m = np.linalg.cond(ev.M)
    if not np.isfinite(cond_m) or cond_m > 1e14:
        raise DesignError(
            f"C L C^T is singular (condition {cond_m:.3g}): X0 does not excite every sensor "
            "through the closed loop; use a positive definite X0"
        )
    record["initial_cost"] = ev.J
    ev, it, stop, costs, rels, alphas, kinds = _iterate(prob, ev, opts, t0)
    poles = ev.eigs
    record.update({
        "iterations": int(it),
        "cost": float(ev.J),
        "cost_history": [float(c) for c in costs],
        "rel_gradient": float(ev.rel),
        "rel_gradient_history": [float(r) for r in rels],
        "step_lengths": alphas,
        "step_kinds": kinds,
        "converged": bool(ev.rel <= opts["tol"] or stop.startswith("newton decrement")),
        "stop_reason": stop,
        "closed_loop_poles": poles,
        "function_evaluations": int(prob.nev),
        "hessians": {k: prob.hessian_paths.count(k) for k in ("eigen", "schur")},
        "lyapunov_residual": prob.residuals(ev),
        "cost_accuracy": float(ev.err),
        "time_s": time.perf_counter() - t0,
    })
    if discrete:
        record["spectral_radius"] = float(np.max(np.abs(poles)))
    else:
        record["max_real_part"] = float(np.max(poles.real))
    if extra:
        record.update(extra)
        n = n_plant
        pp = np.linalg.eigvals(A[:n, :n] - B[:n] @ ev.K @ C[:, :n])
        margin = float(np.max(np.abs(pp)) if discrete else np.max(pp.real))
        record["plant_loop"] = {"spectral_radius" if discrete else "max_real_part": margin,
                                "stable": bool(margin < 1.0 if discrete else margin < 0.0)}
    dt = sys.dt if discrete else None
    return OutputFeedbackResult(gain=ev.K.copy(), record=record, dt=dt,
                                input_labels=[labels_in[i] for i in cols],
                                output_labels=list(sys.output_labels))
