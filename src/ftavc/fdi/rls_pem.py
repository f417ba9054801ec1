"""Recursive prediction-error estimation of all modes of eq. 6-5 (Chapter VI, "20 parameters").

The dissertation estimates "20 parameters" with eq. 6-8 on the partial-fraction model
eq. 6-5 whose numerators ``sigma_n(x_i) sigma_n(x_j)`` are known from the transducer
positions. With three sensors the per-mode regression of :mod:`ftavc.fdi.rls` cannot
separate more than three modes (``C^+ y`` needs ``rank C >= N``). Summed over all modes
with the numerators fixed, the output

.. math::

    \\hat y(t) = \\sum_{n=1}^{N} c_n\\, s^k q_n,\\qquad
    q_n = \\frac{b_n^T u}{s^2 + a_n s + \\omega_n^2},
    \\qquad a_n = 2\\zeta_n\\omega_n,\\quad a_{n+1} := \\omega_n^2          (6-5)

is *nonlinear* in ``theta = (a_1, omega_1^2, ..., a_N, omega_N^2)`` (``2 N`` parameters:
20 for 10 modes). :class:`PartialFractionRLS` is therefore a recursive prediction-error
method (Ljung's RPEM, output-error predictor): eq. 6-8 with the *regression vector of
eq. 6-7 replaced by the predictor's sensitivity* ``psi = d y_hat / d theta``,

.. math::

    \\dot{\\hat\\theta} = P \\psi e,\\quad e = y - \\hat y(\\hat\\theta),\\quad
    \\dot P = \\alpha P - P \\psi \\psi^T P                                     (6-8)

(``psi`` is ``2N x ny``: three sensors give three equations per instant). The
sensitivities come from filtering through the *current* modal filters:
``d q_n / d a_n = -s q_n / D_n(s)``, ``d q_n / d omega_n^2 = -q_n / D_n(s)``.

**Discretisation.** At the record's ``dt`` the inputs are interpolated per channel
(first- or zero-order hold, as in :mod:`ftavc.fdi.rls`) and each modal filter is
discretised *exactly* for that hold from the closed-form ``e^{F dt}`` of
``F = [[0, 1], [-omega_n^2, -a_n]]``; the sensitivity states obey the derivative of that
discrete recursion with respect to ``(a_n, omega_n^2)`` (central differences of the
closed form, relative step 1e-6), so ``psi`` is the exact gradient of the discrete
predictor for frozen parameters (the usual RPEM approximation). Eq. 6-8 is integrated
over each interval with ``P`` in information form, ``R_{k+1} = e^{-alpha dt} R_k +
dt psi psi^T`` (the rectangle rule of ``R' = -alpha R + psi psi^T``; ``alpha`` has the
meaning of :class:`~ftavc.fdi.rls.ContinuousRLS`). Estimates are projected into a
stability region (``0 < zeta_n < 0.5``-ish bounds and ``omega_n`` within a factor 2 of
nominal: Ljung's projection, counted in ``info["projections"]``) so that the predictor
never diverges. The hot loop is one numba kernel.

Parameters are normalised (``a_n / omega_{n,0}``, ``omega_n^2 / omega_{n,0}^2``) and the
prediction error per sensor by that sensor's RMS over the first ``scale_window``
seconds. The identifiability of the record is checked by the *data-only* information
matrix (eigenvalue gap against the largest): no excitation, or a mode the inputs do not
reach, raises :class:`~ftavc.exceptions.DesignError` (or is reported with
``on_unidentifiable="report"``).

**Incremental interface.** As :meth:`ftavc.fdi.rls.ContinuousRLS.start`:
:meth:`PartialFractionRLS.start` returns a :class:`PEMStream` that takes the record in
chunks of any length (``update``; ``snapshot`` / ``restore`` for an automaton that
recomputes a chunk); :meth:`PartialFractionRLS.run` is one such chunk, so the two agree
(``tests/test_rls_pem.py``: chunks of 1..4096 samples, relative 1e-9).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass

import numba
import numpy as np

from .._validation import check_positive
from ..exceptions import DesignError, ModelError
from .rls import HOLDS
from .rls_model import (
    ModalNumerators,
    RLSResult,
    check_numerators,
    hold_matrices,
    input_columns,
    signal_matrix,
)

__all__ = ["PEMStream", "PartialFractionModel", "PartialFractionRLS"]

REL_STEP = 1e-6
"""Relative step of the central differences that give the sensitivity recursion."""

IDENTIFIABILITY_GAP = 1e-8
"""Smallest eigenvalue of the data-only information matrix relative to its largest below
which a parameter direction counts as not identified from the record."""

MAX_REL_STD = (0.5, 0.01)
"""Largest predicted standard deviation of ``a_n`` (relative to its nominal value) and of
the frequency ``omega_n`` (relative) for the record to count as identifying them."""

PROJECTION = ((1e-4, 1.0), (0.25, 4.0))
"""Bounds of the normalised estimates: ``a_n / omega_{n,0}`` (``2 zeta``) and
``omega_n^2 / omega_{n,0}^2`` (frequency within a factor 2)."""


# --------------------------------------------------------------------------- model
@dataclass(frozen=True)
class PartialFractionModel(ModalNumerators):
    """Known numerators of eq. 6-5 for all ``N`` estimated modes, and known remainder.

    ``y = sensor_residues @ s^k q`` with ``q_n'' + a_n q_n' + omega_n^2 q_n =
    input_residues[n] @ u`` (``k = 1`` strain-rate, ``0`` strain sensing). Unlike
    :class:`~ftavc.fdi.rls.ModalRegressionModel` no rank condition on the sensors.
    """

    def __post_init__(self) -> None:
        C, B, a, w2 = check_numerators(self)
        for name, val in (("sensor_residues", C), ("input_residues", B), ("nominal_a", a),
                          ("nominal_w2", w2)):
            object.__setattr__(self, name, val)

    @classmethod
    def from_beam(cls, beam, n_modes: int | None = None,
                  inputs: tuple[str, ...] | list[str] | None = None) -> PartialFractionModel:
        """Numerators of the first ``n_modes`` modes of a :class:`~ftavc.models.PiezoBeam`
        (its mode shapes at the patches); the other modes become known dynamics."""
        if not (hasattr(beam, "modal_statespace") and hasattr(beam, "eigen")):
            raise ModelError(f"model must be a PiezoBeam, got {type(beam).__name__}")
        N = int(beam.n_modes)
        ne = N if n_modes is None else int(n_modes)
        if not 1 <= ne <= N:
            raise ModelError(f"n_modes = {n_modes}: the model has {N} modes (1..{N} can be "
                             "estimated; build the beam with more modes)")
        msys = beam.modal_statespace()
        names, cols = input_columns(msys, inputs)
        A, B, C = (np.asarray(m, float) for m in (msys.A, msys.B, msys.C))
        Cm = C[:, N:] if beam.sensing == "strain_rate" else C[:, :N]
        w, _ = beam.eigen()
        z = np.asarray(beam.damping_ratios, float)
        residual = None
        if ne < N:
            sel = np.concatenate([np.arange(ne, N), N + np.arange(ne, N)])
            residual = (A[np.ix_(sel, sel)], B[sel][:, cols], C[:, sel])
        return cls(Cm[:, :ne].copy(), B[N:, cols][:ne].copy(), 2 * z[:ne] * w[:ne],
                   w[:ne] ** 2, tuple(names), tuple(msys.output_labels), beam.sensing,
                   residual)

    @property
    def n_modes(self) -> int:
        return int(self.sensor_residues.shape[1])


# --------------------------------------------------------------------------- kernel
@numba.njit(cache=True, nogil=True)
def _disc(a: float, b: float, h: float, out: np.ndarray) -> None:
    """Exact FOH discretisation of ``q'' + a q' + b q = w`` over ``h``:
    ``x+ = Phi x + G0 w + G1 w'`` with ``x = [q, q']``; ``out = [Phi (4), G0 (2), G1 (2)]``."""
    sg = 0.5 * a
    wd2 = b - sg * sg
    e = np.exp(-sg * h)
    if wd2 > 1e-12 * b:
        wd = np.sqrt(wd2)
        c = e * np.cos(wd * h)
        s = e * np.sin(wd * h) / wd
    elif wd2 < -1e-12 * b:
        wd = np.sqrt(-wd2)
        c = e * np.cosh(wd * h)
        s = e * np.sinh(wd * h) / wd
    else:
        c = e
        s = e * h
    out[0] = c + sg * s
    out[1] = s
    out[2] = -b * s
    out[3] = c - sg * s
    g00 = (1.0 - c - sg * s) / b
    out[4] = g00
    out[5] = s
    out[6] = (h - a * g00 - s) / b
    out[7] = g00


@numba.njit(cache=True, nogil=True)
def _rls_step(P, Rdata, th, psi, e, h, lam):
    """Eq. 6-8 over one interval in information form: ``R+ = lam R + h psi psi^T``
    (forgetting, then one rank-one update per sensor on ``P = R^-1``), then
    ``theta+ = theta + h P+ psi e``."""
    p, ny = psi.shape
    g = np.zeros(p)
    for r in range(p):
        for c in range(p):
            P[r, c] /= lam
            Rdata[r, c] *= lam
    for i in range(ny):
        den = 1.0 / h
        for r in range(p):
            acc = 0.0
            for c in range(p):
                acc += P[r, c] * psi[c, i]
            g[r] = acc
            den += psi[r, i] * acc
        for r in range(p):
            for c in range(p):
                P[r, c] -= g[r] * g[c] / den
                Rdata[r, c] += h * psi[r, i] * psi[c, i]
    for r in range(p):
        acc = 0.0
        for c in range(p):
            for i in range(ny):
                acc += P[r, c] * psi[c, i] * e[i]
        th[r] += h * acc


@numba.njit(cache=True, nogil=True)
def _propagate(th, wref, h, rel_step, x, Sa, Sb, wk, dwk):
    """Modal filters and their parameter derivatives from ``t_k`` to ``t_k+1`` with the
    current (frozen) parameters: ``x+ = Phi x + G0 w + G1 w'`` and ``S+ = Phi S +
    dPhi x + dG0 w + dG1 w'`` (the derivative of the exact discrete recursion; central
    differences of the closed form :func:`_disc`)."""
    D0 = np.zeros(8)
    Dp = np.zeros(8)
    Dm = np.zeros(8)
    dD = np.zeros((2, 8))
    for n in range(x.shape[0]):
        a = th[2 * n] * wref[n]
        b = th[2 * n + 1] * wref[n] * wref[n]
        _disc(a, b, h, D0)
        for which in range(2):
            step = rel_step * wref[n] ** (which + 1)
            if which == 0:
                _disc(a + step, b, h, Dp)
                _disc(a - step, b, h, Dm)
            else:
                _disc(a, b + step, h, Dp)
                _disc(a, b - step, h, Dm)
            for j in range(8):
                dD[which, j] = (Dp[j] - Dm[j]) / (2 * step)
        x0, x1, u0, u1 = x[n, 0], x[n, 1], wk[n], dwk[n]
        for which in range(2):
            S = Sa if which == 0 else Sb
            s0, s1 = S[n, 0], S[n, 1]
            S[n, 0] = (D0[0] * s0 + D0[1] * s1 + dD[which, 0] * x0 + dD[which, 1] * x1
                       + dD[which, 4] * u0 + dD[which, 6] * u1)
            S[n, 1] = (D0[2] * s0 + D0[3] * s1 + dD[which, 2] * x0 + dD[which, 3] * x1
                       + dD[which, 5] * u0 + dD[which, 7] * u1)
        x[n, 0] = D0[0] * x0 + D0[1] * x1 + D0[4] * u0 + D0[6] * u1
        x[n, 1] = D0[2] * x0 + D0[3] * x1 + D0[5] * u0 + D0[7] * u1


@numba.njit(cache=True, nogil=True)
def _pem_kernel(y, w, dw, cres, wref, alpha, h, rel_step, lo, hi, deriv,
                th, P, Rdata, x, Sa, Sb, sums, theta_out, pblk_out, ms_out, yhat_out):
    """The RPEM recursion (eq. 6-8 with the predictor sensitivity as regressor) over one
    block of samples; the state (``th``, ``P``, ``Rdata``, filter states ``x``, ``Sa``,
    ``Sb``, ``sums = [s_e, s_w]``) is updated in place, and the filters are propagated
    between the block's samples but not past its last one (the caller does that when the
    next sample's hold slope is known).

    y (T, ny) normalised measurements; w, dw (T, N) modal forces and slopes; cres (ny, N)
    normalised sensor residues; wref (N,) nominal omega; deriv = 1 (strain rate: the
    predictor reads q') or 0 (strain: q). Returns the number of projections.
    """
    T, ny = y.shape
    N = w.shape[1]
    psi = np.zeros((2 * N, ny))
    lam = np.exp(-alpha * h)
    e = np.zeros(ny)
    n_proj = 0
    for k in range(T):
        # prediction and sensitivities at sample k (states propagated with theta_k)
        for i in range(ny):
            acc = 0.0
            for n in range(N):
                acc += cres[i, n] * x[n, deriv]
                psi[2 * n, i] = cres[i, n] * Sa[n, deriv] * wref[n]
                psi[2 * n + 1, i] = cres[i, n] * Sb[n, deriv] * wref[n] * wref[n]
            yhat_out[k, i] = acc
            e[i] = y[k, i] - acc
        _rls_step(P, Rdata, th, psi, e, h, lam)
        for r in range(2 * N):  # projection into the stability region
            j = r % 2
            if th[r] < lo[j]:
                th[r] = lo[j]
                n_proj += 1
            elif th[r] > hi[j]:
                th[r] = hi[j]
                n_proj += 1
        sums[0] = lam * sums[0] + (e @ e) / ny
        sums[1] = lam * sums[1] + 1.0
        ms_out[k] = sums[0] / sums[1]
        theta_out[k, :] = th
        for n in range(N):
            pblk_out[k, n, :, :] = P[2 * n:2 * n + 2, 2 * n:2 * n + 2]
        if k < T - 1:
            _propagate(th, wref, h, rel_step, x, Sa, Sb, w[k], dw[k])
    return n_proj


# --------------------------------------------------------------------------- estimator
class PartialFractionRLS:
    """Eq. 6-8 on all ``2 N`` parameters of eq. 6-5 with known numerators (RPEM).

    ``theta = (a_1, omega_1^2, ..., a_N, omega_N^2)``, ``a_n = 2 zeta_n omega_n``: with
    ``n_modes = 10`` the dissertation's "total number of parameters estimated is 20".
    The regressor of eq. 6-7 is the predictor sensitivity ``d y_hat / d theta`` (see the
    module docstring), so the estimator handles more modes than sensors, which the
    per-mode regression of :class:`~ftavc.fdi.rls.ContinuousRLS` cannot.

    Parameters
    ----------
    model : PartialFractionModel or PiezoBeam
        Known numerators (usually the *nominal* beam's mode shapes at the patches).
    alpha : float
        Forgetting rate of eq. 6-8 (1/s, ``>= 0``), as in ``ContinuousRLS``.
    n_modes : int, optional
        Modes to estimate when ``model`` is a beam (default all of its modes); the
        remaining modes are known dynamics, subtracted from ``y``.
    theta0 : (N, 2) array, optional
        Initial ``[a_n, omega_n^2]`` (default nominal).
    prior_rel : float
        Prior standard deviation of the normalised parameters (``P0 = prior_rel^2 I``).
    scale_window : float
        Seconds at the start of the record whose sensor RMS normalises the error.
    input_hold : "foh" | "zoh" or mapping name -> hold
        Interpolation of the known inputs between samples.
    dt : float, optional
        If given, :meth:`run` refuses records at another sample interval.
    on_unidentifiable : {"raise", "report"}
        What a record that does not identify the parameters does (an eigenvalue of the
        data information matrix below :data:`IDENTIFIABILITY_GAP` x the largest, or a
        predicted standard deviation above :data:`MAX_REL_STD`): raise
        :class:`~ftavc.exceptions.DesignError` naming the weak parameters, or only
        report it in ``info`` (``identifiable``, ``unidentified``, ``message``,
        ``predicted_rel_std``). Checked at the end of :meth:`run` and on
        ``update(..., final=True)``.

    Examples
    --------
    >>> from ftavc.models import preset
    >>> PartialFractionRLS(preset("m1", n_modes=10), alpha=2.0).n_params
    20
    """

    def __init__(self, model, alpha: float = 0.0, *, n_modes: int | None = None,
                 theta0: np.ndarray | None = None, prior_rel: float = 3.0,
                 scale_window: float = 0.25, input_hold: str | Mapping[str, str] = "foh",
                 dt: float | None = None, on_unidentifiable: str = "raise") -> None:
        if not isinstance(model, PartialFractionModel):
            model = PartialFractionModel.from_beam(model, n_modes)
        elif n_modes is not None and int(n_modes) != model.n_modes:
            raise ModelError(f"n_modes = {n_modes}, but the model holds {model.n_modes} modes")
        self.model = model
        check_positive(alpha, "alpha", allow_zero=True)
        self.alpha = float(alpha)
        N = model.n_modes
        self.wref = np.sqrt(model.nominal_w2)
        nom = np.column_stack([model.nominal_a, model.nominal_w2])
        th0 = nom if theta0 is None else np.asarray(theta0, float)
        if th0.shape != (N, 2) or not np.all(np.isfinite(th0)):
            raise ModelError(f"theta0 must be a finite ({N}, 2) array of [a_n, omega_n^2]")
        self.theta0 = th0
        check_positive(prior_rel, "prior_rel")
        check_positive(scale_window, "scale_window")
        self.prior_rel, self.scale_window = float(prior_rel), float(scale_window)
        holds = ({nm: input_hold for nm in model.input_names} if isinstance(input_hold, str)
                 else {nm: input_hold.get(nm, "foh") for nm in model.input_names})
        bad = {k: v for k, v in holds.items() if v not in HOLDS}
        if bad:
            raise ModelError(f"input_hold values must be one of {HOLDS}, got {bad}")
        self.input_hold = holds
        if dt is not None:
            check_positive(dt, "dt")
        self.dt = None if dt is None else float(dt)
        if on_unidentifiable not in ("raise", "report"):
            raise ModelError("on_unidentifiable must be 'raise' or 'report', got "
                             f"{on_unidentifiable!r}")
        self.on_unidentifiable = on_unidentifiable

    @property
    def n_modes(self) -> int:
        return self.model.n_modes

    @property
    def n_params(self) -> int:
        """Total number of estimated parameters, ``2 N``."""
        return 2 * self.model.n_modes

    # ---- input checks
    def _check_dt(self, dt: float) -> float:
        check_positive(dt, "dt")
        if self.dt is not None and abs(dt - self.dt) > 1e-9 * self.dt:
            raise ModelError(f"dt = {dt} s, but the estimator was built for dt = {self.dt} s")
        if np.max(self.wref) >= np.pi / dt:
            n = int(np.argmax(self.wref))
            raise ModelError(f"mode {n + 1} ({self.wref[n] / 2 / np.pi:.1f} Hz) is above the "
                             f"Nyquist frequency {0.5 / dt:.1f} Hz of dt = {dt} s")
        return float(dt)

    def _arrays(self, y, inputs) -> tuple[np.ndarray, np.ndarray]:
        y = np.asarray(y, float)
        y = y[:, None] if y.ndim == 1 else y
        ny = len(self.model.output_names)
        if y.ndim != 2 or y.shape[1] != ny:
            raise ModelError(f"y must have shape (T, {ny}), got {y.shape}")
        if not np.all(np.isfinite(y)):
            raise ModelError("y has non-finite samples")
        return y, signal_matrix(inputs, self.model.input_names, y.shape[0])

    def _info_check(self, Rdata: np.ndarray, ms: float, dt: float,
                    raise_: bool = True) -> dict:
        """Identifiability of the record from the data-only information matrix ``Rdata``
        (normalised parameters): a spectral gap (:data:`IDENTIFIABILITY_GAP`) and the
        predicted standard deviations ``sqrt(dt ms (Rdata^-1)_jj)`` against
        :data:`MAX_REL_STD` (frequency: relative; ``a_n``: relative to nominal)."""
        ev, V = np.linalg.eigh(0.5 * (Rdata + Rdata.T))
        top = float(ev[-1])
        weak_ev = ev <= IDENTIFIABILITY_GAP * max(top, 0.0)
        N = self.n_modes
        if top > 0 and not weak_ev.any():
            var = dt * ms * np.diag(np.linalg.inv(Rdata))
            sd = np.sqrt(np.clip(var, 0, None)).reshape(N, 2)
            nom_a = self.model.nominal_a / self.wref
            rel = np.column_stack([sd[:, 0] / np.where(nom_a > 0, nom_a, 1.0), 0.5 * sd[:, 1]])
        else:
            rel = np.full((N, 2), np.inf)
        weak_sd = ~(rel <= np.array(MAX_REL_STD)[None, :])
        ok = top > 0 and not weak_ev.any() and not weak_sd.any()
        rep = {"information_eigenvalues": ev, "identifiable": bool(ok),
               "information_condition": float(top / ev[0]) if ev[0] > 0 else np.inf,
               "predicted_rel_std": rel}
        if not ok:
            lead = np.abs(V[:, weak_ev]).max(axis=1) if weak_ev.any() else np.zeros(ev.size)
            flag = (lead > 0.5) | weak_sd.ravel()
            names = [f"{'a' if j % 2 == 0 else 'omega^2'}_{j // 2 + 1}"
                     for j in np.flatnonzero(flag)]
            rep["unidentified"] = names
            msg = (f"the record does not identify the {self.n_params} parameters of eq. 6-5: "
                   f"{int(weak_ev.sum())} eigenvalue(s) of the data information matrix are "
                   f"below {IDENTIFIABILITY_GAP:g} x the largest ({top:.3g}) and "
                   f"{int(weak_sd.sum())} predicted standard deviation(s) exceed "
                   f"{MAX_REL_STD} (a_n, frequency; relative); weakly determined: "
                   f"{names or 'all'} (no or too narrow excitation of those modes)")
            rep["message"] = msg
            if raise_ and self.on_unidentifiable == "raise":
                raise DesignError(msg)
        return rep

    def run(self, y, inputs, dt: float, t0: float = 0.0, t=None) -> RLSResult:
        """Estimate over a record (causal: ``theta[k]`` uses samples up to ``k``).

        The same computation as :meth:`start` and one :meth:`update` with the whole
        record (``final=True``).

        Parameters
        ----------
        y : (T, ny) array
            Sensor samples (``model.output_names``).
        inputs : (T, nu) array or mapping name -> (T,) array
            Known inputs (``model.input_names``, e.g. ``d, u1, u2, u3``).
        dt : float
            Sample interval (s).
        t0 : float
            Time of the first sample.
        t : (T,) array, optional
            Sample times; checked against ``dt``.

        Returns
        -------
        RLSResult
            ``theta (T, N, 2)`` physical ``[a_n, omega_n^2]``; ``P (T, N, 2, 2)`` the
            per-mode diagonal blocks of eq. 6-8's ``P`` (physical units; the full final
            ``P`` is ``info["P_final"]``); ``residual_ms (T, N)`` the exponentially
            weighted mean-square normalised prediction error (the same for every mode);
            ``info`` with the identifiability report, projections, ``yhat``.
        """
        y, u = self._arrays(y, inputs)
        if y.shape[0] < 2:
            raise ModelError(f"need at least two samples, got {y.shape[0]}")
        if t is not None:
            t = np.asarray(t, float).reshape(-1)
            if t.shape != (y.shape[0],) or not np.allclose(np.diff(t), dt, rtol=1e-6, atol=0):
                raise ModelError(f"the time vector's step does not match dt = {dt} s")
        stream = self.start(dt, t0)
        return stream.update(y, u, final=True)

    def start(self, dt: float, t0: float = 0.0) -> PEMStream:
        """Incremental interface (as :meth:`ftavc.fdi.rls.ContinuousRLS.start`): a
        :class:`PEMStream` for samples ``dt`` apart from ``t0``."""
        return PEMStream(self, self._check_dt(dt), float(t0))

    def update(self, state: PEMStream, y, inputs, final: bool = False) -> RLSResult:
        """Feed one chunk to ``state`` (from :meth:`start`); see :meth:`PEMStream.update`."""
        return state.update(y, inputs, final)


class PEMStream:
    """The state of :class:`PartialFractionRLS` between chunks of one record.

    Carries the estimate, ``P``, the data information, the modal-filter and sensitivity
    states, the known residual modes' state, the weighted error sums and the last sample
    (its hold slope needs the next chunk's first sample). The error normalisation (RMS of
    the first ``scale_window`` seconds) is fixed once that many samples have arrived:
    until then the stream holds the samples back and returns empty results (``final=True``
    flushes). ``snapshot()`` / ``restore()`` copy the state (to recompute a chunk).
    """

    def __init__(self, est: PartialFractionRLS, dt: float, t0: float) -> None:
        self.est, self.dt, self.t0 = est, dt, t0
        m = est.model
        N, p = m.n_modes, est.n_params
        self.k_scale = max(2, int(round(est.scale_window / dt)))
        self.foh = np.array([est.input_hold[n] == "foh" for n in m.input_names])
        self.res_mats = None
        if m.residual is not None:
            Ar, Br, Cr = m.residual
            self.res_mats = (*hold_matrices(Ar, Br, dt), Cr)
        th0 = (est.theta0 / np.column_stack([est.wref, est.wref**2])).ravel()
        lo, hi = (np.array([PROJECTION[0][i], PROJECTION[1][i]]) for i in (0, 1))
        self.lo, self.hi = lo, hi
        self.state = {
            "th": np.clip(th0, np.tile(lo, N), np.tile(hi, N)),
            "P": np.eye(p) * est.prior_rel**2, "Rdata": np.zeros((p, p)),
            "x": np.zeros((N, 2)), "Sa": np.zeros((N, 2)), "Sb": np.zeros((N, 2)),
            "xr": None if self.res_mats is None else np.zeros(self.res_mats[0].shape[0]),
            "sums": np.zeros(2), "n_proj": 0, "k": 0, "last_u": None, "scale": None,
            "buf_y": [], "buf_u": [],
        }

    def snapshot(self) -> dict:
        return copy.deepcopy(self.state)

    def restore(self, snap: dict) -> None:
        self.state = copy.deepcopy(snap)

    def _pending(self, u_next: np.ndarray) -> None:
        """Propagate the filters past the previous chunk's last sample."""
        st, m = self.state, self.est.model
        u0 = st["last_u"]
        if u0 is None:
            return
        du = np.where(self.foh, (u_next - u0) / self.dt, 0.0)
        if self.res_mats is not None:
            Phi, G0, G1, _ = self.res_mats
            st["xr"] = Phi @ st["xr"] + G0 @ u0 + G1 @ du
        _propagate(st["th"], self.est.wref, self.dt, REL_STEP, st["x"], st["Sa"], st["Sb"],
                   m.input_residues @ u0, m.input_residues @ du)
        st["last_u"] = None

    def _residual(self, u: np.ndarray, du: np.ndarray) -> np.ndarray:
        """Known residual modes' response at the block's samples (state carried)."""
        Phi, G0, G1, Cr = self.res_mats
        st = self.state
        X = np.zeros((u.shape[0], Phi.shape[0]))
        xr = st["xr"]
        drive = u @ G0.T + du @ G1.T
        for k in range(u.shape[0]):
            X[k] = xr
            if k < u.shape[0] - 1:
                xr = Phi @ xr + drive[k]
        st["xr"] = xr
        return X @ Cr.T

    def update(self, y, inputs, final: bool = False) -> RLSResult:
        """Estimates at this chunk's samples (an empty result while the normalisation
        window is still filling). With ``final=True`` the identifiability of the record
        so far is checked (and raises per ``on_unidentifiable``)."""
        est, st = self.est, self.state
        y, u = est._arrays(y, inputs)
        if st["scale"] is None:
            st["buf_y"].append(y)
            st["buf_u"].append(u)
            n_buf = sum(b.shape[0] for b in st["buf_y"])
            if n_buf < self.k_scale and not final:
                return self._result(np.zeros((0, y.shape[1])), *self._empty(), final)
            y, u = np.concatenate(st["buf_y"]), np.concatenate(st["buf_u"])
            st["buf_y"], st["buf_u"] = [], []
        if y.shape[0] == 0:
            return self._result(y, *self._empty(), final)
        return self._block(y, u, final)

    def _empty(self) -> tuple:
        N, p = self.est.n_modes, self.est.n_params
        return (np.zeros((0, p)), np.zeros((0, N, 2, 2)), np.zeros(0), np.zeros((0, 0)), 0)

    def _block(self, y: np.ndarray, u: np.ndarray, final: bool) -> RLSResult:
        est, st, m, dt = self.est, self.state, self.est.model, self.dt
        self._pending(u[0])
        du = np.zeros_like(u)
        du[:-1, self.foh] = (u[1:, self.foh] - u[:-1, self.foh]) / dt
        if self.res_mats is not None:
            y = y - self._residual(u, du)
        if st["scale"] is None:
            k = min(y.shape[0], self.k_scale)
            scale = np.sqrt(np.mean(y[:k] ** 2, axis=0))
            if not np.all(scale > 0):
                raise DesignError(f"sensors {list(np.flatnonzero(~(scale > 0)) + 1)} are zero "
                                  f"over the first {k * dt:g} s: nothing to estimate from")
            st["scale"] = scale
        scale = st["scale"]
        T, N, p = y.shape[0], m.n_modes, est.n_params
        yn = np.ascontiguousarray(y / scale)
        cres = np.ascontiguousarray(m.sensor_residues / scale[:, None])
        theta, pblk = np.zeros((T, p)), np.zeros((T, N, 2, 2))
        ms, yhat = np.zeros(T), np.zeros_like(yn)
        deriv = 1 if m.sensing == "strain_rate" else 0
        n_proj = _pem_kernel(yn, np.ascontiguousarray(u @ m.input_residues.T),
                             np.ascontiguousarray(du @ m.input_residues.T), cres, est.wref,
                             est.alpha, dt, REL_STEP, self.lo, self.hi, deriv, st["th"],
                             st["P"], st["Rdata"], st["x"], st["Sa"], st["Sb"], st["sums"],
                             theta, pblk, ms, yhat)
        st["last_u"] = u[-1].copy()
        return self._result(yn, theta, pblk, ms, yhat, n_proj, final)

    def _result(self, yn, theta, pblk, ms, yhat, n_proj, final) -> RLSResult:
        est, st, dt = self.est, self.state, self.dt
        N, T = est.n_modes, theta.shape[0]
        st["n_proj"] += int(n_proj)
        ref = np.column_stack([est.wref, est.wref**2])  # (N, 2)
        th = theta.reshape(T, N, 2) * ref[None]
        P = pblk * ref[None, :, :, None] * ref[None, :, None, :]
        ms_n = np.repeat(ms[:, None], N, axis=1)
        cov = P * (ms_n * dt)[..., None, None]
        samples = st["k"] + np.arange(T)
        tt = self.t0 + dt * samples
        st["k"] += T
        info = {"estimator": "partial-fraction (RPEM)", "n_params": est.n_params,
                "samples": samples,
                "scale": st["scale"], "projections": st["n_proj"], "dt": dt,
                "yhat": yhat * (st["scale"] if st["scale"] is not None else 1.0),
                "P_final": st["P"] * np.outer(ref.ravel(), ref.ravel()),
                "fit_pct": _fit(yn, yhat) if T else float("nan")}
        if st["k"] > 0 and st["sums"][1] > 0:
            info.update(est._info_check(st["Rdata"], float(st["sums"][0] / st["sums"][1]),
                                        dt, raise_=final))
        return RLSResult(t=tt, theta=th, P=P, residual_ms=ms_n, covariance=cov,
                         method="partial-fraction", alpha=est.alpha, info=info)


def _fit(y: np.ndarray, yhat: np.ndarray) -> float:
    """Prediction fit (%) over the second half of the record, all sensors together."""
    k = y.shape[0] // 2
    den = np.linalg.norm(y[k:] - y[k:].mean(axis=0))
    return float(100 * (1 - np.linalg.norm(y[k:] - yhat[k:]) / den)) if den > 0 else np.nan
