"""MIMO ARX models with full cross-coupling and a direct term (eq. 3-4 / 4-1 / 5-1).

Model (matrix polynomials, ``y(t)`` in R^ny, ``u(t)`` in R^nu)::

    y(t) + A_1 y(t-1) + ... + A_na y(t-na) = B_0 u(t) + B_1 u(t-1) + ... + B_nb u(t-nb) + e(t)

Every output's regressor holds every output's and every input's past (``A_i`` are full
ny x ny matrices, ``B_i`` full ny x nu), and the direct term ``B_0`` is estimated, so
the realised state-space model has ``D = B_0 != 0`` (the dissertation's experimental
model has a non-zero feed-through; per-output ARX with ``b0 = 0`` gives ``D = 0`` by
construction). The parameters ``Theta = [A_1..A_na, B_0..B_nb]`` solve one multivariate
least-squares problem ``Y = Phi Theta^T`` (the regressor is common to all outputs).

Batch least squares
-------------------
The regressor of every experiment is built block-wise by array slicing (one slice per
lag, no loop over samples) and the experiments are stacked. ``Phi`` is never held in
memory for long records: its R factor is computed by column-equilibrated, chunked
**CholeskyQR2** (Fukaya et al., 2014; shifted CholeskyQR3 when ``Phi`` is badly
conditioned, Fukaya et al., 2020): ``Phi S^{-1} = Q R`` with ``Q`` orthonormal to
rounding error, then ``Theta^T = S^{-1} R^{-1} Q^T Y``. This is a QR factorisation
(accuracy ~ ``eps * cond(Phi)``, not ``eps * cond(Phi)^2`` as with the plain normal
equations) at BLAS-3 speed. The regressor columns are ordered by lag, so the R factor
of the largest order contains the least-squares solution, the residual covariance and
the information criteria of **every lower order** (leading blocks): order selection
costs one factorisation.

Persistence of excitation: the condition number of the equilibrated regressor
(``cond(R)``) is checked; above ``max_cond`` (1e12) the data cannot determine the
parameters of the requested orders and a :class:`ModelError` says so.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.linalg as sla

from ..exceptions import ModelError
from .dataset import Dataset, Experiment

__all__ = ["ArxFit", "ArxModel", "arx_regressor", "fit_arx", "order_table"]

_EPS = np.finfo(float).eps


@dataclass(frozen=True)
class ArxModel:
    """A MIMO ARX model ``A(q) y = B(q) u`` (see module docstring).

    Attributes
    ----------
    A : array (na, ny, ny)
        ``A_1 .. A_na``.
    B : array (nb + 1, ny, nu)
        ``B_0 .. B_nb`` (``B_0`` is zero when fitted with ``direct=False``).
    dt : float
        Sample time, s.
    """

    A: np.ndarray
    B: np.ndarray
    dt: float
    input_labels: tuple[str, ...] = ()
    output_labels: tuple[str, ...] = ()
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def na(self) -> int:
        return int(self.A.shape[0])

    @property
    def nb(self) -> int:
        return int(self.B.shape[0] - 1)

    @property
    def ny(self) -> int:
        return int(self.B.shape[1])

    @property
    def nu(self) -> int:
        return int(self.B.shape[2])

    @property
    def theta(self) -> np.ndarray:
        """``[A_1 .. A_na, B_0 .. B_nb]`` as one ny x (ny na + nu (nb+1)) matrix."""
        return np.hstack([*self.A, *self.B])

    def statespace(self) -> control.StateSpace:
        """Block observer-form realisation (eq. 4-2), ``ny * max(na, nb)`` states.

        ``x1(t+1) = -A_1 x1 + x2 + (B_1 - A_1 B_0) u``, ..., ``y = x1 + B_0 u``: with
        ``n = max(na, nb)`` and missing coefficients zero::

            A_o = [[-A_1, I, 0, ...], [-A_2, 0, I, ...], ..., [-A_n, 0, ..., 0]]
            B_o = [B_1 - A_1 B_0; ...; B_n - A_n B_0],  C_o = [I 0 ... 0],  D_o = B_0
        """
        n = max(self.na, self.nb)
        ny, nu = self.ny, self.nu
        if n == 0:
            raise ModelError("a static ARX model (na = nb = 0) has no state-space realisation")
        Ai = np.zeros((n, ny, ny))
        Ai[: self.na] = self.A
        Bi = np.zeros((n + 1, ny, nu))
        Bi[: self.nb + 1] = self.B
        Ao = np.zeros((n * ny, n * ny))
        Bo = np.zeros((n * ny, nu))
        for i in range(n):
            Ao[i * ny:(i + 1) * ny, :ny] = -Ai[i]
            if i + 1 < n:
                Ao[i * ny:(i + 1) * ny, (i + 1) * ny:(i + 2) * ny] = np.eye(ny)
            Bo[i * ny:(i + 1) * ny] = Bi[i + 1] - Ai[i] @ Bi[0]
        Co = np.zeros((ny, n * ny))
        Co[:, :ny] = np.eye(ny)
        inputs = list(self.input_labels) or [f"u{i + 1}" for i in range(nu)]
        outputs = list(self.output_labels) or [f"y{i + 1}" for i in range(ny)]
        return control.ss(Ao, Bo, Co, Bi[0], self.dt, inputs=inputs, outputs=outputs,
                          name=f"arx{self.na}_{self.nb}")

    def predict(self, u: np.ndarray, y: np.ndarray) -> np.ndarray:
        """One-step-ahead prediction ``y_hat(t)`` for ``t >= max(na, nb)`` (earlier rows: NaN)."""
        n = max(self.na, self.nb)
        Phi = arx_regressor(np.asarray(u, float), np.asarray(y, float), self.na, self.nb, True)
        out = np.full(np.asarray(y).shape, np.nan)
        out[n:] = Phi @ _lag_ordered_theta(self).T
        return out

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(np.asarray(self.statespace().A))


def _lag_layout(ny: int, nu: int, na: int, nb: int, direct: bool) -> list[tuple[str, int]]:
    """Column blocks of the lag-ordered regressor: ('u', 0), ('y', 1), ('u', 1), ..."""
    blocks: list[tuple[str, int]] = [("u", 0)] if direct else []
    for i in range(1, max(na, nb) + 1):
        if i <= na:
            blocks.append(("y", i))
        if i <= nb:
            blocks.append(("u", i))
    return blocks


def _lag_ordered_theta(m: ArxModel) -> np.ndarray:
    cols = []
    for kind, lag in _lag_layout(m.ny, m.nu, m.na, m.nb, True):
        cols.append(m.A[lag - 1] if kind == "y" else m.B[lag])
    return np.hstack(cols)


def arx_regressor(u: np.ndarray, y: np.ndarray, na: int, nb: int, direct: bool = True,
                  start: int | None = None, stop: int | None = None) -> np.ndarray:
    """Lag-ordered regressor rows ``phi(t)^T`` for ``t`` in ``[start, stop)``.

    ``phi(t) = [u(t); -y(t-1); u(t-1); -y(t-2); u(t-2); ...]`` (``u(t)`` only when
    ``direct``), so that ``y(t) = Theta_lag phi(t) + e(t)``. Built by one slice per lag.
    ``start`` defaults to ``max(na, nb)``, the first sample with a full past.
    """
    n = max(na, nb)
    N = u.shape[0]
    start = n if start is None else start
    stop = N if stop is None else stop
    if start < n:
        raise ModelError(f"start ({start}) must be >= max(na, nb) = {n}")
    rows = max(0, stop - start)
    ny, nu = y.shape[1], u.shape[1]
    blocks = _lag_layout(ny, nu, na, nb, direct)
    width = sum(ny if k == "y" else nu for k, _ in blocks)
    Phi = np.empty((rows, width))
    c = 0
    for kind, lag in blocks:
        if kind == "y":
            np.negative(y[start - lag: stop - lag], out=Phi[:, c:c + ny])
            c += ny
        else:
            Phi[:, c:c + nu] = u[start - lag: stop - lag]
            c += nu
    return Phi


@dataclass(frozen=True)
class ArxFit:
    """Result of :func:`fit_arx`: the model and the factorisation (for order selection)."""

    model: ArxModel
    R: np.ndarray          # R factor of the equilibrated regressor (p x p, upper)
    QtY: np.ndarray        # Q^T Y (p x ny)
    YtY: np.ndarray        # Y^T Y (ny x ny)
    scale: np.ndarray      # column scaling S (p,)
    n_rows: int
    layout: list[tuple[str, int]]
    info: dict[str, Any]


def _experiments(data: Dataset | Sequence[Experiment] | Sequence[tuple]) -> list[tuple]:
    if isinstance(data, Dataset):
        return [(e.u, e.y) for e in data.experiments]
    out = []
    for e in data:
        if isinstance(e, Experiment):
            out.append((e.u, e.y))
        else:
            u, y = e
            u = np.asarray(u, float)
            y = np.asarray(y, float)
            out.append((u.reshape(-1, 1) if u.ndim == 1 else u,
                        y.reshape(-1, 1) if y.ndim == 1 else y))
    return out


def _chunks(exps: list[tuple], n: int, chunk: int):
    chunk = max(1, int(chunk))
    for u, y in exps:
        for s in range(n, u.shape[0], chunk):
            yield u, y, s, min(s + chunk, u.shape[0])


def _layout_columns(layout, ny: int, nu: int) -> np.ndarray:
    """Indices of the layout's columns in the full lag matrix of ``z = [u, -y]``."""
    m = nu + ny
    idx = []
    for kind, lag in layout:
        base = lag * m + (nu if kind == "y" else 0)
        idx += list(range(base, base + (ny if kind == "y" else nu)))
    return np.asarray(idx, dtype=int)


def _lag_gram(u: np.ndarray, y: np.ndarray, n: int) -> np.ndarray:
    """``sum_{t=n}^{N-1} Z(t) Z(t)^T`` with ``Z(t) = [z(t); z(t-1); ...; z(t-n)]``, ``z = [u; -y]``.

    Only the first block row ``sum_t z(t) Z(t)^T = [C(0) ... C(n)]`` is formed
    (``n + 1`` products ``m x N x m``); every other block follows from the
    shift structure, ``sum_{t=n}^{N-1} z(t-i) z(t-j)^T = C(j-i) + (head) - (tail)``
    with at most ``n`` edge rows each: exactly (to rounding) the Gram matrix of the
    full lag regressor at ``O(N n m^2)`` instead of ``O(N (n m)^2)`` cost.
    """
    z = np.hstack([u, -y])
    N, m = z.shape
    zt = np.ascontiguousarray(z[n:].T)
    C = [zt @ z[n - k: N - k] for k in range(n + 1)]
    G = np.empty(((n + 1) * m, (n + 1) * m))
    for i in range(n + 1):
        for j in range(i, n + 1):
            k = j - i
            blk = C[k].copy()
            if i > 0:
                # rows s in [n-i, n) enter, rows s in [N-i, N) leave
                blk += z[n - i:n].T @ z[n - i - k:n - k]
                blk -= z[N - i:].T @ z[N - i - k:N - k]
            G[i * m:(i + 1) * m, j * m:(j + 1) * m] = blk
            G[j * m:(j + 1) * m, i * m:(i + 1) * m] = blk.T
    return G


def _residual_products(exps, layout, theta_lag, ny, nu, n):
    """``Phi^T E`` and ``E^T E`` for ``E = Y - Phi Theta^T``, lag by lag (no regressor).

    ``E = y - sum_l z(t-l) Theta_l^T`` and ``sum_t z(t-l) E(t)^T`` are ``n + 1``
    products of ``N x m`` by ``m x ny`` each.
    """
    m = nu + ny
    cols = _layout_columns(layout, ny, nu)
    Th = np.zeros((ny, (n + 1) * m))
    Th[:, cols] = theta_lag
    p = theta_lag.shape[1]
    PtE_full = np.zeros(((n + 1) * m, ny))
    EtE = np.zeros((ny, ny))
    for u, y in exps:
        z = np.hstack([u, -y])
        N = z.shape[0]
        E = y[n:].copy()
        for lag in range(n + 1):
            E -= z[n - lag: N - lag] @ Th[:, lag * m:(lag + 1) * m].T
        for lag in range(n + 1):
            PtE_full[lag * m:(lag + 1) * m] += z[n - lag: N - lag].T @ E
        EtE += E.T @ E
    PtE = PtE_full[cols]
    assert PtE.shape[0] == p
    return PtE, EtE


def fit_arx(data: Dataset | Sequence[Experiment] | Sequence[tuple], na: int,
            nb: int | None = None, direct: bool = True, solver: str = "auto",
            chunk: int = 4096, max_cond: float = 1e12, progress: bool = False) -> ArxFit:
    """Batch least-squares MIMO ARX fit, all experiments stacked (eq. 3-4).

    Parameters
    ----------
    data : Dataset or sequence of Experiment / ``(u, y)`` pairs
        Each experiment contributes its own regressor rows (no lag crosses a record
        boundary).
    na, nb : int
        Orders of ``A(q)`` and ``B(q)`` (``nb`` defaults to ``na``).
    direct : bool
        Estimate ``B_0`` (feed-through). ``False`` gives the classical ``b_0 = 0`` ARX.
    solver : {"auto", "qr", "refined"}
        ``qr``: chunked, equilibrated CholeskyQR2 of the explicit regressor (a QR
        factorisation, ``O(N p^2)``). ``refined``: the Gram matrix is formed from lagged
        correlations (``O(N n m^2)``, exact to rounding, no regressor held) and the
        least-squares solution is obtained by iterative refinement with the residual
        ``Phi^T (Y - Phi Theta)`` evaluated lag by lag: the fixed point is the exact LS
        solution and each step contracts the error by ``~cond(Phi)^2 eps``; it falls
        back to ``qr`` when that contraction is not below 0.1. ``auto`` = ``refined``.
    chunk : int
        Regressor rows formed at a time by ``qr`` (memory ~ ``chunk * p * 8`` bytes).
    max_cond : float
        Largest acceptable condition number of the equilibrated regressor.

    Returns
    -------
    ArxFit
        ``.model`` is the :class:`ArxModel`; ``.info`` has ``cond`` (of the
        equilibrated regressor), ``solver``, ``passes``/``refinements``, ``rows``,
        ``params``, ``residual_cov``.
    """
    nb = na if nb is None else nb
    if na < 0 or nb < 0 or (na == 0 and nb == 0 and not direct):
        raise ModelError(f"orders must be non-negative and not all zero, got na={na}, nb={nb}")
    if solver not in ("auto", "qr", "refined"):
        raise ModelError(f"solver must be 'auto', 'qr' or 'refined', got {solver!r}")
    exps = _experiments(data)
    if not exps:
        raise ModelError("no experiments to fit")
    ny, nu = exps[0][1].shape[1], exps[0][0].shape[1]
    n = max(na, nb)
    for i, (u, y) in enumerate(exps):
        if u.shape[1] != nu or y.shape[1] != ny:
            raise ModelError(f"experiment {i} has {u.shape[1]} inputs / {y.shape[1]} outputs; "
                             f"experiment 0 has {nu} / {ny}")
        if u.shape[0] != y.shape[0]:
            raise ModelError(f"experiment {i}: u has {u.shape[0]} samples, y has {y.shape[0]}")
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
            raise ModelError(f"experiment {i} has NaN/Inf samples")
    exps = [(u, y) for u, y in exps if u.shape[0] > n]
    layout = _lag_layout(ny, nu, na, nb, direct)
    p = sum(ny if k == "y" else nu for k, _ in layout)
    rows = sum(u.shape[0] - n for u, _ in exps)
    if rows < 2 * p:
        raise ModelError(
            f"records too short: {rows} regressor rows for {p} parameters per output "
            f"(na={na}, nb={nb}); need at least {2 * p} (longer or more experiments, or "
            "lower orders)"
        )
    labels_in: tuple[str, ...] = ()
    labels_out: tuple[str, ...] = ()
    dt = 1.0
    if isinstance(data, Dataset):
        labels_in, labels_out, dt = data.input_labels, data.output_labels, data.dt
    res = None
    if solver in ("auto", "refined"):
        res = _solve_refined(exps, layout, ny, nu, n, p, rows, na, nb, direct, chunk, max_cond,
                             progress)
    if res is None:
        res = _solve_qr(exps, layout, ny, nu, n, p, rows, na, nb, direct, chunk, max_cond,
                        progress)
    R, QtY, YtY, d, theta_lag, info = res
    model = _unpack(theta_lag, layout, ny, nu, na, nb, direct)
    info.update({"rows": rows, "params": p * ny, "na": na, "nb": nb, "direct": direct})
    model = ArxModel(model.A, model.B, dt, labels_in, labels_out, info)
    return ArxFit(model, R, QtY, YtY, d, rows, layout, info)


def _not_pe(na, nb, cond, max_cond) -> ModelError:
    return ModelError(
        f"the stacked regressor for na={na}, nb={nb} has condition number {cond:.3g} > "
        f"{max_cond:.0e}: the excitation is not persistently exciting for these orders "
        "(lower the orders, excite every input over a wider band, or add experiments)")


def _zero_column_error(d, layout, ny, nu) -> ModelError:
    bad = _column_names(layout, ny, nu)[int(np.argmax(d == 0))]
    return ModelError(f"regressor column {bad} is identically zero: that signal is never "
                      "excited (not persistently exciting); drop the channel or excite it")


def _solve_refined(exps, layout, ny, nu, n, p, rows, na, nb, direct, chunk, max_cond, progress):
    cols = _layout_columns(layout, ny, nu)
    m = nu + ny
    it = exps
    if progress:
        from tqdm import tqdm
        it = tqdm(exps, desc=f"ARX({na},{nb}) correlations", unit="exp")
    Gf = sum(_lag_gram(u, y, n) for u, y in it)
    ycols = np.arange(nu, m)
    G = Gf[np.ix_(cols, cols)]
    PtY = -Gf[np.ix_(cols, ycols)]
    YtY = Gf[np.ix_(ycols, ycols)]
    d = np.sqrt(np.diag(G))
    if np.any(d == 0):
        raise _zero_column_error(d, layout, ny, nu)
    Gs = G / np.outer(d, d)
    try:
        R = np.linalg.cholesky(Gs).T
    except np.linalg.LinAlgError:
        return None  # too ill-conditioned for the normal equations: use QR
    rd = np.abs(np.diag(R))
    cond_est = float(rd.max() / rd.min()) if rd.min() > 0 else np.inf
    sv = np.linalg.svd(R, compute_uv=False)
    cond = float(sv[0] / sv[-1])
    if not np.isfinite(cond) or cond > max_cond:
        raise _not_pe(na, nb, cond, max_cond)
    if cond**2 * _EPS > 0.1:
        return None

    def solve(b):
        return sla.cho_solve((R, False), b, check_finite=False)

    th_s = solve(PtY / d[:, None])
    theta = (th_s / d[:, None]).T
    steps = []
    tol = max(1e-13, 10 * cond * _EPS)  # attainable relative accuracy ~ cond * eps
    converged = False
    for _ in range(6):
        PtE, EtE = _residual_products(exps, layout, theta, ny, nu, n)
        delta = (solve(PtE / d[:, None]) / d[:, None]).T
        rel = float(np.linalg.norm(delta) / max(np.linalg.norm(theta), 1e-300))
        theta = theta + delta
        steps.append(rel)
        if rel < tol:
            converged = True
            break
        if len(steps) > 1 and rel > 0.1 * steps[-2]:
            break
    if not converged:
        return None  # not contracting: fall back to QR
    QtY = sla.solve_triangular(R, PtY / d[:, None], trans="T", lower=False, check_finite=False)
    info = {"solver": "refined", "cond": cond, "cond_diag_estimate": cond_est,
            "refinements": steps, "residual_cov": EtE / rows}
    return R, QtY, YtY, d, theta, info


def _solve_qr(exps, layout, ny, nu, n, p, rows, na, nb, direct, chunk, max_cond, progress):
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=2 * rows, desc=f"ARX({na},{nb}) least squares (QR)", unit="row",
                   unit_scale=True)
    # pass 1: Gram matrix, Y^T Y
    G = np.zeros((p, p))
    YtY = np.zeros((ny, ny))
    for u, y, s, e in _chunks(exps, n, chunk):
        Phi = arx_regressor(u, y, na, nb, direct, s, e)
        Yc = y[s:e]
        G += Phi.T @ Phi
        YtY += Yc.T @ Yc
        if bar is not None:
            bar.update(e - s)
    d = np.sqrt(np.diag(G))
    if np.any(d == 0):
        if bar is not None:
            bar.close()
        raise _zero_column_error(d, layout, ny, nu)
    Gs = G / np.outer(d, d)
    passes = 1
    shifted = False
    try:
        R = np.linalg.cholesky(Gs).T
    except np.linalg.LinAlgError:
        shift = 11 * (rows * p + p * (p + 1)) * _EPS * np.linalg.norm(Gs, 2)
        R = np.linalg.cholesky(Gs + shift * np.eye(p)).T
        shifted = True
    # refinement passes (CholeskyQR2 / shifted CholeskyQR3): Z = Phi S^-1 R^-1
    QtY = None
    for it in range(3):
        G2 = np.zeros((p, p))
        ZtY = np.zeros((p, ny))
        for u, y, s, e in _chunks(exps, n, chunk):
            Phi = arx_regressor(u, y, na, nb, direct, s, e)
            Phi /= d
            Z = sla.solve_triangular(R, Phi.T, trans="T", lower=False, check_finite=False).T
            G2 += Z.T @ Z
            ZtY += Z.T @ y[s:e]
            if bar is not None and it == 0:
                bar.update(e - s)
        passes += 1
        try:
            R2 = np.linalg.cholesky(G2).T
        except np.linalg.LinAlgError:
            if bar is not None:
                bar.close()
            raise ModelError(
                f"the regressor for na={na}, nb={nb} is numerically rank deficient: the "
                "excitation is not persistently exciting for these orders (lower the orders "
                "or excite a wider band)") from None
        QtY = sla.solve_triangular(R2, ZtY, trans="T", lower=False, check_finite=False)
        R = R2 @ R
        if np.linalg.norm(G2 - np.eye(p), 2) < 0.5:
            break  # Z was well conditioned: Q = Z R2^-1 is orthonormal to rounding
    if bar is not None:
        bar.close()
    sv = np.linalg.svd(R, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf
    if not np.isfinite(cond) or cond > max_cond:
        raise _not_pe(na, nb, cond, max_cond)
    theta_s = sla.solve_triangular(R, QtY, lower=False, check_finite=False)  # (p, ny)
    theta_lag = (theta_s / d[:, None]).T  # (ny, p)
    E = YtY - QtY.T @ QtY
    info = {"solver": "qr", "cond": cond, "passes": passes, "shifted": shifted,
            "residual_cov": E / rows}
    return R, QtY, YtY, d, theta_lag, info


def _column_names(layout, ny, nu) -> list[str]:
    names = []
    for kind, lag in layout:
        k = ny if kind == "y" else nu
        names += [f"{kind}{j + 1}(t-{lag})" for j in range(k)]
    return names


def _unpack(theta_lag, layout, ny, nu, na, nb, direct) -> ArxModel:
    A = np.zeros((na, ny, ny))
    B = np.zeros((nb + 1, ny, nu))
    c = 0
    for kind, lag in layout:
        if kind == "y":
            A[lag - 1] = theta_lag[:, c:c + ny]
            c += ny
        else:
            B[lag] = theta_lag[:, c:c + nu]
            c += nu
    return ArxModel(A, B, 1.0)


def order_table(fit: ArxFit, orders: Sequence[int] | None = None) -> list[dict[str, Any]]:
    """Loss and information criteria of every order ``n <= na`` from one factorisation.

    Requires a fit with ``na == nb``. For order ``n`` (``na = nb = n``) the regressor
    is the leading ``k = nu + n (ny + nu)`` columns (``nu`` fewer without ``direct``),
    so ``Theta_n`` and the residual covariance ``Sigma_n`` follow from the leading
    block of ``R`` and ``Q^T Y``. All orders are evaluated on the same rows (those of
    the largest order). Criteria (``N`` rows, ``d = k ny`` parameters):
    ``AIC = N ln det Sigma + 2 d``, ``BIC = N ln det Sigma + d ln N``,
    ``FPE = det Sigma (1 + d/N) / (1 - d/N)``.

    Returns a list of dicts with ``order``, ``params``, ``loss`` (trace of Sigma
    over trace of Y^T Y / N), ``logdet``, ``aic``, ``bic``, ``fpe`` and ``model``.
    """
    m = fit.model
    if m.na != m.nb:
        raise ModelError("order_table needs a fit with na == nb")
    ny, nu = m.ny, m.nu
    direct = bool(fit.info["direct"])
    N = fit.n_rows
    orders = list(range(1, m.na + 1)) if orders is None else [int(o) for o in orders]
    out = []
    for n in orders:
        if not 1 <= n <= m.na:
            raise ModelError(f"order {n} outside 1..{m.na}")
        k = (nu if direct else 0) + n * (ny + nu)
        Qk = fit.QtY[:k]
        th = sla.solve_triangular(fit.R[:k, :k], Qk, lower=False) / fit.scale[:k, None]
        Sig = (fit.YtY - Qk.T @ Qk) / N
        sign, logdet = np.linalg.slogdet(Sig)
        dpar = k * ny
        logdet = float(logdet) if sign > 0 else -np.inf
        out.append({
            "order": n, "params": dpar,
            "loss": float(np.trace(Sig) / (np.trace(fit.YtY) / N)),
            "logdet": logdet,
            "aic": N * logdet + 2 * dpar,
            "bic": N * logdet + dpar * np.log(N),
            "fpe": float(np.exp(logdet) * (1 + dpar / N) / (1 - dpar / N)) if dpar < N else np.inf,
            "model": ArxModel(*_ab(_unpack(th.T, fit.layout[: _nblocks(n, direct)], ny, nu, n,
                                           n, direct)), m.dt, m.input_labels, m.output_labels),
        })
    return out


def _nblocks(n: int, direct: bool) -> int:
    return (1 if direct else 0) + 2 * n


def _ab(model: ArxModel) -> tuple[np.ndarray, np.ndarray]:
    return model.A, model.B
