"""Dedicated Beard-Jones filter bank (one filter per fault, designed on all the others)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np
import scipy.linalg as sla

from .._validation import as_matrix, check_statespace, is_discrete
from ..exceptions import DesignError, DetectabilityError, ModelError
from ..lti import solve_lyapunov
from ._linalg import (
    gap_rank,
    stability_margin,
)
from .bj_design import design_beard_jones
from .bj_faults import _Layout, _parse_faults
from .bj_records import BeardJonesFilter, _json_safe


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
    """Controllability Gramian (``A X + X A^T + B B^T = 0`` / ``A X A^T - X + B B^T = 0``)."""
    return solve_lyapunov(A, BBt, discrete, equation="dedicated-bank Gramian")


def _noise_covariance(noise_covariance: Any, noise_rms: Any, p: int) -> np.ndarray:
    """Sensor-noise covariance from ``noise_covariance`` / ``noise_rms`` (default identity)."""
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
    return Sig


def _bank_direction(bj: BeardJonesFilter, f: Any, lay: _Layout, Sig: np.ndarray,
                    A0: np.ndarray, C0: np.ndarray, plant_stable: bool, discrete: bool, p: int):
    """Unit residual direction ``p_i`` orthogonal to ``C F_others`` maximising the H2 ratio
    (white fault ``i``) / (sensor noise) (generalised symmetric eigenproblem); the direction
    of fault ``i``'s first Markov parameter when no finite H2 norm exists. Returns
    ``(p_i, G, C_filter)``."""
    n0 = A0.shape[0]
    dm = bj.design_model
    Cd = np.asarray(dm.C, float)
    CF = Cd @ np.asarray(bj.fault_directions, float)
    U, sv, _ = np.linalg.svd(CF)
    rnk = gap_rank(sv, 1e-12, f"C F of the filter for {f.name!r}")
    U2 = U[:, rnk:]
    if U2.shape[1] == 0:
        raise DetectabilityError(
            f"filter for {f.name!r}: the other faults span all {p} outputs"
        )
    G = np.asarray(bj.filter.A, float)
    ycols = [bj.filter.input_labels.index(lab) for lab in lay.output_labels]
    Ly = np.asarray(bj.filter.B, float)[:, ycols]
    Cf = np.asarray(bj.filter.C, float)
    Dy = np.asarray(bj.filter.D, float)[:, ycols]
    g_stable = stability_margin(np.linalg.eigvals(G), discrete) < (1.0 if discrete else 0.0)
    # fault i -> residual (plant + filter in series; the filter's known inputs cancel)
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
    return pi, G, Cf


def _bank_h2(Am, Bm, Cm, Dm, in_labels, lay: _Layout, flist, Sig, A0, C0, plant_stable: bool,
             discrete: bool):
    """H2 bookkeeping of the finished monitor: noise H2 per output and the fault-to-output
    H2 matrix (``NaN`` / ``inf`` when a loop is not stable). Returns
    ``(monitor_stable, noise_h2, cross)``."""
    k, n0 = len(flist), A0.shape[0]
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
    return mon_stable, noise_h2, cross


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
    Sig = _noise_covariance(noise_covariance, noise_rms, p)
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
    try:
        eig_plant = np.linalg.eigvals(A0)
        plant_stable = bool(np.all(np.abs(eig_plant) < 1.0) if discrete
                            else np.all(eig_plant.real < 0.0))
    except np.linalg.LinAlgError:  # pragma: no cover - check_statespace guarantees finite
        plant_stable = False
    filters: list[BeardJonesFilter] = []
    P = np.zeros((k, p))
    blocks: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    for i in range(k):
        others = [j for j in range(k) if j != i]
        ev_i = None if eigenvalues is None else [float(ev[j]) for j in others]
        bj = design_beard_jones(
            sys, [fault_specs[j] for j in others], ev_i,
            names=[flist[j].name for j in others], **kwargs
        )
        pi, G, Cf = _bank_direction(bj, flist[i], lay, Sig, A0, C0, plant_stable, discrete,
                                    p)
        P[i] = pi
        filters.append(bj)
        blocks.append((G, np.asarray(bj.filter.B, float), pi[None, :] @ Cf,
                       pi[None, :] @ np.asarray(bj.filter.D, float)))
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
    mon_stable, noise_h2, cross = _bank_h2(Am, Bm, Cm, Dm, in_labels, lay, flist, Sig, A0,
                                           C0, plant_stable, discrete)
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
