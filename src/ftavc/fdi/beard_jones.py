"""Beard-Jones (BJ) fault detection filters for a general output matrix C.

The filter is the observer of eq. 3-7 / 4-3

    xhat' = A xhat + B u + L' (y - C xhat - D u)      (continuous)
    xhat[n+1] = A xhat[n] + B u[n] + L' (y[n] - C xhat[n] - D u[n])   (discrete)

whose gain makes every fault direction ``f_i`` an eigenvector of ``G = A - L'C``
(``G F = F Delta``), so that the residual ``r = y - C xhat - D u`` of a fault ``i``
stays along ``C f_i`` (eq. 3-13 / 4-9). The gain is built in two steps:

1. invariant-zero gain ``L = (A F - F Delta)(C F)^+`` (eq. 3-17 / 4-10), which puts the
   detection-space eigenvalues ``Delta`` (real, distinct, stable) on ``F``;
2. completion ``L' = L + E (I - C F (C F)^+)`` (eq. 3-18 / 4-11) where ``E`` solves the
   LQR problem of eq. 3-20 / 4-13 on the dual of ``(A_f, C_f)``, ``A_f = A - L C``,
   ``C_f = (I - C F (C F)^+) C`` (eq. 3-19 / 4-12). ``C_f F = 0`` by construction, so
   ``(A_f, C_f)`` is never observable; ``E`` is designed on its observable part, found
   by an orthogonal staircase (SLICOT AB01ND), which is where the Riccati solver works.

The eigenvalues of ``G`` are then ``Delta`` (on ``F``), the **fixed** eigenvalues (the
invariant zeros of ``(A, F, C)``, which include the unobservable modes of ``(C, A)``; no
gain moves them) and the LQR-placed **movable** eigenvalues. With strain-rate sensing
``(A, [b1 b2], C)`` has one zero at ``s = 0`` (``z = 1``) per fault: the filter is then
only marginally stable, and the design says so (``fixed_eigenvalues``, ``analysis``).

Discrete models are designed directly in discrete time (``Delta`` inside the unit
circle, discrete Riccati equation); actuator fault directions are the columns of the
model's own (exact ZOH) input matrix ``Gamma``.

Feed-through (``D != 0``, eq. 3-14..3-16): an actuator fault also enters the output,
``y = C x + D u + d_i mu``. The state is augmented by ``mu = delta u_i`` with
``mu' = alpha mu + eta`` (discrete: ``mu[n+1] = a mu[n] + eta[n]``); the BJ direction is
the new state (``eta`` is the fault input) and the monitored signal is the estimate
``mu_hat`` in fault units. A sensor fault ``y_j`` is handled the same way (``b = 0``,
``d = e_j``).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.linalg as sla

from .._validation import as_matrix, check_statespace, is_discrete
from ..exceptions import DesignError, DetectabilityError, ModelError
from ..models.signals import input_indices, output_indices
from ._linalg import (
    balance_scaling,
    classify,
    invariant_zeros,
    match_count,
    observable_split,
    stability_margin,
)

__all__ = [
    "BeardJonesFilter",
    "DedicatedFilterBank",
    "DetectabilityReport",
    "analyze_detectability",
    "design_beard_jones",
    "design_dedicated_bank",
]

#: Default detection-space bandwidth [Hz]: Delta_i = -2 pi 10 Hz (1 + 0.25 i) rad/s.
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


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        if np.iscomplexobj(obj):
            return _cplx_list(obj.ravel())
        return obj.tolist()
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if np.isfinite(v) else str(v)
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    return obj


def _sample_time(sys: control.StateSpace) -> float | None:
    if not is_discrete(sys):
        return None
    return 1.0 if sys.dt is True else float(sys.dt)


class _Layout:
    """Where the actuators, disturbances, noise inputs and sensors are in ``sys``."""

    def __init__(self, sys: control.StateSpace, disturbance: str):
        labels = list(sys.input_labels)
        self.input_labels = labels
        act = input_indices(sys, "u")
        dist = input_indices(sys, "d")
        noise = input_indices(sys, "n")
        if not act and not dist:
            act = list(range(sys.ninputs))  # unlabelled model: every input is an actuator
        self.actuators = act
        self.disturbances = dist
        self.noise = noise
        if disturbance not in ("known", "fault", "unknown", "ignore"):
            raise ModelError(
                f"disturbance must be 'known', 'fault' (alias 'unknown') or 'ignore', "
                f"got {disturbance!r}"
            )
        self.disturbance = "fault" if disturbance == "unknown" else disturbance
        known = list(act)
        if self.disturbance == "known":
            known += dist
        self.known = sorted(known)
        self.outputs = list(range(sys.noutputs))
        self.output_labels = list(sys.output_labels)
        ylab = output_indices(sys, "y")
        self.sensor_names = (
            [f"y{i + 1}" for i in range(sys.noutputs)] if len(ylab) != sys.noutputs
            else list(sys.output_labels)
        )


def _parse_faults(
    sys: control.StateSpace, faults: Any, lay: _Layout, names: Sequence[str] | None
) -> list[_Fault]:
    A = np.asarray(sys.A, float)
    B = np.asarray(sys.B, float)
    D = np.asarray(sys.D, float)
    n, p = A.shape[0], D.shape[0]
    na = len(lay.actuators)
    act_names = [f"u{i + 1}" for i in range(na)]
    out: list[_Fault] = []

    def actuator(i: int) -> _Fault:
        if not (0 <= i < na):
            raise ModelError(
                f"fault index {i} out of range: the model has {na} actuator(s) "
                f"({', '.join(act_names) or 'none'}), indices 0..{na - 1}"
            )
        col = lay.actuators[i]
        return _Fault(act_names[i], "actuator", B[:, col].copy(), D[:, col].copy(), index=i)

    def sensor(j: int) -> _Fault:
        if not (0 <= j < p):
            raise ModelError(f"sensor fault y{j + 1} out of range: the model has {p} outputs")
        e = np.zeros(p)
        e[j] = 1.0
        return _Fault(lay.sensor_names[j], "sensor", np.zeros(n), e, index=j)

    def disturbance(j: int) -> _Fault:
        col = lay.disturbances[j]
        return _Fault(
            lay.input_labels[col], "disturbance", B[:, col].copy(), D[:, col].copy(), index=col
        )

    items: list[Any]
    if hasattr(faults, "failed") and not isinstance(faults, (str, np.ndarray)):
        faults = list(faults.failed)  # a FaultMode: its failed actuators
    if isinstance(faults, np.ndarray) and faults.ndim == 2 and faults.dtype.kind in "fc":
        items = [faults[:, j] for j in range(faults.shape[1])]
        if faults.shape[0] != n:
            raise ModelError(
                f"faults: explicit direction matrix must have {n} rows (the model states), "
                f"got {faults.shape}"
            )
    elif isinstance(faults, (int, np.integer, str, Mapping)) or (
        isinstance(faults, np.ndarray) and faults.ndim == 1 and faults.dtype.kind == "f"
    ):
        items = [faults]
    else:
        try:
            items = list(faults)
        except TypeError as exc:
            raise ModelError(
                f"faults must be a list of fault specifications, got {faults!r}"
            ) from exc
    if not items:
        raise ModelError("faults: at least one fault direction is needed")

    n_vec = 0
    for it in items:
        if isinstance(it, (bool, np.bool_)):
            raise ModelError(f"faults: {it!r} is not a fault specification")
        if isinstance(it, (int, np.integer)):
            out.append(actuator(int(it)))
        elif isinstance(it, str):
            s = it.strip()
            if s.startswith("u") and s[1:].isdigit() and int(s[1:]) >= 1:
                out.append(actuator(int(s[1:]) - 1))
            elif s.startswith("y") and s[1:].isdigit() and int(s[1:]) >= 1:
                out.append(sensor(int(s[1:]) - 1))
            elif s in [lay.input_labels[c] for c in lay.disturbances]:
                j = [lay.input_labels[c] for c in lay.disturbances].index(s)
                out.append(disturbance(j))
            else:
                raise ModelError(
                    f"faults: {it!r} is not an actuator ('u1'..), sensor ('y1'..) or "
                    f"disturbance label of the model"
                )
        elif isinstance(it, Mapping):
            vec = it.get("direction", it.get("vector"))
            dvec = it.get("output", it.get("feedthrough"))
            b = np.zeros(n) if vec is None else np.asarray(vec, float).ravel()
            dd = np.zeros(p) if dvec is None else np.asarray(dvec, float).ravel()
            if b.size != n or dd.size != p:
                raise ModelError(
                    f"faults: explicit fault needs a direction of length {n} and an output "
                    f"part of length {p}, got {b.size} and {dd.size}"
                )
            n_vec += 1
            out.append(
                _Fault(str(it.get("name", f"v{n_vec}")), "vector", b, dd,
                       monitored=bool(it.get("monitored", True)))
            )
        else:
            b = np.asarray(it, float).ravel()
            if b.size != n:
                raise ModelError(
                    f"faults: explicit fault vector must have {n} entries (the model states), "
                    f"got {b.size}"
                )
            n_vec += 1
            out.append(_Fault(f"v{n_vec}", "vector", b, np.zeros(p)))
    for f in out:
        for arr, what in ((f.b, "direction"), (f.d, "output part")):
            if not np.all(np.isfinite(arr)):
                raise ModelError(f"fault {f.name!r}: {what} has a non-finite entry")
        if not np.any(f.b) and not np.any(f.d):
            raise ModelError(f"fault {f.name!r}: the fault direction is zero")
    if lay.disturbance == "fault":
        present = {f.name for f in out}
        for j in range(len(lay.disturbances)):
            fd = disturbance(j)
            if fd.name not in present:
                fd.monitored = False
                out.append(fd)
    if names is not None:
        names = list(names)
        if len(names) != len(out):
            raise ModelError(f"names must have {len(out)} entries, got {len(names)}")
        for f, nm in zip(out, names):
            f.name = str(nm)
    seen = [f.name for f in out]
    dup = {s for s in seen if seen.count(s) > 1}
    if dup:
        raise ModelError(f"faults: {sorted(dup)} listed twice")
    return out


@dataclass
class _Model:
    A: np.ndarray
    C: np.ndarray
    Bk: np.ndarray  # known inputs
    Dk: np.ndarray
    F: np.ndarray  # BJ directions (n_a x k)
    faults: list[_Fault]
    n_plant: int
    state_labels: list[str]


def _build_model(
    sys: control.StateSpace, faults: list[_Fault], lay: _Layout, alpha: Any, augment: Any,
    discrete: bool,
) -> _Model:
    A = np.asarray(sys.A, float)
    B = np.asarray(sys.B, float)
    C = np.asarray(sys.C, float)
    D = np.asarray(sys.D, float)
    n = A.shape[0]
    if augment not in ("auto", True, False):
        raise ModelError(f"augment must be 'auto', True or False, got {augment!r}")
    to_aug = []
    for f in faults:
        has_d = bool(np.any(f.d))
        if f.kind == "sensor":
            f.augmented = True
        elif augment == "auto":
            scale = np.linalg.norm(C @ f.b) + np.linalg.norm(f.d)
            f.augmented = has_d and np.linalg.norm(f.d) > 1e-12 * scale
        else:
            f.augmented = bool(augment) and (has_d or augment is True)
        if f.augmented:
            to_aug.append(f)
    # alpha: pole of the appended fault state (rad/s, or z in discrete time)
    default_alpha = 1.0 if discrete else 0.0
    if alpha is None:
        alphas = [default_alpha] * len(to_aug)
    elif np.ndim(alpha) == 0:
        alphas = [float(alpha)] * len(to_aug)
    elif isinstance(alpha, Mapping):
        alphas = [float(alpha.get(f.name, default_alpha)) for f in to_aug]
    else:
        alphas = [float(a) for a in alpha]
        if len(alphas) != len(to_aug):
            raise ModelError(
                f"alpha must have one entry per appended fault ({len(to_aug)}: "
                f"{[f.name for f in to_aug]}), got {len(alphas)}"
            )
    for f, a in zip(to_aug, alphas):
        if not np.isfinite(a):
            raise ModelError(f"alpha for fault {f.name!r} must be finite, got {a}")
        if (discrete and abs(a) > 1.0) or (not discrete and a > 0.0):
            raise ModelError(
                f"alpha for fault {f.name!r} = {a:g} gives an unstable fault model "
                f"({'|a| <= 1' if discrete else 'alpha <= 0'} needed)"
            )
    na = len(to_aug)
    Aa = np.zeros((n + na, n + na))
    Aa[:n, :n] = A
    Ca = np.zeros((C.shape[0], n + na))
    Ca[:, :n] = C
    for j, (f, a) in enumerate(zip(to_aug, alphas)):
        Aa[:n, n + j] = f.b
        Aa[n + j, n + j] = a
        Ca[:, n + j] = f.d
        f.alpha = a
        f.mu_state = n + j
    F = np.zeros((n + na, len(faults)))
    for i, f in enumerate(faults):
        if f.augmented:
            F[f.mu_state, i] = 1.0
        else:
            F[:n, i] = f.b
    Bk = np.vstack([B[:, lay.known], np.zeros((na, len(lay.known)))])
    Dk = D[:, lay.known]
    labels = list(sys.state_labels) + [f"mu_{f.name}" for f in to_aug]
    return _Model(Aa, Ca, Bk, Dk, F, faults, n, labels)


def _detection_order(As: np.ndarray, Cs: np.ndarray, f: np.ndarray, tol: float) -> int:
    """Smallest k with ``|C A^(k-1) f| > tol |C| |A^(k-1) f|``; 0 if there is none."""
    nC = np.linalg.norm(Cs, 2)
    v = np.array(f, float)
    for k in range(1, As.shape[0] + 1):
        nv = np.linalg.norm(v)
        if nv == 0.0:
            return 0
        v = v / nv
        if np.linalg.norm(Cs @ v) > tol * nC:
            return k
        v = As @ v
    return 0


def _dc_gain(
    As: np.ndarray, Fs: np.ndarray, Cs: np.ndarray, discrete: bool
) -> tuple[np.ndarray, np.ndarray] | None:
    """``(G_F(origin), X)`` with ``X = (-A)^-1 F`` (``(I - A)^-1 F``), or None if singular."""
    n = As.shape[0]
    M = (np.eye(n) - As) if discrete else -As
    try:
        X = np.linalg.solve(M, Fs)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(X)):
        return None
    res = np.linalg.norm(M @ X - Fs) / max(np.linalg.norm(M) * np.linalg.norm(X), 1e-300)
    if res > 1e-8:
        return None
    return Cs @ X, X


def _origin_zero_count(G0: np.ndarray, X: np.ndarray, Cs: np.ndarray) -> int:
    """``k - rank G_F(origin)``: zeros of (A, F, C) at ``s = 0`` (``z = 1``)."""
    k = G0.shape[1]
    scale = np.linalg.norm(Cs, 2) * np.linalg.norm(X, 2)
    if scale == 0:
        return 0
    sv = np.linalg.svd(G0, compute_uv=False)
    return int(k - np.sum(sv > 1e-8 * scale))


def _default_marginal_tol(As: np.ndarray, discrete: bool) -> float:
    if discrete:
        return 1e-8
    # sqrt(eps) times the size of the balanced A (its 1-norm bounds the spectral radius)
    return float(np.sqrt(np.finfo(float).eps) * max(1.0, np.linalg.norm(As, 1)))


def _analyze_model(
    mdl: _Model, discrete: bool, dt: float | None, rank_tol: float, marginal_tol: float | None,
) -> tuple[DetectabilityReport, dict[str, Any]]:
    A, C, F = mdl.A, mdl.C, mdl.F
    n, p = A.shape[0], C.shape[0]
    k = F.shape[1]
    s = balance_scaling(A, F, C)
    As = (A * s[None, :]) / s[:, None]
    Cs = C * s[None, :]
    Fs = F / s[:, None]
    mtol = _default_marginal_tol(As, discrete) if marginal_tol is None else float(marginal_tol)
    order_tol = 1e-12
    orders = [_detection_order(As, Cs, Fs[:, i], order_tol) for i in range(k)]
    cf_ratio = [
        float(np.linalg.norm(Cs @ Fs[:, i]) / max(
            np.linalg.norm(Cs, 2) * np.linalg.norm(Fs[:, i]), np.finfo(float).tiny))
        for i in range(k)
    ]
    messages: list[str] = []
    names = [f.name for f in mdl.faults]
    # C F* with F* = A^(k_i - 1) f_i
    Fstar = np.zeros_like(Fs)
    for i, o in enumerate(orders):
        v = Fs[:, i].copy()
        for _ in range(max(o, 1) - 1):
            v = As @ v
        Fstar[:, i] = v
    CFs = Cs @ Fstar  # = C A^(k_i - 1) F in the model's units (similarity invariant)
    sv = np.linalg.svd(CFs, compute_uv=False) if k else np.zeros(0)
    rank = int(np.sum(sv > rank_tol * max(sv[0], np.finfo(float).tiny))) if sv.size else 0
    output_separable = rank == k and all(o > 0 for o in orders)
    for i, o in enumerate(orders):
        if o == 0:
            messages.append(f"fault {names[i]!r} is not detectable at all (C A^j f = 0 for all j)")
        elif o > 1:
            messages.append(
                f"fault {names[i]!r} has detection order {o} (C f = 0, "
                f"C A^{o - 1} f != 0)"
            )
    if k > p:
        messages.append(f"{k} faults but only {p} outputs: at most {p} can be separated")
    zeros = invariant_zeros(As, Fs, Cs)
    # unobservable modes of (C, A) are invariant zeros of (A, F, C) (output-decoupling
    # zeros): test each zero by PBH instead of a full staircase
    unobs_l = []
    nAs = max(np.linalg.norm(As), np.finfo(float).tiny)
    Cn = Cs * (nAs / max(np.linalg.norm(Cs), np.finfo(float).tiny))
    rng = np.random.default_rng(0)
    probe = rng.standard_normal(n)
    for z in zeros:
        # quick exclusion: z far from the spectrum of A -> (A - zI) x = probe is modest
        try:
            xz = np.linalg.solve(As - z * np.eye(n), probe)
            if np.all(np.isfinite(xz)) and np.linalg.norm(xz) * nAs < 1e6 * np.linalg.norm(probe):
                continue
        except np.linalg.LinAlgError:
            pass
        smin = np.linalg.svd(np.vstack([As - z * np.eye(n), Cn]), compute_uv=False)[-1]
        if smin <= 1e-9 * nAs:
            unobs_l.append(z)
    unobs = np.sort_complex(np.asarray(unobs_l, complex))
    # structural zeros at the origin (s = 0 / z = 1): k - rank G_F(origin). Strain-rate
    # sensing gives G_F(0) = 0, i.e. one zero per fault; make sure none is lost to the
    # rank decisions of the zero computation and that none is ever called stable.
    origin = 1.0 if discrete else 0.0
    dc = _dc_gain(As, Fs, Cs, discrete)
    n_origin = 0 if dc is None else _origin_zero_count(dc[0], dc[1], Cs)
    near = np.abs(zeros - origin) <= max(mtol, 1e-6 * max(1.0, float(np.max(np.abs(zeros)))
                                                    if zeros.size else 1.0))
    if near.sum() < n_origin:
        missing = n_origin - int(near.sum())
        zeros = np.sort_complex(np.concatenate([zeros, np.full(missing, origin, complex)]))
        messages.append(
            f"{missing} zero(s) at {'z = 1' if discrete else 's = 0'} added from the rank of "
            "the DC gain G_F (the pencil's rank test missed them)"
        )
        near = np.abs(zeros - origin) <= max(mtol, 1e-6)
    # the structural origin zeros are exact (G_F(origin) has the rank deficiency); snap
    # their computed values (errors ~1e-6 on 38-state models, BLAS-thread dependent) so
    # that the comparison with the single-fault zeros below cannot flip on rounding
    if n_origin:
        zeros = np.where(near, origin, zeros)
    fixed_cls = classify(zeros, discrete, mtol)
    fixed_cls = ["marginal" if (nr and c == "stable") else c for nr, c in zip(near, fixed_cls)]
    # zeros of each single fault, for Beard's mutual detectability; when the set has only
    # origin zeros, those of the single faults follow from the DC gain alone
    if np.all(near):
        zeros_i = [np.zeros(0, complex) for _ in range(k)]
    else:
        zeros_i = [invariant_zeros(As, Fs[:, [i]], Cs) for i in range(k)]
    for i in range(k):
        n_o = 0 if dc is None else _origin_zero_count(dc[0][:, [i]], dc[1][:, [i]], Cs)
        near_i = np.abs(zeros_i[i] - origin) <= max(mtol, 1e-6)
        if n_o:
            zeros_i[i] = np.where(near_i, origin, zeros_i[i])
        have = int(np.sum(near_i))
        if have < n_o:
            zeros_i[i] = np.sort_complex(
                np.concatenate([zeros_i[i], np.full(n_o - have, origin, complex)])
            )
    union = np.concatenate(zeros_i) if zeros_i else np.zeros(0)
    extra = zeros.size - match_count(zeros, union, 1e-6)
    mutually = output_separable and extra <= 0
    if output_separable and extra > 0:
        messages.append(
            f"the set has {extra} invariant zero(s) that no single fault has: not mutually "
            "detectable in Beard's sense (those eigenvalues are fixed)"
        )
    n_marg = fixed_cls.count("marginal")
    n_unst = fixed_cls.count("unstable")
    if n_marg:
        where = "z = 1" if discrete else "s = 0"
        at_origin = int(np.sum(np.abs(zeros - (1.0 if discrete else 0.0)) <= mtol))
        messages.append(
            f"{n_marg} fixed eigenvalue(s) on the stability boundary"
            + (f" ({at_origin} at {where}: with strain-rate sensing a static load is "
               "invisible, so the filter is only marginally stable; use a DC block on the "
               "residual or strain sensing)" if at_origin else "")
        )
    if n_unst:
        messages.append(f"{n_unst} fixed eigenvalue(s) are unstable: no stable filter exists")
    if unobs.size:
        messages.append(f"(C, A) has {unobs.size} unobservable mode(s); they stay in the filter")
    stable_possible = mutually and n_marg == 0 and n_unst == 0
    rep = DetectabilityReport(
        discrete=discrete, dt=dt, n_states=n, n_outputs=p, fault_names=names,
        fault_kinds=[f.kind for f in mdl.faults], augmented=[f.augmented for f in mdl.faults],
        detection_orders=orders, rank_CF=rank, singular_values_CF=sv,
        output_separable=output_separable, invariant_zeros=zeros, zeros_per_fault=zeros_i,
        unobservable_modes=unobs, fixed_eigenvalues=zeros, fixed_classification=fixed_cls,
        mutually_detectable=mutually, stable_filter_possible=stable_possible,
        marginal_tol=mtol, messages=messages,
    )
    rep.n_origin_zeros = n_origin
    work = {
        "s": s, "As": As, "Cs": Cs, "Fs": Fs, "orders": orders, "cf_ratio": cf_ratio, "dc": dc,
    }
    return rep, work


def _check_appended(mdl: _Model, rep: DetectabilityReport, discrete: bool) -> None:
    """Clear error when the appended model of eq. 3-16 loses observability."""
    n = mdl.n_plant
    A = mdl.A[:n, :n]
    C = mdl.C[:, :n]
    for f in mdl.faults:
        if not f.augmented:
            continue
        a = float(f.alpha)
        M = a * np.eye(n) - A
        try:
            x = np.linalg.solve(M, f.b)
            ok = np.all(np.isfinite(x)) and np.linalg.cond(M) < 1e14
        except np.linalg.LinAlgError:
            ok = False
        if not ok:
            continue  # alpha is a plant eigenvalue: covered by the generic count below
        g = C @ x + f.d
        scale = np.linalg.norm(C, 2) * np.linalg.norm(x) + np.linalg.norm(f.d)
        if np.linalg.norm(g) <= 1e-8 * max(scale, np.finfo(float).tiny):
            where = f"z = {a:g}" if discrete else f"s = {a:g}"
            raise DetectabilityError(
                f"appended system (eq. 3-16) is not observable: the fault state of "
                f"{f.name!r} (alpha = {a:g}) is invisible because the plant's transfer "
                f"column G_{f.name}({'z' if discrete else 's'}) vanishes at {where} "
                f"(|G| = {np.linalg.norm(g):.2e} vs {scale:.2e}). With strain-rate sensing a "
                "static actuator fault gives no steady output: choose "
                + ("a < 1" if discrete else "alpha < 0")
                + " or use strain sensing"
            )


def _delta(
    eigenvalues: Any, orders: list[int], discrete: bool, dt: float | None, detection_hz: float,
    names: list[str],
) -> np.ndarray:
    total = int(sum(orders))
    if eigenvalues is None:
        w = -2 * np.pi * detection_hz * (1.0 + _DEFAULT_SPREAD * np.arange(total))
        return np.exp(w * dt) if discrete else w
    ev = np.atleast_1d(np.asarray(eigenvalues))
    if ev.ndim != 1:
        raise ModelError(f"eigenvalues must be a 1-D sequence, got shape {ev.shape}")
    if ev.size != total:
        extra = "" if total == len(orders) else f" (sum of detection orders {orders})"
        raise ModelError(
            f"eigenvalues (Delta) must have {total} entries{extra}, one per fault "
            f"{names}, got {ev.size}"
        )
    if np.iscomplexobj(ev):
        if np.any(np.abs(ev.imag) > 0):
            raise ModelError(f"eigenvalues (Delta) must be real, got {ev}")
        ev = ev.real
    ev = np.asarray(ev, float)
    if not np.all(np.isfinite(ev)):
        raise ModelError(f"eigenvalues (Delta) must be finite, got {ev}")
    bad = np.abs(ev) >= 1.0 if discrete else ev >= 0.0
    if np.any(bad):
        need = "inside the unit circle (|z| < 1)" if discrete else "negative (Re < 0)"
        raise ModelError(
            f"eigenvalues (Delta) must be stable, {need}; got {ev[bad]} "
            f"for fault(s) {[names[i] for i in np.flatnonzero(bad) if i < len(names)]}"
        )
    scale = max(1.0 if discrete else 0.0, float(np.max(np.abs(ev))))
    for i in range(ev.size):
        for j in range(i):
            if abs(ev[i] - ev[j]) <= 1e-9 * scale:
                raise ModelError(
                    f"eigenvalues (Delta) must be distinct; entries {j} and {i} are both "
                    f"{ev[i]:g}"
                )
    return ev


def _lqr_dual(
    Ao: np.ndarray, Co: np.ndarray, Qo: np.ndarray, Ro: np.ndarray, discrete: bool
) -> tuple[np.ndarray, float]:
    """LQR on the dual ``(Ao^T, Co^T)`` (eq. 3-20 / 4-13, N = 0); returns ``(Eo, residual)``."""
    At, Bt = Ao.T, Co.T
    if discrete:
        P = sla.solve_discrete_are(At, Bt, Qo, Ro)
        S = Ro + Bt.T @ P @ Bt
        K = np.linalg.solve(S, Bt.T @ P @ At)
        res = At.T @ P @ At - P - At.T @ P @ Bt @ K + Qo
    else:
        P = sla.solve_continuous_are(At, Bt, Qo, Ro)
        K = np.linalg.solve(Ro, Bt.T @ P)
        res = At.T @ P + P @ At - P @ Bt @ K + Qo
    rel = float(np.linalg.norm(res) / max(np.linalg.norm(P) * (1 + np.linalg.norm(At)), 1e-300))
    return K.T, rel


# --------------------------------------------------------------------------- public API
def analyze_detectability(
    sys: control.StateSpace,
    faults: Any,
    *,
    disturbance: str = "known",
    alpha: Any = None,
    augment: Any = "auto",
    names: Sequence[str] | None = None,
    rank_tol: float = 1e-9,
    marginal_tol: float | None = None,
) -> DetectabilityReport:
    """Detectability of fault directions for a Beard-Jones filter.

    Parameters
    ----------
    sys : StateSpace
        Plant, continuous or discrete (``sys.dt``).
    faults : sequence or ndarray
        Fault specifications: actuator indices (0-based among the ``u`` inputs) or labels
        ``"u1"``; sensor faults ``"y2"``; disturbance labels ``"d"``; explicit state
        vectors (length ``n``, or an ``n x k`` matrix of columns); or mappings
        ``{"direction": f, "output": d, "name": "..."}``.
    disturbance : {"known", "fault", "ignore"}
        ``"fault"`` adds each disturbance input as one more (unmonitored) direction.
    alpha, augment, names
        As in :func:`design_beard_jones`.
    rank_tol : float
        Relative tolerance of the rank and detection-order decisions.
    marginal_tol : float, optional
        Eigenvalues with ``|Re s| <= tol`` (``||z| - 1| <= tol``) are called marginal.

    Returns
    -------
    DetectabilityReport
        Detection orders, ``rank(C F)``, invariant zeros of ``(A, F, C)``, unobservable
        modes of ``(C, A)``, the fixed eigenvalues with their classification and
        mutual detectability; ``str(report)`` prints a short report.
    """
    sys = check_statespace(sys)
    discrete = is_discrete(sys)
    lay = _Layout(sys, disturbance)
    flist = _parse_faults(sys, faults, lay, names)
    mdl = _build_model(sys, flist, lay, alpha, augment, discrete)
    rep, _ = _analyze_model(mdl, discrete, _sample_time(sys), rank_tol, marginal_tol)
    try:
        _check_appended(mdl, rep, discrete)
    except DetectabilityError as exc:
        rep.messages.append(str(exc))
        rep.mutually_detectable = False
        rep.stable_filter_possible = False
    return rep


def design_beard_jones(
    sys: control.StateSpace,
    faults: Any,
    eigenvalues: Sequence[float] | np.ndarray | None = None,
    *,
    disturbance: str = "known",
    alpha: Any = None,
    augment: Any = "auto",
    Q: Any = None,
    R: Any = None,
    q: float = 1.0,
    r: float = 1.0,
    detection_hz: float = DEFAULT_DETECTION_HZ,
    names: Sequence[str] | None = None,
    higher_order: bool = False,
    allow_unstable_fixed: bool = False,
    rank_tol: float = 1e-9,
    marginal_tol: float | None = None,
) -> BeardJonesFilter:
    """Design a Beard-Jones detection filter (eq. 3-17..3-20, continuous; 4-10..4-13, discrete).

    Parameters
    ----------
    sys : StateSpace
        Plant model, continuous (``dt = 0``) or discrete (exact ZOH, ``dt > 0``). Inputs
        labelled ``d..`` (disturbance), ``u..`` (actuators), ``n..`` (noise, never known to
        the filter); unlabelled models are taken as all-actuator.
    faults : sequence
        Fault directions: actuator index (0-based among the actuators; ``f_i = b_i``, the
        column of the discrete ``Gamma`` for a discrete model) or label ``"u1"``; sensor
        fault ``"y2"`` (appended state, eq. 3-16 with ``b = 0``, ``d = e_2``); disturbance
        label; explicit vectors of length ``n`` (or an ``n x k`` matrix, e.g. columns of
        ``Delta A x``); mappings ``{"direction": f, "output": d, "name": ..}``.
    eigenvalues : sequence of float, optional
        Detection-space eigenvalues ``Delta`` (real, distinct, stable), one per fault (one
        per unit of detection order with ``higher_order``). Default: continuous
        ``-2 pi detection_hz (1 + 0.25 i)`` rad/s, discrete ``exp`` of that times ``dt``.
    disturbance : {"known", "fault", "ignore"}
        ``"known"`` (the dissertation's set-up): the disturbance is a filter input.
        ``"fault"``: it is one more direction whose component is not monitored.
        ``"ignore"``: not a filter input (unmodelled excitation).
    alpha : float, sequence or mapping, optional
        Pole of the appended fault state ``mu`` (eq. 3-15): rad/s in continuous time
        (default 0: a step fault is a legal trajectory and ``mu_hat`` tends to it), ``z``
        in discrete time (default 1).
    augment : {"auto", True, False}
        Append fault states for actuators with ``D[:, i] != 0`` (``"auto"``), for every
        fault (True) or never (False; then ``d_i`` is ignored).
    Q, R : array_like, optional
        LQR weights of eq. 3-20 / 4-13 (``N = 0``): ``Q`` (n x n) in the design model's
        state coordinates (a process-noise covariance on the filter error), ``R`` (p x p)
        in sensor space. Default: ``q I`` in the balanced coordinates of the design and
        ``r I``.
    q, r : float
        Scalars of the default weights.
    detection_hz : float
        Bandwidth of the default ``Delta``.
    names : sequence of str, optional
        Fault names (default ``u1``, ``y2``, ``v1``...).
    higher_order : bool
        Allow detection order > 1 (``C f = 0``): the detection space becomes
        ``span{f, A f, .., A^(k-1) f}`` with ``k`` eigenvalues in ``Delta``. Default: raise.
    allow_unstable_fixed : bool
        Design even when a fixed eigenvalue is unstable (default: raise).
    rank_tol, marginal_tol : float
        See :func:`analyze_detectability`.

    Returns
    -------
    BeardJonesFilter

    Raises
    ------
    ModelError
        Bad model, fault index out of range, wrong ``Delta``.
    DetectabilityError
        ``rank(C F)`` deficient (with the detection orders found), appended system not
        observable, unstable fixed eigenvalues.
    DesignError
        The LQR completion did not stabilise the movable eigenvalues.

    Examples
    --------
    >>> from ftavc.models import preset
    >>> bj = design_beard_jones(preset("m1", n_modes=3).statespace(), [0, 1])
    >>> bj.monitor.output_labels, bj.fault_names
    (['f1', 'f2'], ['u1', 'u2'])
    """
    t0 = time.perf_counter()
    sys = check_statespace(sys)
    discrete = is_discrete(sys)
    dt = _sample_time(sys)
    if detection_hz <= 0 or not np.isfinite(detection_hz):
        raise ModelError(f"detection_hz must be positive, got {detection_hz}")
    lay = _Layout(sys, disturbance)
    flist = _parse_faults(sys, faults, lay, names)
    mdl = _build_model(sys, flist, lay, alpha, augment, discrete)
    rep, work = _analyze_model(mdl, discrete, dt, rank_tol, marginal_tol)
    names_all = rep.fault_names
    k = len(flist)
    n, p = mdl.A.shape[0], mdl.C.shape[0]
    orders = rep.detection_orders
    # ---------------------------------------------------------------- conditions
    for i, o in enumerate(orders):
        if o == 0:
            raise DetectabilityError(
                f"fault {names_all[i]!r} cannot be detected: C A^j f = 0 for every j "
                "(the direction is unobservable)"
            )
    if k > p:
        raise DetectabilityError(
            f"rank(C F) <= {p} < {k}: {k} faults cannot be separated with {p} outputs"
        )
    high = [i for i, o in enumerate(orders) if o > 1]
    if high and not higher_order:
        det = "; ".join(
            f"fault {names_all[i]!r} has detection order {orders[i]} "
            f"(C f = 0: |C f| / (|C| |f|) = {work['cf_ratio'][i]:.1e}; "
            f"C A^{orders[i] - 1} f != 0)" for i in high
        )
        raise DetectabilityError(
            f"rank(C F) = {k - len(high)} < {k}: {det}; pass higher_order=True to use the "
            "detection space span{f, A f, ..}, or design on a model without the output "
            "filters (or in discrete time)"
        )
    if rep.rank_CF < k:
        raise DetectabilityError(
            f"rank(C F) = {rep.rank_CF} < {k}: faults {names_all} are not output separable "
            f"(singular values of C F: {', '.join(f'{v:.3g}' for v in rep.singular_values_CF)})"
        )
    _check_appended(mdl, rep, discrete)
    if any(f.augmented for f in flist):
        plant_unobs = observable_split(
            *(_bal(mdl.A[: mdl.n_plant, : mdl.n_plant], mdl.C[:, : mdl.n_plant]))
        )[0]
        n_unobs_plant = mdl.n_plant - plant_unobs
        if rep.unobservable_modes.size > n_unobs_plant:
            raise DetectabilityError(
                f"appended system (eq. 3-16) is not observable: it has "
                f"{rep.unobservable_modes.size} unobservable mode(s) against {n_unobs_plant} "
                f"for the plant ({', '.join(_fmt_c(z) for z in rep.unobservable_modes)}); "
                "change alpha"
            )
    n_unst = rep.fixed_classification.count("unstable")
    if n_unst and not allow_unstable_fixed:
        bad = [
            z for z, c in zip(rep.fixed_eigenvalues, rep.fixed_classification) if c == "unstable"
        ]
        raise DetectabilityError(
            f"{n_unst} fixed eigenvalue(s) of A - L'C are unstable "
            f"({', '.join(_fmt_c(z) for z in bad)}): invariant zeros of (A, F, C) that no gain "
            "can move; pass allow_unstable_fixed=True to design anyway"
        )
    delta = _delta(eigenvalues, orders, discrete, dt, detection_hz, names_all)
    for f_i, f in enumerate(flist):
        if f.augmented:
            j = int(sum(orders[:f_i]))
            if abs(delta[j] - f.alpha) <= 1e-9 * max(1.0, abs(delta[j])):
                raise ModelError(
                    f"Delta for appended fault {f.name!r} must differ from alpha = {f.alpha:g}"
                )
    # ---------------------------------------------------------------- design (balanced)
    s, As, Cs, Fs = work["s"], work["As"], work["Cs"], work["Fs"]
    W_cols: list[np.ndarray] = []
    M = np.zeros((int(sum(orders)), int(sum(orders))))
    targets = np.zeros((n, k))
    Fstar = np.zeros((n, k))
    pos = 0
    steady = np.zeros(k)
    for i, o in enumerate(orders):
        f = Fs[:, i]
        d_i = delta[pos: pos + o]
        sigma = 1.0 if o == 1 else max(np.linalg.norm(As @ f) / np.linalg.norm(f), 1e-300)
        w = [f]
        for _ in range(o - 1):
            w.append(As @ w[-1] / sigma)
        a_t = np.poly(d_i / sigma)[1:][::-1]  # a_t[j]: coefficient of t^j, monic t^o
        tgt = As @ w[-1] + sigma * sum(a_t[j] * w[j] for j in range(o))
        targets[:, i] = tgt
        Fstar[:, i] = w[-1]
        W_cols += w
        blk = np.zeros((o, o))
        for j in range(o - 1):
            blk[j + 1, j] = sigma
        blk[:, o - 1] = -sigma * a_t
        M[pos: pos + o, pos: pos + o] = blk
        e0 = np.zeros(o)
        e0[0] = 1.0
        g = np.linalg.solve(np.eye(o) - blk, e0) if discrete else -np.linalg.solve(blk, e0)
        steady[i] = g[o - 1]
        pos += o
    Wt = np.column_stack(W_cols)
    if np.linalg.matrix_rank(Wt) < Wt.shape[1]:
        raise DetectabilityError(
            "the detection spaces of the faults overlap (rank [W_1 .. W_k] < sum of "
            "detection orders): not mutually detectable"
        )
    CF = Cs @ Fstar
    U, sv, Vt = np.linalg.svd(CF)
    CFp = Vt.T @ np.diag(1.0 / sv) @ U[:, :k].T
    L_s = targets @ CFp  # eq. 3-17 / 4-10
    Af = As - L_s @ Cs
    U2 = U[:, k:]
    nw = Wt.shape[1]
    # zero directions at the origin (strain-rate sensing): x0 = (-A)^-1 F u0 (continuous) or
    # (I - A)^-1 F u0 (discrete) with G_F(origin) u0 = 0. span{W, x0} is A_f-invariant and
    # lies in ker C_f, so it is split off exactly, before any rank decision.
    Xz = np.zeros((n, 0))
    dc = work.get("dc")
    if rep.n_origin_zeros and dc is not None and all(o == 1 for o in orders):
        G0, X0 = dc
        _, sv0, V0t = np.linalg.svd(G0)
        Xz = X0 @ V0t[k - rep.n_origin_zeros:].T
    Qw, _ = np.linalg.qr(np.hstack([Wt, Xz]), mode="complete")
    nz0 = Xz.shape[1]
    Qz = Qw[:, nw:nw + nz0]
    Qc = Qw[:, nw + nz0:]
    nw_split = nw + nz0
    A22 = Qc.T @ Af @ Qc
    C2r = U2.T @ Cs
    C22 = C2r @ Qc
    n_obs, Z = observable_split(A22, C22) if C2r.shape[0] else (0, np.eye(n - nw_split))
    # The unobservable part of (A_f, C_f) beyond span(W) must hold the invariant zeros of
    # (A, F, C). On large reduced/identified models a zero that is only approximately at
    # s = 0 can pass SLICOT's default rank test as (weakly) observable; then raise the
    # rank tolerance step by step until the staircase finds the predicted zeros.
    expected_obs = n - nw - rep.fixed_eigenvalues.size  # fixed_eigenvalues include the nz0
    stair_tol = 0.0
    if C2r.shape[0] and n_obs > expected_obs >= 0:
        scale = max(np.linalg.norm(A22, 1), 1e-300)
        for expo in range(14, 5, -1):
            tol_try = 10.0 ** (-expo) * scale
            n_try, Z_try = observable_split(A22, C22, tol=tol_try)
            if n_try < expected_obs:
                break
            n_obs, Z, stair_tol = n_try, Z_try, tol_try
            if n_try == expected_obs:
                break
    if n_obs < expected_obs:
        raise DesignError(
            f"(A_f, C_f) has numerically {n - nw - n_obs} unobservable mode(s) outside the "
            f"detection space, but (A, F, C) has only {rep.fixed_eigenvalues.size} invariant "
            f"zero(s): the invariant-zero gain is too large for the rank decisions "
            f"(cond(C F) = {rep.singular_values_CF[0] / rep.singular_values_CF[-1]:.3g}, "
            f"|C f| / (|C| |f|) = {min(work['cf_ratio']):.2e}); C F is close to rank "
            "deficient (e.g. sensor low-pass filters make the faults nearly of higher "
            "detection order). Design on the model without the output filters, in "
            "continuous time with higher_order=True, or at a lower sample rate"
        )
    Wo = Qc @ Z[:, :n_obs]
    Wu = Qc @ Z[:, n_obs:]
    # deflate weakly observable modes on the stability boundary (PBH test): they are the
    # zeros at s = 0 / z = 1 of reduced models that no LQR weight can move
    n_weak = 0
    if n_obs > max(expected_obs, 0):
        Ao0 = Wo.T @ Af @ Wo
        Co0 = U2.T @ Cs @ Wo
        nAo = np.linalg.norm(Ao0)
        Con = Co0 * (nAo / max(np.linalg.norm(Co0), 1e-300))
        ev0 = np.linalg.eigvals(Ao0)
        cls0 = classify(ev0, discrete, 10 * rep.marginal_tol)
        weak = []
        for lam, c in zip(ev0, cls0):
            if c == "stable":
                continue
            pbh = np.linalg.svd(
                np.vstack([Ao0 - lam * np.eye(n_obs), Con]), compute_uv=False
            )[-1] / max(nAo, 1e-300)
            if pbh < 1e-7:
                weak.append(lam)
        if weak and len(weak) < n_obs:
            weak_arr = np.asarray(weak)

            def _sel(x: complex, _w: np.ndarray = weak_arr) -> bool:
                return bool(np.min(np.abs(_w - x)) <= 1e-6 * max(1.0, abs(x)))

            T_s, U_s, sdim = sla.schur(Ao0.astype(complex), output="complex", sort=_sel)
            if 0 < sdim < n_obs:
                # complex Schur basis -> real orthonormal basis of the same subspaces
                Ur = sla.orth(np.hstack([U_s[:, :sdim].real, U_s[:, :sdim].imag]))
                if Ur.shape[1] == sdim:
                    Uo = sla.null_space(Ur.T)
                    Wu = np.hstack([Wu, Wo @ Ur])
                    Wo = Wo @ Uo
                    n_obs -= sdim
                    n_weak = sdim
    fixed_actual = np.sort_complex(np.concatenate([
        np.linalg.eigvals(Qz.T @ Af @ Qz), np.linalg.eigvals(Wu.T @ Af @ Wu)
    ]).astype(complex))
    # weights
    if Q is None:
        Qs = float(q) * np.eye(n)
        Q_model = (float(q) * np.diag(s**2))
    else:
        Q_model = as_matrix(Q, "Q", (n, n))
        Q_model = 0.5 * (Q_model + Q_model.T)
        if np.min(np.linalg.eigvalsh(Q_model)) < -1e-12 * max(1.0, np.abs(Q_model).max()):
            raise ModelError("Q must be positive semi-definite")
        Qs = Q_model / s[:, None] / s[None, :]
    if R is None:
        # dimensionless default: r times the squared output scale of the balanced model
        R_model = float(r) * float(np.linalg.norm(Cs, 2)) ** 2 * np.eye(p)
    else:
        R_model = as_matrix(R, "R", (p, p))
        R_model = 0.5 * (R_model + R_model.T)
    if q <= 0 or r <= 0:
        raise ModelError(f"q and r must be positive, got q={q}, r={r}")
    riccati_res = 0.0
    if n_obs > 0:
        Ao = Wo.T @ Af @ Wo
        Co = C2r @ Wo
        Qo = Wo.T @ Qs @ Wo
        Ro = U2.T @ R_model @ U2
        if np.min(np.linalg.eigvalsh(Ro)) <= 0:
            raise ModelError("R must be positive definite on the residual complement of C F")
        try:
            Eo, riccati_res = _lqr_dual(Ao, Co, 0.5 * (Qo + Qo.T), Ro, discrete)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise DesignError(
                f"LQR completion (eq. 3-20) failed on the {n_obs}-state observable part of "
                f"(A_f, C_f): {exc}"
            ) from exc
        E_s = Wo @ Eo @ U2.T
        movable = np.sort_complex(np.linalg.eigvals(Ao - Eo @ Co).astype(complex))
    else:
        E_s = np.zeros((n, p))
        movable = np.zeros(0, complex)
    Lp_s = L_s + E_s  # eq. 3-18 / 4-11 (E_s already lies in (I - C F (C F)^+))
    # one step of iterative refinement of the invariance equation: E (I - CF (CF)^+) C F
    # is zero only to roundoff times |E|; remove that residual through (C F)^+ (changes
    # G by a term of the size of the residual, so no eigenvalue moves measurably)
    last = np.cumsum(orders) - 1
    inv_raw = (As - Lp_s @ Cs) @ Wt - Wt @ M
    inv_pre = float(np.linalg.norm(inv_raw) / np.linalg.norm(Wt))
    Lp_s = Lp_s + inv_raw[:, last] @ CFp
    # back to model coordinates: x = diag(s) x_s
    L_inv = s[:, None] * L_s
    E_m = s[:, None] * E_s
    Lp = s[:, None] * Lp_s
    # ---------------------------------------------------------------- verification
    A, C, F = mdl.A, mdl.C, mdl.F
    W_model = s[:, None] * Wt
    G = A - Lp @ C
    inv_model = float(np.linalg.norm(G @ W_model - W_model @ M) / np.linalg.norm(W_model))
    Gs = As - Lp_s @ Cs
    inv_bal = float(np.linalg.norm(Gs @ Wt - Wt @ M) / np.linalg.norm(Wt))
    eig_all = np.linalg.eigvals(Gs)
    mtol = rep.marginal_tol
    # structural zeros at the origin that the staircase left in the "movable" part (weakly
    # observable on big models): no weight moves them, so they are fixed and marginal
    origin = 1.0 if discrete else 0.0
    n_missing = rep.n_origin_zeros - int(np.sum(np.abs(fixed_actual - origin) <= 10 * mtol))
    if n_missing > 0 and movable.size:
        order_near = np.argsort(np.abs(movable - origin))[:n_missing]
        take = [j for j in order_near if abs(movable[j] - origin) <= 10 * mtol]
        if take:
            fixed_actual = np.sort_complex(np.concatenate([fixed_actual, movable[take]]))
            movable = np.delete(movable, take)
            n_weak += len(take)
    mov_cls = classify(movable, discrete, mtol)
    fixed_cls = classify(fixed_actual, discrete, mtol)
    n_origin = rep.n_origin_zeros
    if n_origin and fixed_actual.size:
        origin = 1.0 if discrete else 0.0
        for j in np.argsort(np.abs(fixed_actual - origin))[:n_origin]:
            if fixed_cls[j] == "stable":
                fixed_cls[j] = "marginal"
    # the same eigenvalues seen in the full matrix G (they can differ from the block
    # eigenvalues when G is far from normal): classify each fixed one by the worse of the two
    rank_cls = {"stable": 0, "marginal": 1, "unstable": 2}
    used = np.zeros(eig_all.size, bool)
    for j, z in enumerate(fixed_actual):
        d = np.abs(eig_all - z)
        d[used] = np.inf
        jj = int(np.argmin(d))
        used[jj] = True
        c_full = classify(eig_all[jj:jj + 1], discrete, mtol)[0]
        if rank_cls[c_full] > rank_cls[fixed_cls[j]]:
            fixed_cls[j] = c_full
    expected = np.concatenate([delta.astype(complex), fixed_actual, movable])
    consistency = match_count(expected, eig_all, 1e-4)
    n_bad_full = int(np.sum(np.array(classify(eig_all, discrete, mtol)) != "stable"))
    max_mov = stability_margin(movable, discrete)
    if any(c != "stable" for c in mov_cls):
        raise DesignError(
            f"the LQR completion left movable eigenvalue(s) not strictly stable "
            f"(max {'|z|' if discrete else 'Re'} = {max_mov:.4g}); change Q, R"
        )
    n_zero_match = match_count(fixed_actual, rep.fixed_eigenvalues, 1e-5)
    # ---------------------------------------------------------------- systems
    P_res = np.diag(1.0 / steady) @ CFp  # in balanced coords CF is coordinate-free
    Bf = mdl.Bk - Lp @ mdl.Dk
    n_known = len(lay.known)
    in_labels = [lay.input_labels[i] for i in lay.known] + list(lay.output_labels)
    Bfilt = np.hstack([Bf, Lp])
    Cfilt = -C
    Dfilt = np.hstack([-mdl.Dk, np.eye(p)])
    states = [f"xhat_{lab}" for lab in mdl.state_labels]
    dtarg = sys.dt if discrete else 0
    filt = control.ss(
        G, Bfilt, Cfilt, Dfilt, dtarg, inputs=in_labels,
        outputs=[f"r{j + 1}" for j in range(p)], states=states, name="beard_jones_residual",
    )
    mon_idx = [i for i, f in enumerate(flist) if f.monitored]
    Cm = np.zeros((len(mon_idx), n))
    Dm = np.zeros((len(mon_idx), n_known + p))
    for row, i in enumerate(mon_idx):
        f = flist[i]
        if f.augmented:
            d_i = delta[int(sum(orders[:i]))]
            a = f.alpha
            c = (1.0 - d_i) / (a - d_i) if discrete else d_i / (d_i - a)
            Cm[row, f.mu_state] = c
        else:
            Cm[row] = P_res[i] @ Cfilt
            Dm[row] = P_res[i] @ Dfilt
    mon = control.ss(
        G, Bfilt, Cm, Dm, dtarg, inputs=in_labels,
        outputs=[f"f{j + 1}" for j in range(len(mon_idx))], states=states,
        name="beard_jones_monitor",
    )
    design_model = control.ss(
        A, np.hstack([mdl.Bk, F]), C, np.hstack([mdl.Dk, np.zeros((p, k))]), dtarg,
        inputs=[lay.input_labels[i] for i in lay.known] + [f"fault_{nm}" for nm in names_all],
        outputs=list(lay.output_labels), states=list(mdl.state_labels), name="bj_design_model",
    )
    elapsed = time.perf_counter() - t0
    info: dict[str, Any] = {
        "equations": "L eq. 3-17/4-10, L' eq. 3-18/4-11, E by LQR eq. 3-19/3-20 (4-12/4-13)",
        "invariance_residual": inv_model,
        "invariance_residual_balanced": inv_bal,
        "invariance_residual_before_refinement": inv_pre,
        "max_movable": max_mov,
        "max_fixed": stability_margin(fixed_actual, discrete),
        "n_movable": int(n_obs),
        "n_fixed": int(fixed_actual.size),
        "n_detection": int(delta.size),
        "fixed_match_invariant_zeros": int(n_zero_match),
        "eigenvalue_bookkeeping": f"{consistency}/{n}",
        "riccati_residual": riccati_res,
        "staircase_tol": stair_tol,
        "weak_modes_deflated": int(n_weak),
        "origin_zero_directions_split": int(nz0),
        "gain_norm": float(np.linalg.norm(Lp, 2)),
        "cond_CF": float(sv[0] / sv[-1]),
        "balancing_scale_range": float(np.max(s) / np.min(s)),
        "steady_gain_per_fault": [float(v) for v in steady],
        "design_time_s": elapsed,
        "augmented_faults": [f.name for f in flist if f.augmented],
        "known_inputs": [lay.input_labels[i] for i in lay.known],
        "disturbance": lay.disturbance,
        "default_eigenvalues": eigenvalues is None,
    }
    norm_scale = np.linalg.norm(As) + np.linalg.norm(Lp_s) * np.linalg.norm(Cs)
    info["invariance_residual_normalized"] = float(
        np.linalg.norm(Gs @ Wt - Wt @ M) / (norm_scale * np.linalg.norm(Wt))
    )
    info["n_not_stable_eigenvalues"] = n_bad_full
    if n_bad_full > fixed_cls.count("marginal") + fixed_cls.count("unstable"):
        info["warning_eigenvalues"] = (
            f"{n_bad_full} eigenvalue(s) of the full A - L'C are not strictly stable, "
            f"more than the {fixed_cls.count('marginal')} marginal fixed ones: G is far from "
            "normal (bookkeeping " + info["eigenvalue_bookkeeping"] + ")"
        )
    if n_zero_match != fixed_actual.size or fixed_actual.size != rep.fixed_eigenvalues.size:
        info["warning"] = (
            f"{fixed_actual.size} unobservable eigenvalue(s) in the design, "
            f"{rep.fixed_eigenvalues.size} invariant zero(s) predicted, {n_zero_match} matched"
        )
    rep.info = info
    return BeardJonesFilter(
        gain=Lp, invariant_zero_gain=L_inv, completion_gain=E_m, fault_directions=F,
        fault_names=[names_all[i] for i in mon_idx], all_fault_names=list(names_all),
        detection_eigenvalues=delta, fixed_eigenvalues=fixed_actual,
        fixed_classification=fixed_cls, movable_eigenvalues=movable, projection=P_res,
        filter=filt, monitor=mon, design_model=design_model, analysis=rep,
        Q=Q_model, R=R_model,
        alpha={f.name: float(f.alpha) for f in flist if f.augmented}, info=info,
    )


def _bal(A: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = balance_scaling(A)
    return (A * s[None, :]) / s[:, None], C * s[None, :]


# --------------------------------------------------------------------------- dedicated bank
@dataclass
class DedicatedFilterBank:
    """A bank of Beard-Jones filters, one per monitored fault, each blind to the others.

    ``filters[i]`` is a Beard-Jones filter (:func:`design_beard_jones`) whose design
    directions are every fault *except* ``i`` (mu-augmented for feed-through as usual), so
    the residual of each other fault ``j`` stays in ``span C F_j`` for any waveform.
    Row ``i`` of :attr:`projections` is a unit vector orthogonal to those output
    directions: ``f_i = p_i' r_i`` is exactly blind to the other faults and sees fault
    ``i``. Within the orthogonal complement ``p_i`` maximises the H2 signal-to-noise
    ratio (white fault ``i`` against the sensor-noise covariance).

    Unlike a single filter, ``f_i`` is *not* a fault-size estimate: it is a projected
    residual in sensor units, meant for an energy (RMS) evaluation. Its gain from the
    sensors does not contain the ``1 / |d_i|`` inversion of the appended fault state, which
    is what makes ``mu_hat`` of a single filter noise-dominated on models whose fault
    feed-through ``d_i`` is small (identified models with anti-aliasing filters).

    Attributes
    ----------
    filters : list of BeardJonesFilter
    projections : ndarray (k, p)
    monitor : control.StateSpace
        (known inputs, sensors) -> ``f1..fk`` (block-diagonal: ``k`` filters).
    fault_names : list of str
    noise_h2, fault_h2, snr : ndarray (k,)
        H2 norm of ``f_i`` from sensor noise (covariance ``noise_covariance``; discrete:
        per-sample variance) and from a unit white fault ``i``, and their ratio.
        Continuous filters: the direct noise term is counted as ``noise_covariance``
        (per rad/s), i.e. a heuristic.
    cross_h2 : ndarray (k, k)
        H2 norm of ``f_i`` from unit white fault ``j`` (off-diagonal: round-off level).
    noise_covariance : ndarray (p, p)
    info : dict
    """

    filters: list[BeardJonesFilter]
    projections: np.ndarray
    monitor: control.StateSpace
    fault_names: list[str]
    noise_h2: np.ndarray
    fault_h2: np.ndarray
    snr: np.ndarray
    cross_h2: np.ndarray
    noise_covariance: np.ndarray
    info: dict[str, Any]

    @property
    def dt(self) -> float | None:
        return self.monitor.dt if is_discrete(self.monitor) else None

    @property
    def input_labels(self) -> list[str]:
        return list(self.monitor.input_labels)

    def summary(self) -> dict[str, Any]:
        """JSON-safe description of the bank."""
        return {
            "type": "beard_jones_dedicated",
            "discrete": is_discrete(self.monitor),
            "dt": self.dt,
            "n_states": int(self.monitor.nstates),
            "fault_names": list(self.fault_names),
            "projections": self.projections.tolist(),
            "noise_h2": self.noise_h2.tolist(),
            "fault_h2": self.fault_h2.tolist(),
            "snr": self.snr.tolist(),
            "monitor_inputs": list(self.monitor.input_labels),
            "monitor_outputs": list(self.monitor.output_labels),
            "filters": [f.summary() for f in self.filters],
            "info": _json_safe(self.info),
        }

    def __repr__(self) -> str:
        dom = f"dt={self.dt:g}" if self.dt else "continuous"
        return (
            f"DedicatedFilterBank({dom}, states={self.monitor.nstates}, "
            f"faults={self.fault_names}, snr={[float(f'{v:.3g}') for v in self.snr]})"
        )


def _gram(A: np.ndarray, BBt: np.ndarray, discrete: bool) -> np.ndarray:
    if discrete:
        return sla.solve_discrete_lyapunov(A, BBt)
    return sla.solve_continuous_lyapunov(A, -BBt)


def design_dedicated_bank(
    sys: control.StateSpace,
    faults: Any,
    eigenvalues: Sequence[float] | np.ndarray | None = None,
    *,
    noise_rms: Any = None,
    noise_covariance: Any = None,
    names: Sequence[str] | None = None,
    **kwargs: Any,
) -> DedicatedFilterBank:
    """Dedicated bank of Beard-Jones filters: filter ``i`` is blind to every other fault.

    For each monitored fault ``i`` a Beard-Jones filter is designed (same options as
    :func:`design_beard_jones`, passed through ``kwargs``: ``alpha``, ``augment``,
    ``Q``/``R``/``q``/``r``, ``disturbance``, ...) with the *other* faults as directions;
    its residual is projected on the unit vector ``p_i`` orthogonal to their output
    directions ``C F_others`` that maximises the H2 ratio (white fault ``i``) / (sensor
    noise). Needs ``k - 1 < p`` (one residual direction left per filter).

    When to use: a single Beard-Jones filter confines *every* fault, so with feed-through
    the appended state ``mu_i`` is read through its output direction ``d_i``; when ``d_i``
    is small (identified discrete models with anti-aliasing filters: ``|d_i|`` ~ 0.05)
    ``mu_hat`` amplifies sensor noise by ~ ``1 / |d_i|`` at all frequencies. The dedicated
    bank only needs each fault to be *decoupled* from the others, so fault ``i``'s own
    (resonant, in-band) response is used instead. See ``docs/notes/bj-noise.md``.

    Parameters
    ----------
    sys, faults, eigenvalues, names
        As :func:`design_beard_jones`; ``eigenvalues`` (one per fault, in the order of
        ``faults``) are handed to each filter for its directions (they are unobservable in
        ``f_i``: any stable choice gives the same ``f_i`` up to round-off).
    noise_rms : float or sequence, optional
        Sensor-noise RMS per output (per-sample standard deviation in discrete time).
    noise_covariance : array_like (p, p), optional
        Sensor-noise covariance (overrides ``noise_rms``). Default: identity.

    Returns
    -------
    DedicatedFilterBank
    """
    sys = check_statespace(sys)
    discrete = is_discrete(sys)
    lay = _Layout(sys, kwargs.get("disturbance", "known"))
    flist = _parse_faults(sys, faults, lay, names)
    k, p = len(flist), sys.noutputs
    if k < 2:
        raise ModelError("a dedicated bank needs at least two faults; use design_beard_jones")
    if any(f.kind == "disturbance" for f in flist):
        raise ModelError("disturbance directions are not monitored faults in a dedicated bank")
    if k - 1 >= p:
        raise DetectabilityError(
            f"{k} faults with {p} outputs: each filter confines {k - 1} fault(s) and needs "
            "one output direction left (k - 1 < p)"
        )
    if noise_covariance is not None:
        Sig = as_matrix(noise_covariance, "noise_covariance", (p, p))
        Sig = 0.5 * (Sig + Sig.T)
    elif noise_rms is not None:
        v = np.broadcast_to(np.asarray(noise_rms, float).ravel(), (p,))
        if not np.all(np.isfinite(v)) or np.any(v < 0):
            raise ModelError("noise_rms must be finite and non-negative")
        Sig = np.diag(v**2)
    else:
        Sig = np.eye(p)
    if np.min(np.linalg.eigvalsh(Sig)) <= 0:
        raise ModelError("the sensor-noise covariance must be positive definite")
    if eigenvalues is not None:
        ev = np.asarray(eigenvalues, float).ravel()
        if ev.size != k:
            raise ModelError(f"eigenvalues: one per fault ({k}), got {ev.size}")
    fault_specs = list(faults) if not isinstance(faults, np.ndarray) else [
        faults[:, j] for j in range(faults.shape[1])]
    if len(fault_specs) != k:  # an n x k matrix or a FaultMode: address faults by vector
        fault_specs = [{"direction": f.b, "output": f.d, "name": f.name} for f in flist]
    A0 = np.asarray(sys.A, float)
    C0 = np.asarray(sys.C, float)
    n0 = A0.shape[0]
    try:
        eig_plant = np.linalg.eigvals(A0)
        plant_stable = bool(np.all(np.abs(eig_plant) < 1.0) if discrete
                            else np.all(eig_plant.real < 0.0))
    except np.linalg.LinAlgError:  # pragma: no cover - check_statespace guarantees finite
        plant_stable = False
    filters: list[BeardJonesFilter] = []
    P = np.zeros((k, p))
    blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    gains: list[np.ndarray] = []
    for i in range(k):
        others = [j for j in range(k) if j != i]
        ev_i = None if eigenvalues is None else [float(ev[j]) for j in others]
        bj = design_beard_jones(
            sys, [fault_specs[j] for j in others], ev_i,
            names=[flist[j].name for j in others], **kwargs
        )
        dm = bj.design_model
        Cd = np.asarray(dm.C, float)
        CF = Cd @ np.asarray(bj.fault_directions, float)
        U, sv, _ = np.linalg.svd(CF)
        rnk = int(np.sum(sv > 1e-12 * max(sv[0], 1e-300)))
        U2 = U[:, rnk:]
        if U2.shape[1] == 0:
            raise DetectabilityError(
                f"filter for {flist[i].name!r}: the other faults span all {p} outputs"
            )
        G = np.asarray(bj.filter.A, float)
        ycols = [bj.filter.input_labels.index(lab) for lab in lay.output_labels]
        Ly = np.asarray(bj.filter.B, float)[:, ycols]
        Cf = np.asarray(bj.filter.C, float)
        Dy = np.asarray(bj.filter.D, float)[:, ycols]
        g_stable = stability_margin(np.linalg.eigvals(G), discrete) < (1.0 if discrete else 0.0)
        # fault i -> residual (plant + filter in series; the filter's known inputs cancel)
        f = flist[i]
        As = np.block([[A0, np.zeros((n0, G.shape[0]))], [Ly @ C0, G]])
        bs = np.concatenate([f.b, Ly @ f.d])[:, None]
        Cs = np.hstack([Dy @ C0, Cf])
        ds = (Dy @ f.d)[:, None]
        c = None
        if plant_stable and g_stable:  # marginal fixed eigenvalues: no finite H2 norm
            try:
                Xn = _gram(G, Ly @ Sig @ Ly.T, discrete)
                Sn = Cf @ Xn @ Cf.T + Dy @ Sig @ Dy.T
                Xf = _gram(As, bs @ bs.T, discrete)
                Sf = Cs @ Xf @ Cs.T + (ds @ ds.T if discrete else 0.0)
                w, V = sla.eigh(U2.T @ Sf @ U2, U2.T @ Sn @ U2)
                c = V[:, -1]
            except (np.linalg.LinAlgError, ValueError):
                c = None
        if c is None or not np.all(np.isfinite(c)):
            # no finite H2 norms (marginal plant or filter): the complement direction that
            # sees fault i's first Markov parameter (C b_i, or d_i) best
            v = U2.T @ (C0 @ f.b + f.d)
            c = v if np.linalg.norm(v) > 0 else np.eye(U2.shape[1])[0]
        pi = U2 @ c
        pi = pi / np.linalg.norm(pi)
        if pi[int(np.argmax(np.abs(pi)))] < 0:
            pi = -pi
        P[i] = pi
        filters.append(bj)
        blocks.append((G, np.asarray(bj.filter.B, float), pi[None, :] @ Cf,
                       pi[None, :] @ np.asarray(bj.filter.D, float)))
        gains.append(Ly)
    # monitor: block diagonal
    in_labels = list(filters[0].filter.input_labels)
    for bj in filters[1:]:
        if list(bj.filter.input_labels) != in_labels:  # pragma: no cover - same sys, same kwargs
            raise DesignError("the filters of the bank have different inputs")
    Am = sla.block_diag(*[b[0] for b in blocks])
    Bm = np.vstack([b[1] for b in blocks])
    Cm = sla.block_diag(*[b[2] for b in blocks])
    Dm = np.vstack([b[3] for b in blocks])
    states = [f"b{i + 1}_{lab}" for i, bj in enumerate(filters)
              for lab in bj.filter.state_labels]
    mon = control.ss(
        Am, Bm, Cm, Dm, sys.dt if discrete else 0, inputs=in_labels,
        outputs=[f"f{i + 1}" for i in range(k)], states=states,
        name="beard_jones_dedicated_monitor",
    )
    # H2 bookkeeping of the finished monitor (noise, each fault)
    ycols = [in_labels.index(lab) for lab in lay.output_labels]
    By = Bm[:, ycols]
    Dyy = Dm[:, ycols]
    mon_stable = stability_margin(np.linalg.eigvals(Am), discrete) < (1.0 if discrete else 0.0)
    noise_h2 = np.full(k, np.inf)
    if mon_stable:
        Xn = _gram(Am, By @ Sig @ By.T, discrete)
        noise_h2 = np.sqrt(np.maximum(np.diag(Cm @ Xn @ Cm.T + Dyy @ Sig @ Dyy.T), 0.0))
    cross = np.full((k, k), np.nan)
    if plant_stable and mon_stable:
        nm = Am.shape[0]
        Ab = np.block([[A0, np.zeros((n0, nm))], [By @ C0, Am]])
        Cb = np.hstack([Dyy @ C0, Cm])
        for j, f in enumerate(flist):
            bj_ = np.concatenate([f.b, By @ f.d])[:, None]
            dj = (Dyy @ f.d)[:, None]
            X = _gram(Ab, bj_ @ bj_.T, discrete)
            S = Cb @ X @ Cb.T + (dj @ dj.T if discrete else 0.0)
            cross[:, j] = np.sqrt(np.maximum(np.diag(S), 0.0))
    fault_h2 = np.diag(cross).copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        snr = fault_h2 / noise_h2
    info: dict[str, Any] = {
        "scheme": "dedicated (filter i designed on every fault except i)",
        "max_filter_eigenvalue": float(stability_margin(np.linalg.eigvals(Am), discrete)),
        "invariance_residual": [float(bj.info["invariance_residual"]) for bj in filters],
        "augmented_faults": [list(bj.info["augmented_faults"]) for bj in filters],
        "cross_h2_max_ratio": float(np.nanmax(
            (cross - np.diag(np.diag(cross))) / np.maximum(np.diag(cross)[:, None], 1e-300)
        )) if plant_stable and mon_stable else None,
    }
    return DedicatedFilterBank(
        filters=filters, projections=P, monitor=mon, fault_names=[f.name for f in flist],
        noise_h2=noise_h2, fault_h2=fault_h2, snr=snr, cross_h2=cross, noise_covariance=Sig,
        info=info,
    )
