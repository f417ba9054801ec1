"""Beard-Jones result records: the fault record, :class:`DetectabilityReport`,
:class:`BeardJonesFilter`, and their JSON helpers."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from .._json import jsonable as _json_safe
from .._validation import is_discrete

DEFAULT_DETECTION_HZ = 10.0
_DEFAULT_SPREAD = 0.25


# --------------------------------------------------------------------------- records
@dataclass
class _Fault:
    name: str
    kind: str  # "actuator" | "sensor" | "vector" | "disturbance"
    b: np.ndarray  # state direction (plant coordinates), length n
    d: np.ndarray  # output direction (feed-through), length p
    monitored: bool = True
    index: int | None = None  # actuator / output / input index where it applies
    augmented: bool = False
    alpha: float | None = None
    mu_state: int | None = None


@dataclass
class DetectabilityReport:
    """Detectability of a set of fault directions (Ch. III "BJ Detection Filter Theory").

    Attributes
    ----------
    discrete : bool
    dt : float or None
    n_states, n_outputs : int
        Size of the design model (after the feed-through / sensor-fault augmentation).
    fault_names, fault_kinds : list of str
    augmented : list of bool
        Faults designed on the appended model of eq. 3-16.
    detection_orders : list of int
        Smallest ``k`` with ``C A^(k-1) f != 0`` per fault.
    rank_CF : int
        Rank of ``C [A^(k_i-1) f_i]`` (``C F`` for detection order one).
    singular_values_CF : ndarray
    output_separable : bool
        ``rank_CF`` equals the number of faults.
    invariant_zeros : ndarray
        Invariant zeros of ``(A, F, C)``.
    zeros_per_fault : list of ndarray
        Invariant zeros of each ``(A, f_i, C)``.
    unobservable_modes : ndarray
        Unobservable modes of ``(C, A)`` (also invariant zeros).
    n_origin_zeros : int
        Zeros at ``s = 0`` (``z = 1``) implied by the DC gain, ``k - rank G_F(origin)``
        (one per fault with strain-rate sensing); always classified marginal.
    fixed_eigenvalues : ndarray
        Eigenvalues of ``A - L'C`` no gain can move (the invariant zeros of ``(A, F, C)``).
    fixed_classification : list of str
        ``"stable"``, ``"marginal"`` or ``"unstable"`` per fixed eigenvalue.
    mutually_detectable : bool
        Output separable and no fixed eigenvalue beyond those of the single faults
        (Beard's mutual detectability).
    stable_filter_possible : bool
        Mutually detectable and every fixed eigenvalue strictly stable.
    messages : list of str
        Plain-language findings.
    info : dict
        Design diagnostics (filled by :func:`design_beard_jones`).
    """

    discrete: bool
    dt: float | None
    n_states: int
    n_outputs: int
    fault_names: list[str]
    fault_kinds: list[str]
    augmented: list[bool]
    detection_orders: list[int]
    rank_CF: int
    singular_values_CF: np.ndarray
    output_separable: bool
    invariant_zeros: np.ndarray
    zeros_per_fault: list[np.ndarray]
    unobservable_modes: np.ndarray
    fixed_eigenvalues: np.ndarray
    fixed_classification: list[str]
    mutually_detectable: bool
    stable_filter_possible: bool
    marginal_tol: float
    n_origin_zeros: int = 0
    messages: list[str] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_faults(self) -> int:
        return len(self.fault_names)

    @property
    def marginal_fixed_eigenvalues(self) -> np.ndarray:
        return self.fixed_eigenvalues[
            [c == "marginal" for c in self.fixed_classification]
        ] if self.fixed_eigenvalues.size else self.fixed_eigenvalues

    def summary(self) -> dict[str, Any]:
        """JSON-safe dictionary of the report."""
        return {
            "discrete": self.discrete,
            "dt": self.dt,
            "n_states": self.n_states,
            "n_outputs": self.n_outputs,
            "fault_names": list(self.fault_names),
            "fault_kinds": list(self.fault_kinds),
            "augmented": list(self.augmented),
            "detection_orders": list(self.detection_orders),
            "rank_CF": self.rank_CF,
            "singular_values_CF": [float(v) for v in self.singular_values_CF],
            "output_separable": self.output_separable,
            "invariant_zeros": _cplx_list(self.invariant_zeros),
            "unobservable_modes": _cplx_list(self.unobservable_modes),
            "fixed_eigenvalues": _cplx_list(self.fixed_eigenvalues),
            "fixed_classification": list(self.fixed_classification),
            "mutually_detectable": self.mutually_detectable,
            "stable_filter_possible": self.stable_filter_possible,
            "marginal_tol": self.marginal_tol,
            "n_origin_zeros": self.n_origin_zeros,
            "messages": list(self.messages),
            "info": _json_safe(self.info),
        }

    def __str__(self) -> str:
        dom = f"discrete (dt = {self.dt:g} s)" if self.discrete else "continuous"
        lines = [
            f"Beard-Jones detectability: {self.n_faults} fault(s), {self.n_states} states, "
            f"{self.n_outputs} outputs, {dom}",
        ]
        for i, name in enumerate(self.fault_names):
            aug = ", appended state (eq. 3-16)" if self.augmented[i] else ""
            lines.append(
                f"  {name:>6s} [{self.fault_kinds[i]}]: detection order "
                f"{self.detection_orders[i]}{aug}"
            )
        sv = ", ".join(f"{v:.3g}" for v in self.singular_values_CF)
        lines.append(
            f"  rank(C F) = {self.rank_CF} of {self.n_faults} (singular values {sv})"
            + ("" if self.output_separable else "  -> NOT output separable")
        )
        if self.fixed_eigenvalues.size:
            lines.append("  fixed eigenvalues (no gain moves them):")
            for z, c in zip(self.fixed_eigenvalues, self.fixed_classification):
                lines.append(f"    {_fmt_c(z)}  {c.upper() if c != 'stable' else c}")
        else:
            lines.append("  fixed eigenvalues: none")
        if self.unobservable_modes.size:
            lines.append(
                "  unobservable modes of (C, A): "
                + ", ".join(_fmt_c(z) for z in self.unobservable_modes)
            )
        lines.append(
            f"  mutually detectable: {'yes' if self.mutually_detectable else 'NO'}; "
            f"asymptotically stable filter possible: "
            f"{'yes' if self.stable_filter_possible else 'NO'}"
        )
        lines += [f"  note: {m}" for m in self.messages]
        if self.info:
            keys = (
                "invariance_residual", "max_movable", "max_fixed", "riccati_residual",
                "n_movable", "design_time_s",
            )
            parts = [f"{k} = {_fmt_any(self.info[k])}" for k in keys if k in self.info]
            if parts:
                lines.append("  design: " + ", ".join(parts))
        return "\n".join(lines)


@dataclass
class BeardJonesFilter:
    """A designed Beard-Jones detection filter.

    Attributes
    ----------
    gain : ndarray (n, p)
        ``L'`` of eq. 3-18 / 4-11 in the coordinates of the design model (the plant's
        own state coordinates, followed by the appended fault states, if any).
    invariant_zero_gain : ndarray
        ``L`` of eq. 3-17 / 4-10.
    completion_gain : ndarray
        ``E (I - C F (C F)^+)`` (the LQR part).
    fault_directions : ndarray (n, k)
        ``F``: one column per fault, in fault units (``b_i``, the column of the discrete
        ``Gamma``, an explicit vector, or the unit vector of an appended fault state).
    fault_names, all_fault_names : list of str
        Monitored faults (outputs of :attr:`monitor`) / every design direction.
    detection_eigenvalues : ndarray
        ``Delta`` (rad/s, or z in discrete time), in the order of the directions.
    fixed_eigenvalues : ndarray
        Eigenvalues of ``A - L'C`` that no gain can move (invariant zeros of (A, F, C)).
    fixed_classification : list of str
    movable_eigenvalues : ndarray
        The eigenvalues placed by the LQR completion.
    projection : ndarray (k, p)
        ``diag(s) (C F)^+``: residual -> one component per direction, scaled so that a
        constant fault of unit size gives a unit steady component (``s_i = -delta_i``
        continuous, ``1 - delta_i`` discrete, for detection order one).
    filter : control.StateSpace
        From (known inputs, sensors) to the residual ``r = y - C xhat - D u``
        (outputs ``r1..rp``).
    monitor : control.StateSpace
        From (known inputs, sensors) to one signal per monitored fault in fault units
        (projected residual, or ``mu_hat`` for appended faults), outputs ``f1..fk``.
    design_model : control.StateSpace
        The (possibly appended) model the filter was designed on.
    analysis : DetectabilityReport
    Q, R : ndarray
        LQR weights used (Q in the design model's state coordinates, R in sensor space).
    info : dict
        Diagnostics: invariance residual, stability margins, Riccati residual, timing.
    """

    gain: np.ndarray
    invariant_zero_gain: np.ndarray
    completion_gain: np.ndarray
    fault_directions: np.ndarray
    fault_names: list[str]
    all_fault_names: list[str]
    detection_eigenvalues: np.ndarray
    fixed_eigenvalues: np.ndarray
    fixed_classification: list[str]
    movable_eigenvalues: np.ndarray
    projection: np.ndarray
    filter: control.StateSpace
    monitor: control.StateSpace
    design_model: control.StateSpace
    analysis: DetectabilityReport
    Q: np.ndarray
    R: np.ndarray
    alpha: dict[str, float]
    info: dict[str, Any]

    @property
    def dt(self) -> float | None:
        return self.filter.dt if is_discrete(self.filter) else None

    @property
    def eigenvalues(self) -> np.ndarray:
        """All eigenvalues of ``A - L'C``."""
        return np.linalg.eigvals(np.asarray(self.filter.A))

    @property
    def input_labels(self) -> list[str]:
        return list(self.monitor.input_labels)

    def project(self, residual: np.ndarray) -> np.ndarray:
        """Apply :attr:`projection` to residual samples (shape ``(..., p)``)."""
        return np.asarray(residual) @ self.projection.T

    def summary(self) -> dict[str, Any]:
        """JSON-safe description of the design."""
        return {
            "type": "beard_jones",
            "discrete": is_discrete(self.filter),
            "dt": self.dt,
            "n_states": int(self.filter.nstates),
            "fault_names": list(self.fault_names),
            "all_fault_names": list(self.all_fault_names),
            "detection_eigenvalues": [float(v) for v in self.detection_eigenvalues],
            "fixed_eigenvalues": _cplx_list(self.fixed_eigenvalues),
            "fixed_classification": list(self.fixed_classification),
            "max_movable": self.info.get("max_movable"),
            "alpha": {k: float(v) for k, v in self.alpha.items()},
            "monitor_inputs": list(self.monitor.input_labels),
            "monitor_outputs": list(self.monitor.output_labels),
            "info": _json_safe(self.info),
        }

    def __repr__(self) -> str:
        dom = f"dt={self.dt:g}" if self.dt else "continuous"
        fx = ", ".join(
            f"{_fmt_c(z)} ({c})" for z, c in zip(self.fixed_eigenvalues, self.fixed_classification)
        )
        return (
            f"BeardJonesFilter({dom}, states={self.filter.nstates}, faults={self.fault_names}, "
            f"Delta={[float(f'{v:.6g}') for v in self.detection_eigenvalues]}, "
            f"fixed=[{fx}], invariance={self.info.get('invariance_residual', float('nan')):.1e})"
        )

    def __str__(self) -> str:
        return repr(self) + "\n" + str(self.analysis)


# --------------------------------------------------------------------------- helpers
def _cplx_list(z: np.ndarray) -> list[Any]:
    out: list[Any] = []
    for v in np.atleast_1d(z):
        v = complex(v)
        out.append(v.real if v.imag == 0 else [v.real, v.imag])
    return out


def _fmt_c(z: complex) -> str:
    z = complex(z)
    if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
        return f"{z.real:.4g}"
    return f"{z.real:.4g}{z.imag:+.4g}j"


def _fmt_any(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


