"""Parametric (multiplicative) faults: system library, RLS detection, parametric Beard-Jones.

Chapter VI (manuscript 5): a mass added at midspan of the beam (eq. 6-14,
``dM = m phi phi^T``) or a stiffness change is a *parametric* fault. Two detectors:

* **RLS** on the modal parameters ``a_n = 2 zeta_n omega_n``, ``omega_n^2`` of eq. 6-5
  (:class:`~ftavc.fdi.rls.ContinuousRLS`); a change of a parameter beyond a threshold
  sets a bit of the *discrete residual vector*, and the automaton of Figure 6-3 moves
  to the entry of the **system library** whose parameters the estimates match, which
  selects the matching controller of the **controller library**
  (:class:`RLSDetector`).
* **Beard-Jones** (eq. 6-9..6-11): ``x' = (A + Delta A) x + B u`` is written as
  ``x' = A x + B u + sum_i (Delta a_i) x_i``, so the columns of ``Delta A`` (or their
  dominant directions, by SVD) are fault directions of an actuator-like fault whose
  "magnitude" ``x_i(t)`` is a state (:func:`design_parametric_beard_jones`).

Library keys are named cases (``"nominal"``, ``"added_mass"``). Their integer codes:
:meth:`SystemLibrary.code` is the index in the library (``nominal = 0``,
``added_mass = 1``; the dissertation's finite states 1, 2 are ``code + 1``). The
simulator (:mod:`ftavc.simulation`) accepts any hashable mode key and records
non-:class:`~ftavc.modes.FaultMode` keys with codes ``2**m + k`` (``m`` = number of
actuators, ``k`` = order of first use), listed in ``result.mode_names``; with three
actuators and ``initial_mode="nominal"`` that is ``nominal = 8``, ``added_mass = 9``.
:meth:`SystemLibrary.simulator_codes` returns that mapping.

Because RLS is nonlinear it cannot live inside the LTI block simulator: detection is
run causally on the recorded signals, and the loop is re-simulated with the switch
scheduled at the detection time (exact, since nothing before the switch depends on
it; :func:`run_added_mass_scenario` checks it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from .._validation import check_positive
from ..exceptions import DesignError, ModelError
from ..models.beam import PiezoBeam
from ..models.signals import input_indices, output_indices
from .rls import ContinuousRLS, ModalRegressionModel, RLSResult

__all__ = [
    "ParametricBeardJones",
    "ParametricCase",
    "ParametricDetection",
    "RLSDetector",
    "SystemLibrary",
    "added_mass_case",
    "delta_a",
    "design_controller_library",
    "design_parametric_beard_jones",
    "isolation_analysis",
    "run_added_mass_scenario",
    "run_parametric_scenario",
    "stiffness_case",
]


# --------------------------------------------------------------------------- cases
@dataclass(frozen=True)
class ParametricCase:
    """One entry of the system library: a named beam model."""

    name: str
    beam: PiezoBeam
    description: str = ""

    def statespace(self) -> control.StateSpace:
        """Ritz-coordinate model (same states/labels for every case, so the simulator
        can switch plants at a time with the state carried over)."""
        return self.beam.statespace()

    @property
    def natural_frequencies_hz(self) -> np.ndarray:
        return self.beam.natural_frequencies_hz

    @property
    def modal_parameters(self) -> np.ndarray:
        """``(N, 2)``: ``[a_n, omega_n^2]`` of eq. 6-5 (``a_n = 2 zeta_n omega_n``)."""
        w, _ = self.beam.eigen()
        return np.column_stack([2 * self.beam.damping_ratios * w, w**2])


def added_mass_case(
    beam: PiezoBeam, fraction: float = 0.1, position: float | None = None,
    name: str = "added_mass",
) -> ParametricCase:
    """Point mass ``fraction * beam mass`` at ``position`` (default midspan), eq. 6-14."""
    check_positive(fraction, "fraction")
    L = beam.beam.length
    z = L / 2 if position is None else float(position)
    m = fraction * beam.beam.mass
    return ParametricCase(
        name, beam.with_point_mass(m, z),
        f"point mass {m:.4g} kg ({100 * fraction:g}% of the beam) at {z:.4g} m",
    )


def stiffness_case(
    beam: PiezoBeam, factor: float, x1: float | None = None, x2: float | None = None,
    name: str = "stiffness_change",
) -> ParametricCase:
    """Bending stiffness EI times ``factor`` over ``[x1, x2]`` (whole beam by default)."""
    where = "the whole beam" if x1 is None and x2 is None else f"[{x1}, {x2}] m"
    return ParametricCase(
        name, beam.with_stiffness_change(factor, x1, x2), f"EI x {factor:g} over {where}"
    )


class SystemLibrary:
    """Nominal and faulty models keyed by case name (Figure 6-3's system library).

    Parameters
    ----------
    cases : sequence of ParametricCase
        The first entry is the nominal model; names must be unique.

    Examples
    --------
    >>> from ftavc.models import preset
    >>> lib = SystemLibrary.added_mass(preset("m1", n_modes=3))
    >>> lib.names, lib.code("added_mass"), lib.finite_state("added_mass")
    (['nominal', 'added_mass'], 1, 2)
    """

    def __init__(self, cases: Sequence[ParametricCase]) -> None:
        cases = list(cases)
        if not cases:
            raise ModelError("a system library needs at least the nominal case")
        names = [c.name for c in cases]
        if len(set(names)) != len(names):
            raise ModelError(f"system library case names must be unique, got {names}")
        n0 = cases[0].beam.n_modes
        for c in cases:
            if not isinstance(c, ParametricCase):
                raise ModelError(f"cases must be ParametricCase, got {type(c).__name__}")
            if c.beam.n_modes != n0 or c.beam.input_names != cases[0].beam.input_names:
                raise ModelError(
                    f"case {c.name!r} has a different number of modes or inputs than "
                    f"{cases[0].name!r}"
                )
        self.cases = cases
        self._index = {c.name: i for i, c in enumerate(cases)}

    @classmethod
    def added_mass(
        cls, beam: PiezoBeam, fraction: float = 0.1, position: float | None = None
    ) -> SystemLibrary:
        """``["nominal", "added_mass"]``: the two cases of Chapter VI."""
        return cls([ParametricCase("nominal", beam, "nominal beam"),
                    added_mass_case(beam, fraction, position)])

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cases]

    @property
    def nominal(self) -> ParametricCase:
        return self.cases[0]

    def __getitem__(self, name: str) -> ParametricCase:
        try:
            return self.cases[self._index[name]]
        except KeyError:
            raise ModelError(f"no case {name!r} in the system library {self.names}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __len__(self) -> int:
        return len(self.cases)

    def code(self, name: str) -> int:
        """Index of the case (``nominal = 0``)."""
        self[name]
        return self._index[name]

    def finite_state(self, name: str) -> int:
        """The dissertation's finite-state number (Figures 6-4, 6-6): ``code + 1``."""
        return self.code(name) + 1

    def simulator_codes(self, n_actuators: int) -> dict[str, int]:
        """Codes the simulator records for these keys when they are used in library order
        (``2**n_actuators + index``)."""
        return {nm: (1 << n_actuators) + i for i, nm in enumerate(self.names)}

    def statespace(self, name: str) -> control.StateSpace:
        return self[name].statespace()

    def frequencies_hz(self) -> np.ndarray:
        """``(n_cases, N)`` natural frequencies."""
        return np.vstack([c.natural_frequencies_hz for c in self.cases])

    def regression_model(self) -> ModalRegressionModel:
        """Known numerators of the *nominal* model (what an on-line estimator knows)."""
        return ModalRegressionModel.from_beam(self.nominal.beam)


def design_controller_library(
    library: SystemLibrary, Ws: Any = 1.0, Wm: Any = None, R: Any = 1.0, **options: Any
) -> tuple[dict[str, control.StateSpace], dict[str, dict]]:
    """One Levine-Athans output-feedback controller per case (eq. 6-12, 6-13).

    Returns ``(controllers, records)``: ``controllers[name]`` is a 0-state StateSpace
    ``y1..ym -> u1..um`` with ``D = -K`` (project convention), ``records[name]`` the
    design record (``converged``, cost, closed-loop abscissa).
    """
    from ..controllers import output_feedback, state_weight, static_controller

    ctrl: dict[str, control.StateSpace] = {}
    recs: dict[str, dict] = {}
    for c in library.cases:
        sys = c.statespace()
        Q = state_weight(sys, Ws=Ws, Wm=Wm)
        res = output_feedback(sys, Q, R, **options)
        iu = input_indices(sys, "u")
        K = np.asarray(res.gain)
        Acl = np.asarray(sys.A) - np.asarray(sys.B)[:, iu] @ K @ np.asarray(sys.C)
        rec = dict(res.record)
        rec["abscissa"] = float(np.max(np.linalg.eigvals(Acl).real))
        if rec["abscissa"] >= 0:
            raise DesignError(f"controller for case {c.name!r} does not stabilise its model")
        ctrl[c.name] = static_controller(
            K, inputs=list(sys.output_labels), outputs=[sys.input_labels[i] for i in iu],
            name=f"sof_{c.name}",
        )
        recs[c.name] = rec
    return ctrl, recs


# --------------------------------------------------------------------------- RLS detection
@dataclass
class ParametricDetection:
    """Discrete residual and finite state over time (Figure 6-4).

    Attributes
    ----------
    t : (T,) times
    mode : (T,) int
        Library code of the active case at each sample.
    discrete_residual : (T, N) int8
        Bit ``n`` = ``|f_n_hat / f_n(active case) - 1| > threshold_n`` (after debounce).
    deviation : (T, N)
        ``f_n_hat / f_n(nominal) - 1``.
    switch_samples : list of int
        Samples at which the automaton changed mode (the new mode holds from the next
        sample).
    names : list of str
        Library names (``mode`` indexes into it).
    """

    t: np.ndarray
    mode: np.ndarray
    discrete_residual: np.ndarray
    deviation: np.ndarray
    switch_samples: list[int]
    names: list[str]
    info: dict = field(default_factory=dict)

    @property
    def switch_times(self) -> np.ndarray:
        return self.t[np.asarray(self.switch_samples, dtype=int)]

    @property
    def n_switches(self) -> int:
        return len(self.switch_samples)

    def detection_time(self, after: float = 0.0) -> float:
        """Time of the first switch at or after ``after`` (NaN if none)."""
        st = self.switch_times
        st = st[st >= after]
        return float(st[0]) if st.size else float("nan")

    def mode_names(self) -> list[str]:
        return [self.names[int(c)] for c in self.mode]

    def alarm_time(self, after: float = 0.0) -> float:
        """First time at or after ``after`` with a bit of the discrete residual set (the
        estimates left the active case: *detection*; the switch, which needs a library
        case that matches, may come later). NaN if none."""
        k = np.flatnonzero(self.discrete_residual.any(axis=1) & (self.t >= after))
        return float(self.t[k[0]]) if k.size else float("nan")


@dataclass
class RLSDetector:
    """Discrete residual from RLS frequency estimates and the system-library automaton.

    In mode ``k`` the bit of mode ``n`` is set when the estimate departs from case
    ``k``'s natural frequency by more than ``threshold`` (relative) for ``debounce``
    seconds. When any bit is set the automaton moves to the library case that matches
    every estimate within the threshold (the closest one if several); if none does,
    it stays and records an *unknown change* (Figure 6-3 with a system library).

    Parameters
    ----------
    library : SystemLibrary
    threshold : float or (N,) array
        Relative frequency change per mode (default 2%).
    debounce : float
        Seconds a bit condition must persist (default 0.05 s).
    arm_time : float
        No decisions before this time (start-up of the estimator, default 0.5 s).
    modes : sequence of int, optional
        Modes (0-based) that take part (default all).
    """

    library: SystemLibrary
    threshold: float | Sequence[float] = 0.02
    debounce: float = 0.05
    arm_time: float = 0.5
    modes: Sequence[int] | None = None

    def evaluate(self, result: RLSResult, initial: str = "nominal") -> ParametricDetection:
        f = result.frequencies_hz
        T, N = f.shape
        ref = self.library.frequencies_hz()
        if ref.shape[1] != N:
            raise ModelError(f"estimates have {N} modes, the library {ref.shape[1]}")
        th = np.broadcast_to(np.asarray(self.threshold, float), (N,)).copy()
        check_positive(th, "threshold")
        use = np.zeros(N, bool)
        use[list(range(N)) if self.modes is None else list(self.modes)] = True
        dt = float(result.t[1] - result.t[0]) if T > 1 else 1.0
        n_deb = max(1, int(round(self.debounce / dt)))
        mode = self.library.code(initial)
        dev_all = f[:, None, :] / ref[None, :, :] - 1.0  # (T, cases, N)
        with np.errstate(invalid="ignore"):
            out_of = ~(np.abs(dev_all) <= th)  # NaN counts as out of band
        out_of &= use[None, None, :]
        modes = np.zeros(T, dtype=np.int64)
        bits = np.zeros((T, N), dtype=np.int8)
        count = np.zeros(N, dtype=np.int64)
        switches: list[int] = []
        unknown: list[float] = []
        for k in range(T):
            modes[k] = mode
            if result.t[k] < self.arm_time:
                continue
            cond = out_of[k, mode]
            count = np.where(cond, count + 1, 0)
            b = count >= n_deb
            bits[k] = b
            if b.any():
                ok = ~out_of[k].any(axis=1)
                ok[mode] = False
                if ok.any():
                    score = np.nanmax(np.abs(dev_all[k]) / th, axis=1)
                    score[~ok] = np.inf
                    mode = int(np.argmin(score))
                    switches.append(k)
                    count[:] = 0
                elif not unknown or unknown[-1] != result.t[k - 1]:
                    unknown.append(float(result.t[k]))
        return ParametricDetection(
            t=result.t, mode=modes, discrete_residual=bits,
            deviation=f / ref[0][None, :] - 1.0, switch_samples=switches,
            names=self.library.names,
            info={"threshold": th, "debounce": self.debounce, "arm_time": self.arm_time,
                  "unknown_change_times": unknown[:20]},
        )


# --------------------------------------------------------------------------- Beard-Jones
def delta_a(nominal: control.StateSpace | PiezoBeam,
            faulty: control.StateSpace | PiezoBeam) -> np.ndarray:
    """``Delta A = A_faulty - A_nominal`` (same state coordinates), eq. 6-9."""
    A0 = np.asarray((nominal.statespace() if isinstance(nominal, PiezoBeam) else nominal).A)
    A1 = np.asarray((faulty.statespace() if isinstance(faulty, PiezoBeam) else faulty).A)
    if A0.shape != A1.shape:
        raise ModelError(f"nominal and faulty A have shapes {A0.shape} and {A1.shape}")
    return A1 - A0


@dataclass
class ParametricBeardJones:
    """A Beard-Jones filter whose fault directions come from ``Delta A`` (eq. 6-10).

    Attributes
    ----------
    filter : BeardJonesFilter
        The design of :func:`ftavc.fdi.design_beard_jones` (``.analysis`` is its
        detectability report).
    delta_A : (n, n) array
    directions : (n, k) array
        Fault directions used (unit vectors).
    singular_values : array
        Of ``Delta A`` (all of them).
    captured : float
        ``sqrt(sum sigma_i^2, i <= k) / ||Delta A||_F``: share of ``Delta A`` the
        directions represent.
    fault_signal : (k, n) array
        Row ``i`` maps the state to the fault "magnitude" ``mu_i = sigma_i v_i^T x``
        (``Delta A x = sum_i directions[:, i] mu_i``).
    """

    filter: Any
    delta_A: np.ndarray
    directions: np.ndarray
    singular_values: np.ndarray
    captured: float
    fault_signal: np.ndarray
    info: dict = field(default_factory=dict)

    @property
    def monitor(self) -> control.StateSpace:
        return self.filter.monitor

    @property
    def analysis(self):
        return self.filter.analysis

    @property
    def fault_names(self) -> list[str]:
        return list(self.filter.fault_names)


def design_parametric_beard_jones(
    nominal: control.StateSpace | PiezoBeam,
    faulty: control.StateSpace | PiezoBeam | np.ndarray,
    *,
    n_directions: int | None = 1,
    use: str = "svd",
    names: Sequence[str] | None = None,
    eigenvalues: Sequence[float] | None = None,
    rank_tol: float = 1e-9,
    **kwargs: Any,
) -> ParametricBeardJones:
    """Beard-Jones filter for a parametric fault (eq. 6-9..6-11).

    Parameters
    ----------
    nominal : StateSpace or PiezoBeam
        Design model (the filter is the nominal observer).
    faulty : StateSpace, PiezoBeam or (n, n) array
        The faulty model (same coordinates), or ``Delta A`` itself.
    n_directions : int or None
        ``use="svd"``: number of dominant left singular vectors of ``Delta A`` taken as
        fault directions (default 1: a point mass gives ``Delta A`` of rank <= N, in
        practice rank one in the q-acceleration rows). ``None``: every singular value
        above ``rank_tol * sigma_1``.
    use : {"svd", "columns"}
        ``"columns"``: the nonzero columns ``Delta a_i`` themselves (eq. 6-10, one
        direction per state; usually not output separable -- the analysis says so).
    names : sequence of str, optional
        Fault names (default ``"dA1"``, ``"dA2"``... ; one direction: ``"added_mass"``).
    eigenvalues : sequence of float, optional
        Detection-space eigenvalues (see :func:`~ftavc.fdi.design_beard_jones`).
    **kwargs
        Passed to :func:`~ftavc.fdi.design_beard_jones`.

    Returns
    -------
    ParametricBeardJones
    """
    from .beard_jones import design_beard_jones

    sys0 = nominal.statespace() if isinstance(nominal, PiezoBeam) else nominal
    if "detection_hz" not in kwargs:
        # mu(t) = sigma v^T x oscillates at the modal frequencies: put the detection
        # pole above them so that the residual follows the fault signal
        wmax = float(np.max(np.abs(np.linalg.eigvals(np.asarray(sys0.A)))))
        kwargs["detection_hz"] = 2.0 * wmax / (2 * np.pi)
    if isinstance(faulty, np.ndarray):
        dA = np.asarray(faulty, float)
        if dA.shape != (sys0.nstates, sys0.nstates):
            raise ModelError(f"Delta A must be {sys0.nstates} x {sys0.nstates}, got {dA.shape}")
    else:
        dA = delta_a(sys0, faulty)
    if not np.any(dA):
        raise ModelError("Delta A is zero: the faulty model equals the nominal one")
    U, S, Vt = np.linalg.svd(dA)
    if use == "svd":
        k = int(np.sum(S > rank_tol * S[0])) if n_directions is None else int(n_directions)
        if not 1 <= k <= dA.shape[0]:
            raise ModelError(f"n_directions must be in 1..{dA.shape[0]}, got {n_directions}")
        F = U[:, :k]
        mu = S[:k, None] * Vt[:k]
        captured = float(np.sqrt(np.sum(S[:k] ** 2)) / np.linalg.norm(S))
    elif use == "columns":
        cols = [i for i in range(dA.shape[1]) if np.linalg.norm(dA[:, i]) > 0]
        nrm = np.array([np.linalg.norm(dA[:, i]) for i in cols])
        F = dA[:, cols] / nrm
        mu = np.zeros((len(cols), dA.shape[1]))
        for r, (i, s) in enumerate(zip(cols, nrm)):
            mu[r, i] = s
        captured = 1.0
    else:
        raise ModelError(f"use must be 'svd' or 'columns', got {use!r}")
    k = F.shape[1]
    if names is None:
        names = ["added_mass"] if k == 1 else [f"dA{i + 1}" for i in range(k)]
    bj = design_beard_jones(sys0, F, eigenvalues=eigenvalues, names=list(names), **kwargs)
    return ParametricBeardJones(
        filter=bj, delta_A=dA, directions=F, singular_values=S, captured=captured,
        fault_signal=mu,
        info={"use": use, "n_directions": k, "rank_dA": int(np.sum(S > rank_tol * S[0]))},
    )


# --------------------------------------------------------------------------- isolation
def _cos_matrix(V: np.ndarray) -> np.ndarray:
    """|cos| of the angles between the columns of V."""
    Vn = V / np.linalg.norm(V, axis=0, keepdims=True)
    return np.abs(Vn.T @ Vn)


def isolation_analysis(
    beam: PiezoBeam, positions: Sequence[float], fraction: float = 0.1
) -> dict[str, Any]:
    """Can the location of an added mass be told from these residuals?

    For a mass ``fraction`` x beam mass at each position:

    * ``freq_signature`` (P, N): relative frequency changes ``f_n'/f_n - 1`` (what the
      RLS residual sees) and ``freq_cos`` (P, P): ``|cos|`` of the angles between them;
    * ``bj_output_direction`` (ny, P): ``C f`` of the dominant ``Delta A`` direction
      (the residual direction of the Beard-Jones filter) and ``bj_cos`` (P, P);
    * ``bj_rank``: ``rank(C F)`` of all positions' directions together (at most the
      number of sensors), and the Beard-Jones analysis of that set (``bj_report``) when
      it is small enough to try;
    * ``actuator_cos`` (P, m): ``|cos|`` between each mass direction ``C f`` and each
      actuator's residual direction ``C b_i`` -- a mass fault against actuator faults.
    """
    from .beard_jones import analyze_detectability

    sys0 = beam.statespace()
    C = np.asarray(sys0.C)
    f0 = beam.natural_frequencies_hz
    sig, dirs, outdirs = [], [], []
    for z in positions:
        bm = beam.with_point_mass(fraction * beam.beam.mass, float(z))
        sig.append(bm.natural_frequencies_hz / f0 - 1.0)
        dA = delta_a(sys0, bm.statespace())
        U, _, _ = np.linalg.svd(dA)
        f = U[:, 0]
        dirs.append(f)
        outdirs.append(C @ f)
    Sg = np.array(sig)
    F = np.column_stack(dirs)
    CF = np.column_stack(outdirs)
    iu = input_indices(sys0, "u")
    CB = C @ np.asarray(sys0.B)[:, iu]
    out: dict[str, Any] = {
        "positions": np.asarray(positions, float),
        "freq_signature": Sg,
        "freq_cos": _cos_matrix(Sg.T),
        "bj_output_direction": CF,
        "bj_cos": _cos_matrix(CF),
        "bj_rank": int(np.linalg.matrix_rank(CF, tol=1e-9 * np.linalg.norm(CF, 2))),
        "n_sensors": len(output_indices(sys0, "y")),
        "actuator_cos": np.abs((CF / np.linalg.norm(CF, axis=0)).T
                               @ (CB / np.linalg.norm(CB, axis=0))),
    }
    try:
        out["bj_report"] = analyze_detectability(sys0, F)
    except (DesignError, ModelError, ValueError) as exc:  # pragma: no cover - reported
        out["bj_report"] = str(exc)
    return out


# --------------------------------------------------------------------------- scenario
def _passthrough_monitor(
    extra: control.StateSpace | None, labels: Sequence[str]
) -> control.StateSpace:
    """Monitor = ``extra`` (BJ) outputs followed by the known inputs ``labels`` (recorded)."""
    if extra is None:
        ins = list(labels)
        D = np.eye(len(ins))
        return control.ss(np.zeros((0, 0)), np.zeros((0, len(ins))), np.zeros((len(ins), 0)),
                          D, inputs=ins, outputs=[f"rec_{s}" for s in labels], name="recorder")
    ins = list(extra.input_labels)
    for s in labels:
        if s not in ins:
            ins.append(s)
    A = np.asarray(extra.A)
    B = np.zeros((A.shape[0], len(ins)))
    B[:, : extra.ninputs] = np.asarray(extra.B)
    C = np.vstack([np.asarray(extra.C), np.zeros((len(labels), A.shape[0]))])
    D = np.zeros((extra.noutputs + len(labels), len(ins)))
    D[: extra.noutputs, : extra.ninputs] = np.asarray(extra.D)
    for r, s in enumerate(labels):
        D[extra.noutputs + r, ins.index(s)] = 1.0
    outs = list(extra.output_labels) + [f"rec_{s}" for s in labels]
    return control.ss(A, B, C, D, inputs=ins, outputs=outs, name="monitor_and_recorder")


@dataclass
class _Run:
    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    d: np.ndarray
    bj: np.ndarray
    mode: np.ndarray
    mode_names: list[str]
    switch_samples: list[int]
    result: Any


def _simulate(sim, duration, faults, disturbance, noise, seed, schedule, n_bj) -> _Run:
    res = sim.run(duration, faults, disturbance=disturbance, sensor_noise=noise, seed=seed,
                  mode_schedule=schedule, initial_mode="nominal")
    raw = np.asarray(res.residual_raw)
    return _Run(t=res.t, y=np.asarray(res.y), u=np.asarray(res.u_cmd), d=raw[:, n_bj:],
                bj=raw[:, :n_bj], mode=np.asarray(res.mode), mode_names=list(res.mode_names),
                switch_samples=list(res.switch_samples), result=res)


def run_added_mass_scenario(
    beam: PiezoBeam, *, fraction: float = 0.1, position: float | None = None, **kwargs: Any
) -> dict[str, Any]:
    """Figures 6-4 / 6-6: a point mass (``fraction`` of the beam's mass at ``position``,
    default midspan) added at ``fault_time`` (default 2 s); see
    :func:`run_parametric_scenario` for the other arguments and the result."""
    lib = SystemLibrary.added_mass(beam, fraction, position)
    return run_parametric_scenario(lib, fault="added_mass", **kwargs)


def run_parametric_scenario(
    library: SystemLibrary,
    *,
    fault: str = "added_mass",
    bj_case: str | None = None,
    fault_time: float = 2.0,
    duration: float = 4.0,
    dt: float = 5e-4,
    disturbance_rms: float = 1.0,
    disturbance_band: tuple[float, float] = (1.0, 200.0),
    noise_fraction: float = 0.01,
    alpha: float = 2.0,
    rls_threshold: float = 0.02,
    rls_debounce: float = 0.05,
    bj_margin: float = 2.0,
    bj_debounce: float = 0.01,
    seed: int = 0,
    calibration_seed: int = 1,
    rls_options: Mapping[str, Any] | None = None,
    bj_options: Mapping[str, Any] | None = None,
    conditioning: Any = None,
    controllers: Mapping[str, control.StateSpace] | None = None,
) -> dict[str, Any]:
    """The plant becomes case ``fault`` of ``library`` at ``fault_time``; RLS and
    Beard-Jones detection; supervisor switch to the matching controller.

    The RLS automaton (:class:`RLSDetector`) may switch to any case of the library (the
    one the estimates match); the Beard-Jones filter (one direction, from
    ``Delta A`` of case ``bj_case``, default ``fault``) has no system library
    (Figure 6-5) and switches to ``bj_case`` when its residual crosses the threshold --
    whatever changed the plant.

    Steps: (1) a noise-free nominal run sets the sensor-noise RMS to ``noise_fraction``
    of each sensor's RMS; (2) a fault-free run with ``calibration_seed`` sets the BJ
    threshold (``bj_margin`` x its peak continuous residual, after 0.5 s; the issue-6
    :class:`~ftavc.supervisor.Supervisor` does the conditioning, threshold and debounce,
    with policy ``"latch"``); (3) the plant changes at ``fault_time`` with the controller
    left nominal; both detectors run causally on the recorded signals; (4) for each
    detector the loop is re-simulated with the switch scheduled one sample after its
    detection, and the detector is re-run on the new record to confirm it.

    Excitation: band-limited noise ``disturbance_band`` of ``disturbance_rms`` V on the
    disturbance patch (a known drive, an input of both estimators), sensor noise
    ``noise_fraction`` of each sensor's RMS, step ``dt``.

    Returns a dict with ``library``, ``controllers``, ``bj_filter`` (ParametricBeardJones),
    ``bj_threshold``, ``noise_rms``, ``base_run`` (the record without switching), and
    per method ``"rls"`` / ``"bj"``: ``detection_time`` (the decision that triggers the
    switch), ``delay`` (``detection_time - fault_time``), ``target`` (the case switched
    to), ``n_switches``, ``switch_times``, ``final_mode``, ``prefix_identical``,
    ``redetect_time``, ``run`` (re-simulated record) and, for RLS, ``estimates``
    (RLSResult on the re-simulated record), ``detection`` (ParametricDetection) and
    ``alarm_time`` / ``alarm_delay`` (first bit of the discrete residual, before a
    library case is matched); plus ``timings``.
    """
    import time

    from ..simulation import PlantChange, Simulator
    from ..simulation.faults import Disturbance, SensorNoise
    from ..supervisor.core import Conditioning, Supervisor

    t_start = time.perf_counter()
    lib = library
    if fault not in lib or lib.code(fault) == 0:
        raise ModelError(f"fault must name a non-nominal case of the library {lib.names}")
    if controllers is None:
        controllers, _ = design_controller_library(lib)
    missing = [n for n in lib.names if n not in controllers]
    if missing:
        raise ModelError(f"controller library has no entry for {missing}")
    sys0 = lib.statespace("nominal")
    sys1 = lib.statespace(fault)
    bj_case = fault if bj_case is None else bj_case
    if bj_case not in lib or lib.code(bj_case) == 0:
        raise ModelError(f"bj_case must name a non-nominal case of the library {lib.names}")
    bj_kw = {"names": [bj_case], **dict(bj_options or {})}
    pbj = design_parametric_beard_jones(sys0, lib.statespace(bj_case), **bj_kw)
    known = [lab for lab in sys0.input_labels if lab.startswith("d")]
    mon = _passthrough_monitor(pbj.monitor, known)
    nbj = pbj.monitor.noutputs
    sim = Simulator(sys0, controllers, mon, None, dt=dt)
    dist = Disturbance(rms=disturbance_rms, band=tuple(disturbance_band))
    events = [PlantChange(plant=sys1, name=fault, start=fault_time)]
    nominal_only = [(0.0, "nominal")]
    timings: dict[str, float] = {}
    # (1) noise level
    t0 = time.perf_counter()
    clean = _simulate(sim, duration, (), dist, None, seed, nominal_only, nbj)
    rms = np.sqrt(np.mean(clean.y**2, axis=0))
    noise = (SensorNoise(rms=tuple(float(v) for v in noise_fraction * rms))
             if noise_fraction > 0 else None)
    # (2) BJ threshold from a fault-free run (other seed)
    cal = _simulate(sim, duration, (), dist, noise, calibration_seed, nominal_only, nbj)
    cond = Conditioning() if conditioning is None else conditioning
    skip = int(round(0.5 / dt))

    def scan_all(spec: Any, raw: np.ndarray, start: int) -> tuple[int, np.ndarray, np.ndarray]:
        """Run the issue-6 supervisor over the whole record from ``start``; return the
        first switch sample (-1 if none), the continuous residual and the bits."""
        stt = spec.bind(pbj.fault_names, nbj).new_state(dt)
        raw = np.ascontiguousarray(raw)
        c = np.zeros_like(raw)
        bits = np.zeros(raw.shape, np.int8)
        m = np.zeros(raw.shape[0], np.int64)
        first, pos = -1, start
        while pos < raw.shape[0]:
            k = stt.scan(raw[pos:], c[pos:], bits[pos:], m[pos:])
            if k < 0:
                break
            if first < 0:
                first = pos + k
            pos += k + 1
        return first, c, bits

    sup_cal = Supervisor(threshold=1e300, fault_names=pbj.fault_names, actuators=[0],
                         policy="latch", conditioning=cond)
    _, c_cal, _ = scan_all(sup_cal, cal.bj, 0)
    bj_threshold = bj_margin * np.max(np.abs(c_cal[skip:]), axis=0)
    sup = Supervisor(threshold=bj_threshold, fault_names=pbj.fault_names, actuators=[0],
                     policy="latch", debounce=bj_debounce, conditioning=cond)
    timings["calibration_s"] = time.perf_counter() - t0

    def bj_detect(run: _Run) -> tuple[int, np.ndarray]:
        # the start-up transient (first 0.5 s) is skipped, as in the calibration
        k, c, _ = scan_all(sup, run.bj, skip)
        return k, c

    opts = {"alpha": alpha, "input_hold": {lab: "zoh" for lab in known}}
    opts.update(dict(rls_options or {}))
    detector = RLSDetector(lib, threshold=rls_threshold, debounce=rls_debounce)

    def rls_detect(run: _Run) -> tuple[ParametricDetection, RLSResult]:
        est = ContinuousRLS(lib.regression_model(), **opts)
        inputs = {**{lab: run.d[:, i] for i, lab in enumerate(known)},
                  **{f"u{i + 1}": run.u[:, i] for i in range(run.u.shape[1])}}
        res = est.run(run.y, inputs, dt)
        return detector.evaluate(res), res

    # (3) fault, controller left nominal
    t0 = time.perf_counter()
    base = _simulate(sim, duration, events, dist, noise, seed, nominal_only, nbj)
    timings["simulation_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    det0, _ = rls_detect(base)
    timings["rls_s"] = time.perf_counter() - t0
    k_bj, c_base = bj_detect(base)
    out: dict[str, Any] = {
        "library": lib, "controllers": controllers, "bj_filter": pbj,
        "bj_threshold": bj_threshold,
        "noise_rms": rms * noise_fraction, "base_run": base, "bj_envelope_base": c_base,
        "rls_detection_base": det0,
    }
    # (4) re-simulate with the switch scheduled
    for method in ("rls", "bj"):
        if method == "rls":
            k_det = det0.switch_samples[0] if det0.switch_samples else -1
            target = lib.names[int(det0.mode[min(k_det + 1, det0.mode.size - 1)])]
        else:
            k_det, target = k_bj, bj_case
        rec: dict[str, Any] = {"detection_sample": k_det, "target": target}
        if k_det < 0:
            rec.update(detection_time=float("nan"), delay=float("nan"), n_switches=0,
                       final_mode="nominal", run=base, target=None)
            out[method] = rec
            continue
        t_det = float(base.t[k_det])
        t_sw = float(base.t[min(k_det + 1, base.t.size - 1)])
        run = _simulate(sim, duration, events, dist, noise, seed,
                        [(0.0, "nominal"), (t_sw, target)], nbj)
        k_sw = k_det + 1
        rec["prefix_identical"] = bool(np.array_equal(run.y[:k_sw], base.y[:k_sw]))
        names = run.mode_names
        modes = [names[int(c)] for c in run.mode]
        changes = [i for i in range(1, len(modes)) if modes[i] != modes[i - 1]]
        rec.update(detection_time=t_det, delay=t_det - fault_time, switch_time=t_sw,
                   n_switches=len(changes), switch_times=[float(run.t[i]) for i in changes],
                   final_mode=modes[-1], run=run)
        if method == "rls":
            det, est = rls_detect(run)
            rec["detection"] = det
            rec["estimates"] = est
            rec["redetect_time"] = det.detection_time()
            rec["automaton_switches"] = det.n_switches
            rec["alarm_time"] = det.alarm_time()
            rec["alarm_delay"] = rec["alarm_time"] - fault_time
        else:
            k2, c2 = bj_detect(run)
            rec["redetect_time"] = float(run.t[k2]) if k2 >= 0 else float("nan")
            rec["envelope"] = c2
            rec["automaton_switches"] = int(k2 >= 0)
            after = c2[k2:] if k2 >= 0 else c2[:0]
            # would a non-latching ("follow") rule release it?  min envelope / threshold_off
            rec["min_envelope_over_release"] = (
                float(np.min(after / (sup.hysteresis * bj_threshold))) if after.size else
                float("nan"))
        out[method] = rec
    timings["total_s"] = time.perf_counter() - t_start
    out["timings"] = timings
    return out
