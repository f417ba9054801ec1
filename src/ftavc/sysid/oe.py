"""Output-error refinement of the low-band poles of an identified model (issue 19).

The poles of the weak low modes come from the common-denominator fit of H1 estimates
(:func:`ftavc.sysid.modal.find_modes`), whose frequency lines are coarse when all inputs
are excited at once (the 7 x 7 input spectral matrix needs averages, so the segments
are short): the 6.5 Hz mode came out up to 2.5 % low. Poles of the ARX-reduced model in
the low band (the 58.6 Hz mode of a 12th-order ARX) can be 2-3 % off too, and a mode
found in the H1 estimates can be spurious. The refit of :func:`ftavc.sysid.refine_io`
keeps the poles fixed; this step moves them.

**Criterion** (the output error of the low band, eq. 3-4's model in modal form): with the
model in real modal form, the lightly damped pairs with a natural frequency in
``band`` are the *low modes*; the rest of the model is simulated once, and the
simulation error ``e = y - y_rest`` of the estimation data, causally low-passed at
``lowpass_hz`` (regressors alike: an LTI filter commutes with the model) and decimated
to about ``8 lowpass_hz``, is fitted by

``e(t) ~ sum_k sum_j Re/Im[ r_kj (q - z_k)^-1 ] u_j(t) + sum_j s_j u_j(t)``

with free complex residues ``r_kj`` (ny per input) and a static term ``s_j`` (the low
band's share of the rest's error). The residues are eliminated (variable projection,
Golub-Pereyra; Jacobian of Kaufman's form ``-(I - P) dPhi/dp theta``), and
:func:`scipy.optimize.least_squares` (``trf``, bounds ``zeta > 0``) moves the continuous
poles ``s_k = sigma_k + i omega_k`` (``z_k = exp(s_k T_slow)``). Each output is weighted
by the inverse RMS of its low-passed record.

**Pruning by validation** (``prune=True``): a low mode whose removal raises the
weighted low-band error on the *held-out* data by less than ``prune_tol`` (relative,
10 %; on the laboratory the true 6.5 Hz mode raises it by 36-77 %, the 26 and 58.6 Hz
modes by 500-1100 %, a spurious 8.3 Hz mode by -0.2 %), or that ends with a damping
ratio above ``ZETA_MAX``, is reported as spurious and keeps its starting pole (the
caller drops an added one and gives its two states back to the main model). Only the
poles are returned changed; ``B, C, D`` are refitted afterwards by
:func:`ftavc.sysid.refine_io` on the full-rate data.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import control
import numpy as np
import scipy.linalg as sla
import scipy.signal as sig
from scipy.optimize import least_squares

from ..exceptions import ModelError
from .dataset import Dataset
from .simulate import real_modal_form, simulate

__all__ = ["refine_low_poles"]

PRUNE_TOL = 0.1  # relative held-out low-band error a mode must remove to be kept
ZETA_MAX = 0.25  # a refined mode damped more than this is not a resonance: spurious
LOWPASS_RATIO = 1.6  # criterion of a mode at f: causal low-pass at this times f


def _low_blocks(form, dt: float, band: tuple[float, float], zeta_max: float = 0.25
                ) -> list[int]:
    """Indices of the modal blocks that are lightly damped pairs with f_n in ``band``."""
    s = np.log(form.lam.astype(complex)) / dt
    wn = np.abs(s)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = -s.real / wn
    f = wn / (2 * np.pi)
    return [k for k in range(s.size) if form.pair[k] and band[0] <= f[k] <= band[1]
            and 0 < zeta[k] < zeta_max]


def _split(sys: control.StateSpace, form, low: list[int]):
    """The model without the low blocks (modal coordinates), and the low blocks' columns."""
    A = np.asarray(sys.A, float)
    Ar = form.Tinv @ A @ form.T
    Br = form.Tinv @ np.asarray(sys.B, float)
    Cr = np.asarray(sys.C, float) @ form.T
    cols = np.concatenate([[form.cols[k], form.cols[k] + 1] for k in low]).astype(int)
    keep = np.setdiff1d(np.arange(A.shape[0]), cols)
    rest = control.ss(Ar[np.ix_(keep, keep)], Br[keep], Cr[:, keep], np.asarray(sys.D),
                      sys.dt)
    return rest, Ar, Br, Cr, cols


def _records(sys, rest, data: Dataset, starts):
    """Per experiment: ``u``, the rest's simulation error ``y - y_rest``, estimation length."""
    recs = []
    for i, e in enumerate(data.experiments):
        n_est = int(starts[i]) if starts is not None else e.n_samples
        exc = np.flatnonzero(np.any(e.u != 0, axis=0))
        # the low modes may take every state: the rest is then the feedthrough alone
        y_rest = (simulate(rest, e.u) if rest.nstates else
                  e.u @ np.asarray(rest.D, float).T)
        recs.append((e.u, e.y - y_rest, n_est, exc))
    return recs


def _lowpassed(recs, fs: float, lowpass_hz: float, r: int):
    """The records causally low-passed at ``lowpass_hz`` and decimated by ``r``."""
    sos = sig.butter(4, lowpass_hz, fs=fs, output="sos")
    out = []
    for u, err, n, exc in recs:
        ul = np.zeros((u.shape[0] // r + (u.shape[0] % r > 0), u.shape[1]))
        ul[:, exc] = sig.sosfilt(sos, u[:, exc], axis=0)[::r]  # excited columns only
        out.append((ul, sig.sosfilt(sos, err, axis=0)[::r], n // r, exc))
    return out


class _LeastSquares:
    """``min ||P theta - E||`` by column-equilibrated normal equations (Cholesky, one
    refinement step on explicit residuals), QR when ``cond(P)^2 eps`` is too large."""

    def __init__(self, P: np.ndarray):
        self.sc = np.linalg.norm(P, axis=0)
        self.sc[self.sc == 0] = 1.0
        self.Ps = P / self.sc
        self.L = self.Q = None
        try:
            L = np.linalg.cholesky(self.Ps.T @ self.Ps)
            sv = np.linalg.svd(L, compute_uv=False)
            if (sv[0] / sv[-1]) ** 2 * np.finfo(float).eps < 1e-6:
                self.L = L
        except np.linalg.LinAlgError:
            pass
        if self.L is None:
            self.Q, self.R = np.linalg.qr(self.Ps)

    def _gram_solve(self, rhs: np.ndarray) -> np.ndarray:
        """``(Ps^T Ps)^-1 rhs``."""
        if self.L is not None:
            return sla.cho_solve((self.L, True), rhs)
        return sla.solve_triangular(self.R, sla.solve_triangular(self.R, rhs, trans="T"))

    def coef(self, E: np.ndarray) -> np.ndarray:
        if self.L is None:
            return sla.solve_triangular(self.R, self.Q.T @ E) / self.sc[:, None]
        t = self._gram_solve(self.Ps.T @ E)
        t += self._gram_solve(self.Ps.T @ (E - self.Ps @ t))
        return t / self.sc[:, None]

    def project(self, V: np.ndarray) -> np.ndarray:
        """Orthogonal projection of ``V`` onto the range of ``P``."""
        if self.L is None:
            return self.Q @ (self.Q.T @ V)
        return self.Ps @ self._gram_solve(self.Ps.T @ V)

    def pinv_t(self, g: np.ndarray) -> np.ndarray:
        """``P (P^T P)^-1 g`` (the transposed pseudo-inverse applied to ``g``)."""
        return self.Ps @ self._gram_solve(g / self.sc[:, None])


def _components(excited: list[np.ndarray]) -> list[tuple[list[int], np.ndarray]]:
    """Experiments grouped by shared excited inputs (their least squares decouple)."""
    groups: list[tuple[list[int], set[int]]] = []
    for i, exc in enumerate(excited):
        js = set(int(j) for j in exc)
        hit = [g for g in groups if g[1] & js]
        for g in hit:
            groups.remove(g)
        groups.append(([i] + [e for g in hit for e in g[0]],
                       js.union(*[g[1] for g in hit])))
    return [(sorted(ex), np.array(sorted(js), int)) for ex, js in groups if js]


class _VarPro:
    """Residual and Golub-Pereyra Jacobian of the low-band output error in mode ``m``'s pole.

    ``x`` (2 k,) holds every low mode's continuous pole ``(sigma, omega) / w0``; all ``k``
    modes are regressors (residues eliminated), only mode ``m``'s pole is a parameter.
    Experiments that share no excited input are separate least-squares problems
    (one-at-a-time records: one small problem per input).
    """

    def __init__(self, recs, nu: int, ny: int, x: np.ndarray, m: int, Ts: float,
                 w0: np.ndarray, part: str = "est"):
        self.recs, self.nu, self.ny, self.k = recs, nu, ny, w0.size
        self.x, self.m, self.Ts, self.w0, self.part = x.copy(), m, Ts, w0, part
        e_est = np.vstack([rec[1][: rec[2]] for rec in recs])
        rms = np.sqrt(np.mean(e_est ** 2, axis=0))
        self.weight = 1.0 / np.where(rms > 0, rms, 1.0)
        self.comps = _components([rec[3] for rec in recs])
        self.p = 2 * self.k * nu + nu
        self._cache: tuple[bytes, Any] | None = None
        self._resp: dict[tuple[int, int, complex], np.ndarray] = {}

    def full(self, xm: np.ndarray) -> np.ndarray:
        x = self.x.copy()
        x[2 * self.m:2 * self.m + 2] = xm
        return x

    def poles(self, x: np.ndarray) -> np.ndarray:
        return (x[0::2] + 1j * x[1::2]) * self.w0  # continuous, rad/s

    def _responses(self, i: int, m: int, z: complex) -> np.ndarray:
        """``u_j / (q - z)`` of experiment ``i``'s excited inputs (cached for fixed modes)."""
        key = (i, m, z)
        if key in self._resp:
            return self._resp[key]
        u, _, _, exc = self.recs[i]
        xi = sig.lfilter([0.0, 1.0], [1.0, -z], u[:, exc].astype(complex), axis=0)
        if m != self.m:
            self._resp[key] = xi
        return xi

    def _cols(self, js: np.ndarray, drop: int | None) -> np.ndarray:
        nu = self.nu
        c = [2 * (m * nu + j) + q for m in range(self.k) if m != drop for j in js
             for q in (0, 1)]
        return np.array(c + [2 * self.k * nu + j for j in js], int)

    def regressors(self, x: np.ndarray, drop: int | None = None):
        """Per component: regressor, its global columns, d(xi_m)/dz dz (complex), error."""
        z = np.exp(self.poles(x) * self.Ts)
        nu, m0 = self.nu, self.m
        out = []
        for exps, js in self.comps:
            cols = self._cols(js, drop)
            where = {int(c): i for i, c in enumerate(cols)}
            Phis, Ds, Es = [], [], []
            for i in exps:
                u, err, n_est, exc = self.recs[i]
                rows = slice(0, n_est) if self.part == "est" else slice(n_est, u.shape[0])
                Phi = np.zeros((u.shape[0], cols.size))
                D = np.zeros((u.shape[0], js.size), complex)  # columns: the inputs js
                for m in range(self.k):
                    if m == drop:
                        continue
                    xi = self._responses(i, m, z[m])  # (N, len(exc)) complex
                    c = np.array([where[2 * (m * nu + j)] for j in exc])
                    Phi[:, c] = xi.real
                    Phi[:, c + 1] = xi.imag
                    if m == m0:
                        D[:, np.searchsorted(js, exc)] = sig.lfilter(
                            [0.0, 1.0], [1.0, -z[m]], xi, axis=0) * (self.Ts * z[m])
                for j in exc:
                    Phi[:, where[2 * self.k * nu + j]] = u[:, j]
                Phis.append(Phi[rows])
                Ds.append(D[rows])
                Es.append(err[rows] * self.weight)
            out.append((np.vstack(Phis), cols, js, np.vstack(Ds), np.vstack(Es)))
        return out

    def solve(self, x: np.ndarray, drop: int | None = None):
        key = x.tobytes() + bytes([255 if drop is None else drop])
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        th = np.zeros((self.p, self.ny))
        parts = []
        for Phi, cols, js, D, E in self.regressors(x, drop):
            ls = _LeastSquares(Phi)
            th[cols] = ls.coef(E)
            parts.append((ls, Phi, cols, js, D, E - Phi @ th[cols]))
        out = (th, parts)
        self._cache = (key, out)
        return out

    def fun(self, xm: np.ndarray) -> np.ndarray:
        return np.concatenate([r.ravel() for *_, r in self.solve(self.full(xm))[1]])

    def jac(self, xm: np.ndarray) -> np.ndarray:
        """Golub-Pereyra Jacobian ``-(P_perp dPhi theta + Phi^+T dPhi^T r)`` (exact)."""
        th, parts = self.solve(self.full(xm))
        nu, m = self.nu, self.m
        blocks = []
        for ls, _, cols, js, D, res in parts:
            cre = 2 * (m * nu + js)
            pos = np.searchsorted(cols, cre)  # cols ascending: mode m's (Re, Im) columns
            Jc = np.empty((res.size, 2))
            for q, unit in ((0, 1.0), (1, 1j)):  # d/d sigma, d/d omega (scaled by w0)
                Dq = D * (unit * self.w0[m])
                dy = Dq.real @ th[cre] + Dq.imag @ th[cre + 1]
                g = np.zeros((cols.size, self.ny))  # dPhi^T r on this component's columns
                g[pos] = Dq.real.T @ res
                g[pos + 1] = Dq.imag.T @ res
                Jc[:, q] = -(dy - ls.project(dy) + ls.pinv_t(g)).ravel()
            blocks.append(Jc)
        return np.vstack(blocks)

    def held_out_gain(self, x: np.ndarray) -> float:
        """Relative rise of the held-out error when mode ``m`` is left out."""
        val = _VarPro(self.recs, self.nu, self.ny, x, self.m, self.Ts, self.w0, part="val")
        val.weight = self.weight
        errs = []
        for drop in (None, self.m):
            th = self.solve(x, drop)[0]
            errs.append(sum(float(np.sum((E - Phi @ th[cols]) ** 2))
                            for Phi, cols, _, _, E in val.regressors(x, drop)))
        return (errs[1] - errs[0]) / errs[0]


def refine_low_poles(sys: control.StateSpace, data: Dataset, starts: Sequence[int] | None,
                     band: tuple[float, float] = (3.0, 70.0), lowpass_hz: float | None = None,
                     prune: bool = True, prune_tol: float = PRUNE_TOL, max_nfev: int = 20
                     ) -> tuple[control.StateSpace, dict[str, Any]]:
    """Move the low-band poles of discrete ``sys`` to the output-error optimum (module doc).

    Parameters
    ----------
    sys : StateSpace
        Discrete model at the rate of ``data``.
    data : Dataset
    starts : sequence of int or None
        Estimation samples of every experiment (the rest is held out for pruning).
    band : (f_lo, f_hi)
        Natural frequencies (Hz) of the pairs refined.
    lowpass_hz : float, optional
        Low-pass of the criterion (default ``1.5 f_hi``).
    prune : bool
        Test every low mode on the held-out data (``info["spurious_hz"]``).
    max_nfev : int
        Function evaluations of :func:`scipy.optimize.least_squares`.

    Returns
    -------
    StateSpace
        ``sys`` with the low blocks' poles moved (same state coordinates as the real
        modal form, ``B, C, D`` transformed, not refitted: call ``refine_io``).
    dict
        ``modes`` (before/after frequency and damping), ``spurious_hz``, costs, timing.
    """
    t0 = time.perf_counter()
    dt = float(sys.dt)
    form = real_modal_form(np.asarray(sys.A, float))
    if form is None:
        return sys, {"skipped": "no well-conditioned eigenvector basis"}
    low = _low_blocks(form, dt, band)
    if not low:
        return sys, {"skipped": f"no lightly damped pole in {band} Hz"}
    if lowpass_hz is not None and lowpass_hz <= 0:
        raise ModelError(f"refine_low_poles: lowpass_hz must be positive, got {lowpass_hz!r}")
    rest, Ar, Br, Cr, _ = _split(sys, form, low)
    recs = _records(sys, rest, data, starts)
    s0 = np.log(form.lam[low]) / dt
    w0 = np.abs(s0)
    x = np.column_stack([s0.real / w0, s0.imag / w0]).ravel()
    modes = [{}] * len(low)
    x_start = x.copy()
    for m in np.argsort(w0):  # from the lowest: each in its own low band
        modes[m] = _refine_one(recs, sys, x, int(m), w0, lowpass_hz, prune_tol, max_nfev)
    for m, d in enumerate(modes):
        if prune and d["spurious"]:
            x[2 * m:2 * m + 2] = x_start[2 * m:2 * m + 2]
    s = (x[0::2] + 1j * x[1::2]) * w0
    info: dict[str, Any] = {"band_hz": list(band), "modes": sorted(modes,
                                                                   key=lambda d: d["f0_hz"])}
    info["spurious_hz"] = [d["f0_hz"] for d in modes if d.get("spurious")] if prune else []
    for m, kblk in enumerate(low):
        z = np.exp(s[m] * dt)
        c = form.cols[kblk]
        Ar[c:c + 2, c:c + 2] = [[z.real, -z.imag], [z.imag, z.real]]
    out = control.ss(Ar, Br, Cr, np.asarray(sys.D), sys.dt, inputs=list(sys.input_labels),
                     outputs=list(sys.output_labels), name=sys.name)
    info["time_s"] = time.perf_counter() - t0
    return out, info


def _refine_one(recs, sys, x: np.ndarray, m: int, w0: np.ndarray, lowpass_hz: float | None,
                prune_tol: float, max_nfev: int) -> dict[str, Any]:
    """One mode's pole on the band below ``LOWPASS_RATIO`` times its frequency (in place)."""
    dt = float(sys.dt)
    f0 = w0[m] / (2 * np.pi)
    lp = min(LOWPASS_RATIO * f0, 0.4 / dt) if lowpass_hz is None else float(lowpass_hz)
    r = max(1, int(np.floor(1.0 / (dt * 8.0 * lp))))
    vp = _VarPro(_lowpassed(recs, 1.0 / dt, lp, r), sys.ninputs, sys.noutputs, x, m,
                 r * dt, w0)
    lb, ub = np.array([-0.35, 0.8]), np.array([-1e-4, 1.2])
    xm0 = np.clip(x[2 * m:2 * m + 2], lb + 1e-9, ub - 1e-9)
    cost0 = float(np.sum(vp.fun(xm0) ** 2))
    sol = least_squares(vp.fun, xm0, jac=vp.jac, bounds=(lb, ub), method="trf",
                        x_scale="jac", max_nfev=max_nfev, xtol=1e-7, ftol=1e-9,
                        tr_solver="lsmr")
    xm = sol.x if 2 * sol.cost <= cost0 else xm0
    x[2 * m:2 * m + 2] = xm
    a = complex(x[2 * m], x[2 * m + 1]) * w0[m]
    a0 = complex(*xm0) * w0[m]
    gain = vp.held_out_gain(x)
    return {"f0_hz": float(abs(a0) / (2 * np.pi)), "zeta0": float(-a0.real / abs(a0)),
            "f_hz": float(abs(a) / (2 * np.pi)), "zeta": float(-a.real / abs(a)),
            "lowpass_hz": lp, "decimation": r, "cost_start": cost0,
            "cost": float(2 * sol.cost), "nfev": int(sol.nfev), "held_out_gain": gain,
            "spurious": bool(gain < prune_tol or -a.real / abs(a) > ZETA_MAX)}
