"""The parity residual generator ``W = Z S^{-1}`` (eq. 2-6..2-8): :class:`ParityGenerator`
and :func:`design_parity` as named steps (arguments; design model; known and decoupled
inputs; relative degrees and orders; inversion; zero classification; target, washout and
verification; assembly). The realisation is described in :mod:`ftavc.fdi.parity`."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from .._validation import as_vector, check_positive, check_statespace, is_discrete
from ..exceptions import DesignError, ModelError
from ..lti import classify, sample_time, stability
from ..lti.interconnect import label_indices
from ..models.signals import input_indices, output_indices
from ..modes import FaultMode
from ._linalg import balance_scaling, gap_rank, invariant_zeros
from .parity_blocks import (
    _assemble_monitor,
    _check_property,
    _column_relative_degree,
    _diag,
    _first_order,
    _fmt,
    _highpass,
    _monitor_order,
    _poly_of_matrix,
    _washout,
)
from .parity_loop import _ss, closed_loop, simulate_lti

DC_ZERO_POLICIES = ("washout", "marginal", "error")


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

    def internal_form(self, model: control.StateSpace | None = None, known: bool = False
                      ) -> control.StateSpace:
        """Fault-to-residual internal form (FaultDetectionTools' ``R``).

        Default: the design's ``W [S, S_dec]`` (eq. 2-7), inputs ``fault_<name>`` per
        monitored fault then ``decoupled_<name>``, outputs ``f1..fk``: ``Z`` on the
        fault block, zero on the decoupled one. With ``model`` (known inputs plus fault
        inputs, e.g. :func:`ftavc.fdi.protocols.with_fault_inputs` of the plant):
        :attr:`monitor` driven by it (:func:`ftavc.fdi.protocols.fault_to_residual`).
        """
        from .protocols import fault_to_residual

        if model is not None:
            return fault_to_residual(self.monitor, model, known=known)
        if known:
            raise ModelError("internal_form(known=True) needs the plant (model=...)")
        S, Sd = self.fault_transfer, self.decoupled_transfer
        if Sd is not None:  # S and S_dec share A and C (columns of one model, step 5)
            S = control.ss(S.A, np.hstack([np.asarray(S.B), np.asarray(Sd.B)]), S.C,
                           np.hstack([np.asarray(S.D), np.asarray(Sd.D)]), S.dt)
        R = self.generator * S
        ins = [f"fault_{n}" for n in self.fault_names] + [f"decoupled_{n}"
                                                         for n in self.decoupled]
        return control.ss(R.A, R.B, R.C, R.D, self.monitor.dt, inputs=ins,
                          outputs=list(self.monitor.output_labels), name="internal_form")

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
    A, Bs, C, Ds, model = _columns(base, labels["fault"] + dec, known, sys, dt)
    rho, ords = _orders(A, Bs, C, Ds, order, k, names)
    # decoupled columns get a target too (its rows are dropped); use the fastest tau
    a_all = np.concatenate([1.0 / tau, np.full(q - k, 1.0 / tau.min())])
    inv = _invert(A, Bs, C, Ds, rho, a_all, dt, names)
    zeros = _classify_zeros(A, Bs, C, Ds, inv, dt, boundary_tol, dc_zeros, names)
    Wk = _with_extra_orders(inv, a_all, ords, rho, k, dt)
    tw, marginal = _dc_policy(zeros["dc"], dc_zeros, tau, washout_time_constant)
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
    return _monitor_order(in_labels, known, u_labels)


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


def _columns(base, cols_labels, known, sys, dt):
    """The state-space data of ``S`` (the fault and decoupled columns) and the model ``M``
    of the known inputs (eq. 2-6)."""
    in_labels = list(base.input_labels)
    A, Bb, C, Db = (np.asarray(x, float) for x in (base.A, base.B, base.C, base.D))
    cols = [in_labels.index(lab) for lab in cols_labels]
    kidx = [in_labels.index(lab) for lab in known]
    model = _ss(A, Bb[:, kidx], C, Db[:, kidx], dt, known, list(sys.output_labels), "M")
    return A, Bb[:, cols], C, Db[:, cols], model


def _with_extra_orders(inv, a_all, ords, rho, k: int, dt) -> control.StateSpace:
    """``W`` in series with the extra first-order filters for target orders above the
    relative degree; the rows of the monitored faults only."""
    W = _ss(inv["Aw"], inv["Bw"], inv["Cw"], inv["Dw"], dt)
    extra = [_first_order(a_all[j], dt, int(ords[j] - rho[j])) for j in range(len(rho))]
    return control.series(W, _diag(extra, dt))[list(range(k)), :]


def _dc_policy(dc, dc_zeros: str, tau, washout_time_constant):
    """Washout time constant (``"washout"``) or the marginal poles kept (``"marginal"``)."""
    if dc.size and dc_zeros == "washout":
        tw = 20.0 * float(tau.max()) if washout_time_constant is None else float(
            washout_time_constant)
        check_positive(tw, "washout_time_constant")
        return tw, np.zeros(0, complex)
    if dc.size:
        return None, np.sort_complex(np.asarray(dc, complex))
    return None, np.zeros(0, complex)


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


