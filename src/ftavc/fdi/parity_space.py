"""Chow-Willsky parity-space residuals over a window of samples: :class:`ParitySpaceGenerator`
and :func:`design_parity_space`."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from .._validation import check_statespace, is_discrete
from ..exceptions import DesignError, ModelError
from ..lti.interconnect import label_indices
from ..models.signals import input_indices
from ._linalg import gap_rank, is_negligible
from .parity_blocks import _monitor_order
from .parity_loop import _ss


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
    plant: control.StateSpace | None = None  # the design plant (for the internal form)

    def summary(self) -> dict[str, Any]:
        """Plain-data description (JSON friendly)."""
        return {"type": "parity_space", "faults": list(self.fault_names),
                "decoupled": list(self.decoupled), "window": self.window, "dt": self.dt,
                "null_dimension": list(self.null_dimension),
                "isolation": np.asarray(self.isolation).tolist(),
                "monitor_states": int(self.monitor.nstates),
                "monitor_inputs": list(self.monitor.input_labels),
                "monitor_outputs": list(self.monitor.output_labels)}

    def internal_form(self, model: control.StateSpace | None = None, known: bool = False
                      ) -> control.StateSpace:
        """Fault-to-residual internal form (FaultDetectionTools' ``R``): :attr:`monitor`
        driven by ``model`` (default: the design plant with an additive input
        ``fault_<name>`` per monitored fault and decoupled input), outputs ``f1..fk``."""
        from .protocols import fault_to_residual, with_fault_inputs

        if model is None:
            if self.plant is None:
                raise ModelError("internal_form needs the plant (model=...)")
            model = with_fault_inputs(self.plant, list(self.fault_names) + list(self.decoupled))
        return fault_to_residual(self.monitor, model, known=known)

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
    faults_t, known, fault_lab, dec = _space_labels(sys, faults, known_inputs, decouple)
    labels = list(sys.input_labels)
    Phi, G, C, D = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
    p = C.shape[0]
    O = np.vstack([C @ np.linalg.matrix_power(Phi, i) for i in range(s + 1)])
    col = {lab: labels.index(lab) for lab in labels}
    Tf = {lab: _toeplitz(C, Phi, G[:, [col[lab]]], D[:, [col[lab]]], s) for lab in
          fault_lab + dec}
    kidx = [col[lab] for lab in known]
    Tu = _toeplitz(C, Phi, G[:, kidx], D[:, kidx], s)
    vecs, dims = _parity_vectors(O, Tf, fault_lab, dec, s, p, rtol)
    scale, steps, iso = _scaled_responses(vecs, Tf, fault_lab, dec, s)
    mon = _fir_monitor([v * c for v, c in zip(vecs, scale)], Tu, len(known), p, s, dt,
                       known + list(sys.output_labels), [f"f{f + 1}" for f in faults_t])
    return ParitySpaceGenerator(
        monitor=mon, vectors=vecs, isolation=iso, step_response=steps, null_dimension=dims,
        window=s, faults=faults_t, fault_names=fault_lab, decoupled=dec,
        info={"observability_rank": int(np.linalg.matrix_rank(O)), "known_inputs": known},
        plant=sys,
    )


def _space_labels(sys, faults, known_inputs, decouple):
    """Monitored faults, known inputs (monitor order: u's first) and decoupled inputs."""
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
    known = _monitor_order(labels, known, u_labels)
    fault_lab = [u_labels[f] for f in faults_t]
    dec = [lab for lab in labels if lab not in known and lab not in u_labels]
    for lab in decouple or ():
        if lab not in labels:
            raise ModelError(f"decouple label {lab!r} is not an input of sys")
        if lab in fault_lab:
            raise ModelError(f"decouple label {lab!r} is a monitored fault")
        if lab not in dec:
            dec.append(lab)
    return faults_t, known, fault_lab, dec


def _parity_vectors(O, Tf, fault_lab, dec, s: int, p: int, rtol: float):
    """Per fault: the most sensitive unit vector of the left null space of
    ``[O, T_others]`` (gap-based rank), and that space's dimension."""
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
    return vecs, dims


def _step_resp(v: np.ndarray, T: np.ndarray, s: int) -> np.ndarray:
    """``r`` after ``m + 1`` samples of a unit step (``m = 0..s``)."""
    return np.array([float(v @ T @ np.r_[np.zeros(s - m), np.ones(m + 1)])
                     for m in range(s + 1)])


def _scaled_responses(vecs, Tf, fault_lab, dec, s: int):
    """Scale of each residual (peak own-fault step response 1), the step responses and the
    isolation table (peak ``|r_i|`` per unit step of each fault / decoupled input)."""
    k = len(fault_lab)
    scale = []
    steps = np.zeros((k, s + 2))
    for i, lab in enumerate(fault_lab):
        sr = _step_resp(vecs[i], Tf[lab], s)
        j = int(np.argmax(np.abs(sr)))
        scale.append(1.0 / sr[j])
        steps[i, : s + 1] = sr / sr[j]
        steps[i, s + 1] = steps[i, s]  # steady: the full window is inside the fault
    iso = np.zeros((k, k + len(dec)))
    for i in range(k):
        for j, lab in enumerate(fault_lab + dec):
            iso[i, j] = np.max(np.abs(_step_resp(vecs[i] * scale[i], Tf[lab], s)))
    return scale, steps, iso


def _fir_monitor(vs, Tu, n_known: int, p: int, s: int, dt: float, inputs, outputs):
    """FIR realisation of the scaled parity vectors ``vs``: state ``[w_{k-s}; ..; w_{k-1}]``,
    ``w = [u_known; y]``."""
    k = len(vs)
    q = n_known + p
    H = np.zeros((k, q * (s + 1)))
    for i, v in enumerate(vs):
        vu = v @ Tu
        for j in range(s + 1):
            H[i, j * q: j * q + n_known] = -vu[j * n_known:(j + 1) * n_known]
            H[i, j * q + n_known:(j + 1) * q] = v[j * p:(j + 1) * p]
    ns = s * q
    A = np.zeros((ns, ns))
    A[: ns - q, q:] = np.eye(ns - q)
    B = np.zeros((ns, q))
    B[ns - q:] = np.eye(q)
    return _ss(A, B, H[:, :ns], H[:, ns:], dt, inputs, outputs, "parity_space_monitor")
