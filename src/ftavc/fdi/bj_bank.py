"""Banks of Beard-Jones filters (Ch. III / V: "multiple BJ filters are designed and
operated in parallel" when the fault set is not mutually detectable).

* :func:`design_dedicated_bank` - one filter per fault, designed on all the others,
  projection SNR-optimal (the noise-robust bank of the identified-model studies);
* :func:`design_filter_bank` - the automatic bank: one filter when the set is mutually
  detectable, else one filter per fault blind to the others (and to unmonitored
  directions such as an unmeasured disturbance), or a structured residual set when the
  outputs are too few; the isolation logic is :class:`~ftavc.fdi.bj_records.FilterBank`
  (incidence, :meth:`~ftavc.fdi.bj_records.FilterBank.decode`).
"""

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
from .bj_records import BeardJonesFilter, _MonitorRecord


# --------------------------------------------------------------------------- dedicated bank
@dataclass
class DedicatedFilterBank(_MonitorRecord):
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
            **self._monitor_summary(),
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


def _output_directions(bj: BeardJonesFilter) -> np.ndarray:
    """Output directions ``C A^(nu_j - 1) f_j`` of the filter's directions (``C f_j`` for
    detection order one): the residual of direction ``j`` stays in their span."""
    Ad = np.asarray(bj.design_model.A, float)
    Cd = np.asarray(bj.design_model.C, float)
    cols = []
    for j, o in enumerate(bj.analysis.detection_orders):
        v = np.asarray(bj.fault_directions, float)[:, j].copy()
        for _ in range(max(o, 1) - 1):
            v = Ad @ v
            v = v / max(np.linalg.norm(v), 1e-300)
        cols.append(Cd @ v)
    return np.column_stack(cols)


def _bank_direction(bj: BeardJonesFilter, f: Any, lay: _Layout, Sig: np.ndarray,
                    A0: np.ndarray, C0: np.ndarray, plant_stable: bool, discrete: bool, p: int):
    """Unit residual direction ``p_i`` orthogonal to ``C F_others`` maximising the H2 ratio
    (white fault ``i``) / (sensor noise) (generalised symmetric eigenproblem); the direction
    of fault ``i``'s first Markov parameter when no finite H2 norm exists. Returns
    ``(p_i, G, C_filter)``."""
    n0 = A0.shape[0]
    CF = _output_directions(bj)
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


# --------------------------------------------------------------------------- automatic bank
_ANALYSIS_KEYS = ("disturbance", "alpha", "augment", "rank_tol", "marginal_tol")
DECOUPLED_TOL = 1e-8
"""A measured cross gain (relative to its row's largest) below this counts as decoupled."""


def _obstacle(rep: Any, exc: Exception, higher_order: bool) -> str:
    """Name of the condition that makes one filter for the whole set impossible."""
    if rep is None:
        return "design"
    if rep.n_faults > rep.n_outputs:
        return "more_faults_than_outputs"
    if any(o == 0 for o in rep.detection_orders):
        return "undetectable"
    if any(o > 1 for o in rep.detection_orders) and not higher_order:
        return "detection_order"
    if rep.rank_CF < rep.n_faults:
        return "rank_CF"
    if "unstable" in rep.fixed_classification:
        return "unstable_fixed_eigenvalues"
    if "appended system" in str(exc):
        return "appended_unobservable"
    return "design"


def _analysis(sys: control.StateSpace, specs: list, names: list[str], kwargs: dict) -> Any:
    from .bj_analysis import analyze_detectability

    akw = {k: kwargs[k] for k in _ANALYSIS_KEYS if k in kwargs}
    try:
        return analyze_detectability(sys, specs, names=names, **akw)
    except (DetectabilityError, DesignError, ModelError):
        return None


def _single_attempt(sys, specs, names, eigenvalues, kwargs) -> tuple[Any, dict[str, Any]]:
    """Design one filter for the whole set; on failure name the condition (the bank's
    reason to exist). Returns ``(filter or None, record)``."""
    rep = _analysis(sys, specs, names, kwargs)
    rec: dict[str, Any] = {
        "mutually_detectable": None if rep is None else bool(rep.mutually_detectable),
        "n_unstable_fixed": None if rep is None else rep.fixed_classification.count("unstable"),
        "detection_orders": None if rep is None else list(rep.detection_orders),
    }
    try:
        bj = design_beard_jones(sys, specs, eigenvalues, names=names, **kwargs)
    except (DetectabilityError, DesignError) as exc:
        rec.update(possible=False, error=type(exc).__name__, message=str(exc),
                   condition=_obstacle(rep, exc, bool(kwargs.get("higher_order"))))
        return None, rec
    rec.update(possible=True, error=None, message="", condition=None)
    return bj, rec


def _groups(sys, specs, names, kwargs) -> list[list[str]]:
    """Greedy partition into mutually detectable groups (Beard: output separable, no
    unstable fixed eigenvalue, together with the unmonitored directions)."""
    groups: list[list[int]] = []
    high = bool(kwargs.get("higher_order"))
    for j in range(len(specs)):
        for g in groups:
            rep = _analysis(sys, [specs[i] for i in g + [j]], [names[i] for i in g + [j]],
                            kwargs)
            if rep is not None and rep.output_separable and "unstable" not in \
                    rep.fixed_classification and (high or max(rep.detection_orders) == 1):
                g.append(j)
                break
        else:
            groups.append([j])
    return [[names[i] for i in g] for g in groups]


def _bank_candidates(sys, i: int, specs, names, ev, max_size: int, kwargs, attempts: list):
    """Filters for fault ``i`` blind to the largest sets of other faults they can confine
    (all of them when possible): every designable set of that size, as
    ``[(blind indices, BeardJonesFilter), ...]``."""
    from itertools import combinations

    others = [j for j in range(len(specs)) if j != i]
    for size in range(min(len(others), max_size), 0, -1):
        found = []
        for S in combinations(others, size):
            try:
                bj = design_beard_jones(
                    sys, [specs[j] for j in S], None if ev is None else [ev[j] for j in S],
                    names=[names[j] for j in S], **kwargs)
            except (DetectabilityError, DesignError) as exc:
                attempts.append({"fault": names[i], "blind_to": [names[j] for j in S],
                                 "error": f"{type(exc).__name__}: {exc}"})
                continue
            found.append((list(S), bj))
        if found:
            return found
    raise DetectabilityError(
        f"bank: no Beard-Jones filter for {names[i]!r} can be made blind to any other fault "
        f"(at most {max_size} direction(s) can be confined with {sys.noutputs} outputs and "
        f"the unmonitored directions); attempts: "
        + "; ".join(f"{a['blind_to']}: {a['error'][:120]}" for a in attempts[-3:]))


def _choose_blind_sets(cands: list[list], k: int) -> list[int]:
    """One candidate per filter such that the most single faults, then the most fault
    modes, have a unique signature (exhaustive up to 4096 combinations, else the first)."""
    from itertools import combinations, product

    sizes = [len(c) for c in cands]
    if int(np.prod(sizes)) > 4096:
        return [0] * k
    modes = [c for r in range(k + 1) for c in combinations(range(k), r)]
    best, best_score = [0] * k, (-1, -1)
    for pick in product(*[range(n) for n in sizes]):
        inc = np.ones((k, k), int)
        for i, c in enumerate(pick):
            inc[i, cands[i][c][0]] = 0
        sig = [tuple((inc[:, list(m)].sum(axis=1) > 0).astype(int)) for m in modes]
        uniq = [sig.count(x) == 1 for x in sig]
        score = (sum(u for m, u in zip(modes, uniq) if len(m) == 1), sum(uniq))
        if score > best_score:
            best, best_score = list(pick), score
    return best


def _cross_gain(sys, mon: control.StateSpace, lay: _Layout, flist, freqs: np.ndarray):
    """Peak gain over ``freqs`` from each fault to each output of ``mon`` (plant and
    monitor in series; the monitor's known inputs cancel), rows scaled by their maximum."""
    from ..models.frequency import frequency_response

    A0, C0 = np.asarray(sys.A, float), np.asarray(sys.C, float)
    n0, nm = A0.shape[0], mon.nstates
    Am, Bm = np.asarray(mon.A, float), np.asarray(mon.B, float)
    Cm, Dm = np.asarray(mon.C, float), np.asarray(mon.D, float)
    ycols = [list(mon.input_labels).index(lab) for lab in lay.output_labels]
    By, Dyy = Bm[:, ycols], Dm[:, ycols]
    Fb = np.column_stack([f.b for f in flist])
    Fd = np.column_stack([f.d for f in flist])
    ser = control.ss(np.block([[A0, np.zeros((n0, nm))], [By @ C0, Am]]),
                     np.vstack([Fb, By @ Fd]), np.hstack([Dyy @ C0, Cm]), Dyy @ Fd,
                     mon.dt if is_discrete(mon) else 0)
    H = np.abs(frequency_response(ser, freqs))
    peak = H.max(axis=0)
    return peak / np.maximum(peak.max(axis=1, keepdims=True), 1e-300)


def _freqs(sys, freqs_hz: Any) -> np.ndarray:
    if freqs_hz is not None:
        return np.asarray(freqs_hz, float).ravel()
    top = 1000.0 if not is_discrete(sys) else min(1000.0, 0.45 / float(sys.dt))
    return np.geomspace(1.0, top, 40)


def design_filter_bank(
    sys: control.StateSpace,
    faults: Any,
    eigenvalues: Sequence[float] | np.ndarray | None = None,
    *,
    scheme: str = "auto",
    noise_rms: Any = None,
    noise_covariance: Any = None,
    names: Sequence[str] | None = None,
    freqs_hz: Any = None,
    **kwargs: Any,
):
    """Beard-Jones filters for a fault set, a bank when one filter cannot do it (Ch. III/V).

    "Not all systems are mutually detectable, however in systems where it is not;
    multiple BJ filters are designed and operated in parallel" (Ch. III / V). The bank
    keeps the automaton's discrete residual vector of eq. 3-21 (one entry per fault):
    filter ``i`` is designed with the *other* faults (and every unmonitored direction,
    e.g. an unknown disturbance) as its Beard-Jones directions, and its residual is
    projected off their output directions (as :func:`design_dedicated_bank`), so output
    ``i`` is exactly blind to them. When the outputs cannot confine all the others
    (``k - 1 + n_unmonitored >= p``) or that design fails, filter ``i`` is blind to the
    largest subset it can confine, and the bank is a *structured residual set*: its
    incidence matrix says which output sees which fault, and :meth:`FilterBank.decode`
    isolates the fault modes with a unique signature.

    Why not Beard's partition into mutually detectable groups (one filter per group):
    a group's filter confines only its own faults, so a fault of another group drives
    its residual in arbitrary directions, including those of its own faults; eq. 3-21
    would then fire for faults that are not there. The partition is reported
    (``groups``) because it shows why one filter fails; isolation needs decoupling.

    Parameters
    ----------
    sys, faults, eigenvalues, names
        As :func:`design_beard_jones` (``eigenvalues``: one per monitored fault, order one,
        no unmonitored directions; handed to the filters that confine that fault).
    scheme : {"auto", "bank"}
        ``"auto"``: one filter when the whole set designs (scheme ``"single"``), the bank
        otherwise; ``"bank"``: always the bank.
    noise_rms, noise_covariance
        Sensor noise for the SNR-optimal projections (:func:`design_dedicated_bank`).
    freqs_hz : array_like, optional
        Frequencies of the measured cross gains (default 40 log-spaced, 1 Hz .. 1 kHz or
        0.45 / dt).
    **kwargs
        Options of :func:`design_beard_jones` (``disturbance="fault"`` for an unknown
        disturbance, ``higher_order``, ``alpha``, ``q``, ``r``, ...).

    Returns
    -------
    FilterBank

    Raises
    ------
    ModelError
        Bad input (a disturbance listed as a monitored fault, wrong eigenvalues).
    DetectabilityError
        A fault for which no filter can be made blind to any other fault, or a bank whose
        single faults are not isolable (two faults with the same signature).
    DesignError
        A measured cross gain where the incidence says 0 (decoupling not achieved).
    """
    from .bj_records import FilterBank

    if scheme not in ("auto", "bank"):
        raise ModelError(f"scheme must be 'auto' or 'bank', got {scheme!r}")
    sys = check_statespace(sys)
    discrete = is_discrete(sys)
    lay = _Layout(sys, kwargs.get("disturbance", "known"))
    flist = _parse_faults(sys, faults, lay, names)
    mon_f = [f for f in flist if f.monitored]
    n_unmon = len(flist) - len(mon_f)
    if any(f.kind == "disturbance" for f in mon_f):
        raise ModelError("a disturbance is not a monitored fault; pass disturbance='fault' "
                         "to decouple an unknown disturbance")
    k, p = len(mon_f), sys.noutputs
    names_m = [f.name for f in mon_f]
    specs = [f"u{f.index + 1}" if f.kind == "actuator" else f"y{f.index + 1}"
             if f.kind == "sensor" else {"direction": f.b, "output": f.d, "name": f.name}
             for f in mon_f]
    ev = None
    if eigenvalues is not None:
        ev = [float(x) for x in np.asarray(eigenvalues, float).ravel()]
        if len(ev) != k or n_unmon:
            raise ModelError(f"eigenvalues: one per monitored fault ({k}) and no unmonitored "
                             f"directions ({n_unmon}); got {len(ev)}")
    Sig = _noise_covariance(noise_covariance, noise_rms, p)
    single, single_rec = _single_attempt(sys, specs, names_m, ev, kwargs)
    groups = _groups(sys, specs, names_m, kwargs) if single is None else [list(names_m)]
    A0, C0 = np.asarray(sys.A, float), np.asarray(sys.C, float)
    eig_p = np.linalg.eigvals(A0)
    plant_stable = bool(np.all(np.abs(eig_p) < 1.0) if discrete else np.all(eig_p.real < 0))
    attempts: list[dict] = []
    if single is not None and (scheme == "auto" or k == 1):
        filters, blind = [single], [list(range(k))]
        mon = single.monitor
        P = np.asarray(single.projection, float)[[single.all_fault_names.index(nm)
                                                  for nm in names_m]]
        incidence = np.eye(k, dtype=int)
        name = "single"
    else:
        filters, blind, mon, P, incidence, name = _assemble_bank(
            sys, specs, names_m, ev, p - 1 - n_unmon, kwargs, attempts, mon_f, lay, Sig, A0,
            C0, plant_stable, discrete)
    return _finish_bank(FilterBank, sys, name, filters, blind, names_m, incidence, P, mon,
                        single_rec, groups, lay, mon_f, Sig, A0, C0, plant_stable, discrete,
                        _freqs(sys, freqs_hz), attempts)


def _assemble_bank(sys, specs, names_m, ev, max_size, kwargs, attempts, mon_f, lay, Sig, A0,
                   C0, plant_stable: bool, discrete: bool):
    """Filters of the bank (blind sets chosen for isolability), their SNR-optimal
    projections and the block-diagonal monitor. Returns
    ``(filters, blind, monitor, projections, incidence, scheme)``."""
    k, p = len(mon_f), sys.noutputs
    blocks, filters, blind, P = [], [], [], np.zeros((k, p))
    cands = [_bank_candidates(sys, i, specs, names_m, ev, max_size, kwargs, attempts)
             for i in range(k)]
    for i, c in enumerate(_choose_blind_sets(cands, k)):
        S, bj = cands[i][c]
        pi, G, Cf = _bank_direction(bj, mon_f[i], lay, Sig, A0, C0, plant_stable, discrete, p)
        P[i] = pi
        filters.append(bj)
        blind.append(S)
        blocks.append((G, np.asarray(bj.filter.B, float), pi[None, :] @ Cf,
                       pi[None, :] @ np.asarray(bj.filter.D, float)))
    in_labels = list(filters[0].filter.input_labels)
    mon = control.ss(
        sla.block_diag(*[b[0] for b in blocks]), np.vstack([b[1] for b in blocks]),
        sla.block_diag(*[b[2] for b in blocks]), np.vstack([b[3] for b in blocks]),
        sys.dt if discrete else 0, inputs=in_labels, outputs=[f"f{i + 1}" for i in range(k)],
        states=[f"b{i + 1}_{lab}" for i, bj in enumerate(filters)
                for lab in bj.filter.state_labels], name="beard_jones_bank_monitor")
    incidence = np.ones((k, k), dtype=int)
    for i, S in enumerate(blind):
        incidence[i, S] = 0
    name = "dedicated" if all(len(S) == k - 1 for S in blind) else "structured"
    return filters, blind, mon, P, incidence, name


def _finish_bank(FilterBank, sys, scheme, filters, blind, names_m, incidence, P, mon,
                 single_rec, groups, lay, mon_f, Sig, A0, C0, plant_stable, discrete, freqs,
                 attempts):
    """Measured cross gains (the defining property of the bank: 0 where the incidence is
    0), isolability, H2 bookkeeping, and the record."""
    k = len(names_m)
    cross = _cross_gain(sys, mon, lay, mon_f, freqs)
    zero = incidence == 0
    worst_zero = float(np.max(cross[zero])) if np.any(zero) else 0.0
    weakest_one = float(np.min(cross[~zero]))
    if worst_zero > DECOUPLED_TOL:
        i, j = np.argwhere(zero & (cross == worst_zero))[0]
        raise DesignError(
            f"bank output {i + 1} is meant to be blind to {names_m[j]!r} but its measured "
            f"gain is {worst_zero:.2e} of the row's largest (> {DECOUPLED_TOL:g})")
    Am, Bm = np.asarray(mon.A, float), np.asarray(mon.B, float)
    Cm, Dm = np.asarray(mon.C, float), np.asarray(mon.D, float)
    try:
        _, noise_h2, cross_h2 = _bank_h2(Am, Bm, Cm, Dm, list(mon.input_labels), lay, mon_f,
                                         Sig, A0, C0, plant_stable, discrete)
    except DesignError:  # marginal (fixed s = 0) eigenvalues: no finite H2 norm
        noise_h2, cross_h2 = np.full(k, np.inf), np.full((k, k), np.nan)
    fault_h2 = np.diag(cross_h2).copy()
    with np.errstate(divide="ignore", invalid="ignore"):
        snr = fault_h2 / noise_h2
    bank = FilterBank(
        scheme=scheme, filters=filters, blind_to=[[names_m[j] for j in S] for S in blind]
        if scheme != "single" else [[] for _ in range(k)], fault_names=list(names_m),
        residual_names=list(names_m) if scheme != "structured"
        else [f"r{i + 1}" for i in range(k)], incidence=incidence, cross_gain=cross,
        projections=P, monitor=mon, single_filter=single_rec, groups=groups, snr=snr,
        noise_h2=noise_h2, fault_h2=fault_h2, info={})
    single_iso = {nm: ok for nm, ok in bank.isolable_modes(max_faults=1).items() if nm != "none"}
    if not all(single_iso.values()):
        bad = [nm for nm, ok in single_iso.items() if not ok]
        raise DetectabilityError(
            f"bank ({scheme}): faults {bad} have the same residual signature (incidence "
            f"{incidence.tolist()}): not isolable")
    bank.info.update({
        "scheme": scheme,
        "max_decoupled_gain": worst_zero,
        "min_coupled_gain": weakest_one,
        "cross_gain_frequencies_hz": [float(freqs[0]), float(freqs[-1]), int(freqs.size)],
        "invariance_residual": [float(f.info["invariance_residual"]) for f in filters],
        "max_filter_eigenvalue": float(stability_margin(np.linalg.eigvals(Am), discrete))
        if Am.size else None,
        "isolable_modes": bank.isolable_modes(),
        "rejected_designs": attempts,
        "unmonitored_directions": [nm for nm in filters[0].all_fault_names
                                   if nm not in filters[0].fault_names],
    })
    return bank
