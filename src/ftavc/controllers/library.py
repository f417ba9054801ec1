"""Controller library: one controller per fault mode (Ch. II, III, V).

"Each possible actuator failure leads to a different configuration of the MIMO
system. When a particular actuator fails it is removed from the feedback loop and
only the remaining actuators are used" -- one compensator is designed per fault
case and kept in a library that the supervisor switches between (Figure 2-2, 3-3,
5-11 show the disturbance -> sensor transfer functions of every case).

Every controller is a StateSpace from **all** sensors ``y1..yp`` to **all** actuator
commands ``u1..um`` with zero rows for the failed actuators (a static gain is a
0-state StateSpace with ``D = -K``); discrete controllers carry the control ``dt``.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import control
import numpy as np

from .._json import jsonable as _jsonable
from .._validation import check_statespace, is_discrete
from ..exceptions import DesignError, DesignWarning, ModelError
from ..lti.interconnect import closed_loop
from ..models.frequency import frequency_response
from ..models.signals import input_indices, output_indices
from ..modes import FaultMode, all_modes, mode_from_code, mode_from_name
from ._sof_noise import add_sensor_noise, resolve_sensor_noise
from ._sof_shaping import shape_disturbance
from .h2 import generalized_plant, h2_design, h2_norm
from .output_feedback import hessian_method, output_feedback, static_controller
from .weights import check_weight, state_weight

__all__ = ["ControllerLibrary", "closed_loop", "loop_poles"]


def loop_poles(plant: control.StateSpace, controller: control.StateSpace) -> dict[str, Any]:
    """Closed-loop poles and the stability margin (max Re(s) or max |z|)."""
    cl = closed_loop(plant, controller)
    poles = np.linalg.eigvals(np.asarray(cl.A)) if cl.nstates else np.zeros(0, complex)
    if is_discrete(cl):
        rad = float(np.max(np.abs(poles))) if poles.size else 0.0
        return {"poles": poles, "spectral_radius": rad, "stable": rad < 1.0}
    mre = float(np.max(poles.real)) if poles.size else -np.inf
    return {"poles": poles, "max_real_part": mre, "stable": mre < 0.0}


def _disconnect(plant: control.StateSpace, failed: Sequence[int]) -> control.StateSpace:
    """``plant`` with the actuators ``failed`` (0-based among ``u1..um``) disconnected."""
    iu = input_indices(plant, "u")
    B = np.array(plant.B, float)
    D = np.array(plant.D, float)
    for a in failed:
        B[:, iu[a]] = 0.0
        D[:, iu[a]] = 0.0
    kw = {"inputs": list(plant.input_labels), "outputs": list(plant.output_labels),
          "states": list(plant.state_labels)}
    args = (np.asarray(plant.A, float), B, np.asarray(plant.C, float), D)
    return control.ss(*args, plant.dt, **kw) if is_discrete(plant) else control.ss(*args, **kw)


class ControllerLibrary(Mapping):
    """One controller per fault mode of the monitored actuators.

    A read-only ``Mapping`` ``FaultMode -> StateSpace`` (``lib[mode]``, ``lib.items()``,
    ``lib.get(...)``); keys may also be given as codes (``1``) or names (``"u1"``).

    Parameters
    ----------
    plant : StateSpace
        Design model with inputs ``[d..., u1..um]`` and outputs ``y1..yp``,
        continuous (static SOF / continuous H2) or discrete (ZOH model, e.g. with the
        anti-aliasing filters, :func:`ftavc.models.add_antialiasing` then
        :func:`ftavc.models.discretize`).
    monitored : sequence of int
        0-based actuators that can fail; one controller per subset
        (:func:`ftavc.modes.all_modes`), failed actuators removed from the loop.
    method : {"sof", "h2", "h2-decentralised"}
        Levine-Athans static output feedback (:func:`output_feedback`), H2 dynamic
        output feedback (:func:`h2_controller`), or block-diagonal H2 with one SISO loop
        per collocated pair (:mod:`ftavc.controllers.decentralised`).
    Ws, Wm, R : weights
        Sensor penalty, modal penalty (on ``q``; optional) and control penalty (scalar
        or one entry per actuator; the working actuators' block is used), held
        constant across modes as in the dissertation. The default ``Ws = 1, R = 1e-2``
        gives 10-20 dB at the 26/59 Hz resonances of the 3-mode m1 beam with gains
        below 10 V/V, and stays stable on 20 modes (``R <= 1e-3`` makes the single-
        actuator u1+u2 controller spill over on 20 modes).
    X0 : "disturbance", "identity" or array
        SOF initial-state covariance. ``"disturbance"`` (default) is ``B_d B_d^T``: the
        cost is then the H2 norm (squared) from an impulsive disturbance to the
        weighted outputs, which is physically scaled also for models with filter
        states (``X0 = I`` weighs the filters' internal states by their arbitrary
        realisation scale).
    noise : float
        Sensor-noise RMS of the H2 generalized plant (:func:`generalized_plant`).
    evaluation : StateSpace, optional
        Higher-order *evaluation* plant with the same inputs/outputs (e.g. 20 modes
        for a 3-mode design). Continuous evaluation plants are discretised at the
        controller ``dt`` for discrete controllers. Every controller is checked on it
        and the spillover (in)stability is reported in the record under
        ``"evaluation"``.
    strict : bool
        Raise :class:`DesignError` when a controller destabilises the evaluation plant
        (default: flag it in the record and in :meth:`summary`).
    sof_options : dict, optional
        Passed to :func:`output_feedback` (``tol``, ``max_iter``...).
    structure : None, "diagonal" or bool array (m x p), optional
        SOF gain structure (:func:`output_feedback`); an array covers all ``m``
        actuators (the working rows are used per mode). ``"diagonal"`` gives
        decentralised collocated gains, which stay stable when monitored actuators
        fail undetected (see ``"undetected_failures"`` below). Default: full gains.
    disturbance_band_hz, disturbance_filter : optional
        SOF only, with ``X0="disturbance"``: the band-limited disturbance criterion of
        :func:`output_feedback` (white ``w`` through a 2nd-order Butterworth at
        ``disturbance_band_hz``, or through ``disturbance_filter``, into ``d``). The
        gains are designed on the filter-augmented plant (``self.design_plant``) and
        remain static gains on ``y``; every check (``design_loop``, undetected failures,
        evaluation) runs on the plant itself. Default ``None``: white disturbance.
    sensor_noise, noise_band_hz : optional
        SOF only: the sensor-noise criterion of :func:`output_feedback` (RMS per sensor,
        or one for all; ``noise_band_hz`` its first-order bandwidth, required for a
        continuous plant). The design model gets the noise states (after the
        disturbance filter's, if any); gains stay static on ``y`` and every check runs
        on the plant. Unlike ``noise`` (the H2 generalized plant's sensor-noise level)
        it is a physical RMS in the sensors' units. Default ``"auto"``: 1e-3 of each
        sensor's open-loop RMS for discrete plants (well-posed discrete criterion, see
        :func:`output_feedback`), noise-free for continuous ones; ``None``: noise-free.

    Every mode's record holds ``"undetected_failures"``: for each non-empty set of
    further monitored actuators that can fail while that mode's controller still runs
    (the detection delay), the margin (``max_real_part`` / ``spectral_radius``) and
    ``stable`` of that loop on the design plant (and on the evaluation plant, under
    ``"evaluation"``). Unstable ones are flagged (:attr:`undetected_unstable`,
    :meth:`summary`); ``strict=True`` raises instead.

    Examples
    --------
    >>> from ftavc.models import preset
    >>> from ftavc.modes import FaultMode
    >>> lib = ControllerLibrary(preset("m1", n_modes=3).statespace(), monitored=(0, 1))
    >>> [m.name for m in lib.modes]
    ['none', 'u1', 'u2', 'u1+u2']
    >>> lib["u1"].noutputs, float(lib[FaultMode((0,))].D[0, 0])
    (3, 0.0)
    """

    def __init__(
        self,
        plant: control.StateSpace,
        monitored: Sequence[int] = (0, 1),
        method: str = "sof",
        *,
        Ws: object = 1.0,
        Wm: object | None = None,
        R: object = 1e-2,
        X0: object = "disturbance",
        noise: float = 1e-2,
        evaluation: control.StateSpace | None = None,
        strict: bool = False,
        sof_options: dict[str, Any] | None = None,
        structure: object = None,
        disturbance_band_hz: float | None = None,
        disturbance_filter: control.StateSpace | None = None,
        sensor_noise: object = "auto",
        noise_band_hz: float | None = None,
    ) -> None:
        t0 = time.perf_counter()
        self.plant = check_statespace(plant, "plant")
        if method not in ("sof", "h2", "h2-decentralised"):
            raise ModelError("method must be 'sof', 'h2' or 'h2-decentralised', got "
                             f"{method!r}")
        self.method = method
        self.iu = input_indices(self.plant, "u")
        self.idist = input_indices(self.plant, "d")
        self.iy = output_indices(self.plant, "y")
        m = len(self.iu)
        if m == 0:
            raise ModelError("plant has no actuator inputs labelled u1..um")
        if not self.idist:
            raise ModelError("plant has no disturbance input labelled d (or d1..)")
        mon = [int(a) for a in monitored]
        bad = [a for a in mon if not 0 <= a < m]
        if bad:
            names = ", ".join(f"u{a + 1}" if a >= 0 else str(a) for a in bad)
            raise ModelError(
                f"monitored actuator(s) {names} unknown: the plant has {m} actuators "
                f"(u1..u{m})"
            )
        self.monitored = sorted(set(mon))
        self.dt = self.plant.dt if is_discrete(self.plant) else None
        self.strict = bool(strict)
        self.options = {"Ws": Ws, "Wm": Wm, "R": R, "X0": X0, "noise": noise}
        if structure is not None and method != "sof":
            raise ModelError("structure applies to method='sof' only")
        if structure is not None and not isinstance(structure, str):
            structure = np.asarray(structure)
            if structure.shape != (m, self.plant.noutputs):
                raise ModelError(f"structure mask must be {m} x {self.plant.noutputs} "
                                 f"(actuators x sensors), got shape {structure.shape}")
        self.structure = structure
        p = self.plant.noutputs
        self._Rfull = check_weight(R, "R", m, positive=True)
        self._Q = state_weight(self.plant, Ws, Wm) if method == "sof" else None
        self._X0 = self._initial_covariance(X0)
        self._shaped = self._shaping(disturbance_band_hz, disturbance_filter, X0)
        self._noisy = self._sensor_noise(sensor_noise, noise_band_hz)
        self.evaluation = self._prepare_evaluation(evaluation)
        self._modes = all_modes(self.monitored)
        self._riccati_cache: dict = {}  # filter Riccati solution shared by the H2 modes
        self._ctrl: dict[FaultMode, control.StateSpace] = {}
        self._rec: dict[FaultMode, dict[str, Any]] = {}
        for mode in self._modes:
            working = mode.working(m)
            if method == "sof":
                K, rec = self._design_sof(working, sof_options or {}, structure)
            else:
                K, rec = self._design_h2(working, method == "h2-decentralised")
            rec["mode"] = mode.name
            rec["failed"] = [f"u{i + 1}" for i in mode.failed]
            rec["working"] = [f"u{i + 1}" for i in working]
            own = loop_poles(self.plant, K)
            rec["design_loop"] = {k: v for k, v in own.items() if k != "poles"}
            if not own["stable"]:  # pragma: no cover - designs verify stability
                raise DesignError(f"controller for mode {mode.name} does not stabilise its "
                                  "own design plant")
            if self.evaluation is not None:
                ev = loop_poles(self.evaluation, K)
                rec["evaluation"] = {k: v for k, v in ev.items() if k != "poles"}
                rec["evaluation"]["nstates"] = int(self.evaluation.nstates)
                rec["evaluation"]["spillover_unstable"] = not ev["stable"]
                if self.strict and not ev["stable"]:
                    raise DesignError(
                        f"controller for mode {mode.name} destabilises the "
                        f"{self.evaluation.nstates}-state evaluation plant (spillover): "
                        + ", ".join(f"{k} = {v:.6g}" for k, v in ev.items()
                                    if k in ("max_real_part", "spectral_radius"))
                    )
            self._ctrl[mode] = K
            self._rec[mode] = rec
        self._riccati_cache = {}  # free the shared solution once every mode is designed
        for mode in self._modes:
            self._undetected(mode)
        self.design_time_s = time.perf_counter() - t0
        del p

    # ------------------------------------------------------------------ design
    @property
    def design_plant(self) -> control.StateSpace:
        """The SOF design model: the plant, with the disturbance filter and/or noise states."""
        if self._noisy is not None:
            return self._noisy.sys
        return self.plant if self._shaped is None else self._shaped.sys

    def _sensor_noise(self, sigma: object, band_hz: float | None):
        """The sensor-noise criterion of :func:`output_feedback` (SOF only; ``"auto"``:
        :func:`ftavc.controllers._sof_noise.auto_sensor_noise` on the design plant)."""
        auto = isinstance(sigma, str) and sigma == "auto"
        if self.method != "sof":
            off = auto or sigma is None or (isinstance(sigma, str) and sigma == "none")
            if off and band_hz is None:
                return None
            raise ModelError("sensor_noise / noise_band_hz apply to method='sof' only (the "
                             "H2 design's sensor noise is `noise`)")
        base = self.plant if self._shaped is None else self._shaped.sys
        sigma, auto = resolve_sensor_noise(sigma, base, self._X0, band_hz)
        if sigma is None and (auto or band_hz is None):
            return None
        noisy = add_sensor_noise(base, sigma, band_hz)
        self._Q = noisy.weight(self._Q)
        self._X0 = noisy.covariance(self._X0)
        self.options["sensor_noise"] = noisy.info["rms"]
        self.options["noise_band_hz"] = noisy.info["band_hz"]
        noisy.info["auto"] = auto
        return noisy

    def _shaping(self, band_hz: float | None, filt: object, X0: object):
        if band_hz is None and filt is None:
            return None
        if self.method != "sof":
            raise ModelError("disturbance_band_hz / disturbance_filter apply to method='sof' "
                             "only")
        if not (isinstance(X0, str) and X0 == "disturbance"):
            raise ModelError("disturbance_band_hz / disturbance_filter need X0='disturbance' "
                             "(the criterion then is the H2 norm from the shaped disturbance)")
        shaped = shape_disturbance(self.plant, band_hz, filt)
        self._Q = shaped.weight(self._Q)
        self._X0 = shaped.covariance()
        self.options["disturbance_band_hz"] = band_hz
        return shaped

    def _initial_covariance(self, X0: object) -> np.ndarray | None:
        n = self.plant.nstates
        if isinstance(X0, str):
            if X0 == "identity":
                return None
            if X0 == "disturbance":
                Bd = np.asarray(self.plant.B, float)[:, self.idist]
                return Bd @ Bd.T
            raise ModelError(f"X0 must be 'disturbance', 'identity' or a matrix, got {X0!r}")
        return check_weight(X0, "X0", n)

    def _prepare_evaluation(self, ev: control.StateSpace | None) -> control.StateSpace | None:
        if ev is None:
            return None
        ev = check_statespace(ev, "evaluation")
        if len(input_indices(ev, "u")) != len(self.iu) or ev.noutputs != self.plant.noutputs:
            raise ModelError(
                f"evaluation plant has {len(input_indices(ev, 'u'))} actuators and "
                f"{ev.noutputs} sensors; the design plant has {len(self.iu)} and "
                f"{self.plant.noutputs}"
            )
        if self.dt is not None and not is_discrete(ev):
            from ..models.signals import discretize

            ev = discretize(ev, float(self.dt))
        elif self.dt is None and is_discrete(ev):
            raise ModelError("a discrete evaluation plant cannot check continuous controllers")
        elif self.dt is not None and not np.isclose(float(ev.dt), float(self.dt)):
            raise ModelError(f"evaluation dt={ev.dt} differs from the design dt={self.dt}")
        return ev

    def _labels(self) -> tuple[list[str], list[str]]:
        return ([self.plant.output_labels[i] for i in range(self.plant.noutputs)],
                [self.plant.input_labels[i] for i in self.iu])

    def _undetected(self, mode: FaultMode) -> None:
        """Loops with further monitored actuators failed while ``mode``'s controller runs."""
        rest = [a for a in self.monitored if a not in mode.failed]
        K = self._ctrl[mode]
        out: dict[str, dict[str, Any]] = {}
        plants = [("design", self.plant)]
        if self.evaluation is not None:
            plants.append(("evaluation", self.evaluation))
        for extra in all_modes(rest)[1:]:
            true = FaultMode(tuple(sorted(set(mode.failed) | set(extra.failed))))
            entry: dict[str, Any] = {"plant": true.name,
                                     "additional_failed": [f"u{i + 1}" for i in extra.failed]}
            for which, plant in plants:
                lp = loop_poles(_disconnect(plant, extra.failed), K)
                res = {k: v for k, v in lp.items() if k != "poles"}
                if which == "design":
                    entry.update(res)
                else:
                    entry["evaluation"] = res
            entry["unstable"] = not entry["stable"] or not entry.get(
                "evaluation", {"stable": True})["stable"]
            out[extra.name] = entry
            if self.strict and entry["unstable"]:
                margin = ", ".join(f"{k} = {v:.6g}" for k, v in entry.items()
                                   if k in ("max_real_part", "spectral_radius"))
                raise DesignError(
                    f"controller for mode {mode.name} does not keep the loop stable when "
                    f"{extra.name} fail(s) undetected (plant {true.name}): {margin}"
                    + (" (unstable on the evaluation plant)" if entry["stable"] else "")
                )
        self._rec[mode]["undetected_failures"] = out

    @property
    def undetected_unstable(self) -> list[str]:
        """Loops ``"plant <F> / ctrl <M>"`` that go unstable during a detection delay."""
        return [f"plant {e['plant']} / ctrl {m.name}" for m in self._modes
                for e in self._rec[m].get("undetected_failures", {}).values() if e["unstable"]]

    def _design_sof(self, working: list[int], opts: dict[str, Any],
                    structure: object = None):
        ins, outs = self._labels()
        m, p = len(self.iu), self.plant.noutputs
        if not working:
            return static_controller(np.zeros((m, p)), self.dt, ins, outs), {
                "method": "none (no actuator left)", "converged": True}
        dp = self.design_plant
        A, B, C = (np.asarray(x, float) for x in (dp.A, dp.B, dp.C))
        D = np.asarray(dp.D, float)
        cols = [self.iu[w] for w in working]
        args = (A, B[:, cols], C, D[:, cols])
        kw = {"inputs": [dp.input_labels[c] for c in cols],
              "outputs": list(dp.output_labels),
              "states": list(dp.state_labels)}
        sub = control.ss(*args, self.dt, **kw) if self.dt else control.ss(*args, **kw)
        Rw = self._Rfull[np.ix_(working, working)]
        st = structure if structure is None or isinstance(structure, str) else (
            np.asarray(structure)[working])
        # the design plant carries the library's noise states already (or none), so
        # output_feedback's "auto" Hessian rule is applied here on the library's noise
        opts = dict(opts, hessian=hessian_method(opts.get("hessian", "auto"),
                                                 self.dt is not None, self._noisy is not None))
        res = output_feedback(sub, self._Q, Rw, X0=self._X0, structure=st, sensor_noise=None,
                              **opts)
        if not res.record.get("converged", True):
            names = [self.plant.input_labels[c] for c in cols]
            warnings.warn(
                f"SOF design with working actuators {names} did not converge "
                f"({res.record.get('stop_reason')}, relative gradient "
                f"{res.record.get('rel_gradient', float('nan')):.3g} after "
                f"{res.record.get('iterations')} iterations): the gain is the best stabilising "
                "one found; its record says converged = False", DesignWarning, stacklevel=3)
        Kf = np.zeros((m, p))
        Kf[working] = res.gain
        rec = dict(res.record)
        rec["gain"] = res.gain
        if self._shaped is not None:
            rec["shaping"] = dict(self._shaped.info)
        if self._noisy is not None:
            rec["sensor_noise"] = dict(self._noisy.info)
        return static_controller(Kf, self.dt, ins, outs, name="sof"), rec

    def _design_h2(self, working: list[int], decentralised: bool = False):
        ins, outs = self._labels()
        m, p = len(self.iu), self.plant.noutputs
        if not working:
            return static_controller(np.zeros((m, p)), self.dt, ins, outs), {
                "method": "none (no actuator left)"}
        o = self.options
        Rw = self._Rfull[np.ix_(working, working)]
        P, nmeas, ncon = generalized_plant(self.plant, Ws=o["Ws"], Wm=o["Wm"], R=Rw,
                                           noise=o["noise"], actuators=working)
        t0 = time.perf_counter()
        if decentralised:  # block-diagonal, one SISO loop per collocated pair
            from .decentralised import collocated_pairs, decentralised_h2_design

            K, rec = decentralised_h2_design(P, nmeas, ncon,
                                             collocated_pairs(self.plant, working))
        else:
            K, rec = h2_design(P, nmeas, ncon, cache=self._riccati_cache)
        rec["time_s"] = time.perf_counter() - t0
        nk = K.nstates
        Ck = np.zeros((m, nk))
        Dk = np.zeros((m, p))
        Ck[working] = np.asarray(K.C)
        Dk[working] = np.asarray(K.D)
        args = (K.A, K.B, Ck, Dk)
        kw = {"inputs": ins, "outputs": outs, "name": "h2"}
        Kf = control.ss(*args, self.dt, **kw) if self.dt else control.ss(*args, **kw)
        return Kf, rec

    # ------------------------------------------------------------------ access
    def _key(self, key: FaultMode | int | str) -> FaultMode:
        if isinstance(key, FaultMode):
            mode = key
        elif isinstance(key, bool):
            raise ModelError(f"fault mode key must be a FaultMode, code or name, got {key!r}")
        elif isinstance(key, int | np.integer):
            mode = mode_from_code(int(key))
        elif isinstance(key, str):
            mode = mode_from_name(key)
        else:
            raise ModelError(f"fault mode key must be a FaultMode, code or name, got {key!r}")
        if mode not in self._ctrl:
            unknown = [f"u{i + 1}" for i in mode.failed if i not in self.monitored]
            why = (f"actuator(s) {', '.join(unknown)} not monitored" if unknown
                   else "not in the library")
            raise ModelError(f"fault mode {mode.name!r}: {why} (modes: "
                             f"{[m.name for m in self._modes]})")
        return mode

    def __getitem__(self, key: FaultMode | int | str) -> control.StateSpace:
        return self._ctrl[self._key(key)]

    __hash__ = object.__hash__

    def __eq__(self, other: object) -> bool:
        return self is other

    def __contains__(self, key: object) -> bool:
        try:
            self._key(key)  # type: ignore[arg-type]
        except ModelError:
            return False
        return True

    def __iter__(self) -> Iterator[FaultMode]:
        return iter(self._modes)

    def __len__(self) -> int:
        return len(self._modes)

    @property
    def modes(self) -> list[FaultMode]:
        return list(self._modes)

    @property
    def controllers(self) -> dict[FaultMode, control.StateSpace]:
        return dict(self._ctrl)

    @property
    def records(self) -> dict[FaultMode, dict[str, Any]]:
        return dict(self._rec)

    def record(self, key: FaultMode | int | str) -> dict[str, Any]:
        return self._rec[self._key(key)]

    @property
    def spillover(self) -> dict[str, bool]:
        """Mode name -> True when the controller destabilises the evaluation plant."""
        return {m.name: bool(self._rec[m].get("evaluation", {}).get("spillover_unstable",
                                                                      False))
                for m in self._modes}

    # ------------------------------------------------------------------ analysis
    def closed_loop(self, key: FaultMode | int | str,
                    plant: control.StateSpace | None = None) -> control.StateSpace:
        """Closed loop of ``plant`` (default: the design plant) in the given mode.

        The failed actuators are disconnected (their rows of the controller are zero).
        """
        plant = self.plant if plant is None else self._prepare_evaluation(plant)
        return closed_loop(plant, self[key])

    def _siso(self, sys: control.StateSpace, sensor: str, disturbance: str):
        if sensor not in sys.output_labels:
            raise ModelError(f"unknown sensor {sensor!r}; outputs are {list(sys.output_labels)}")
        if disturbance not in sys.input_labels:
            raise ModelError(f"unknown disturbance {disturbance!r}; inputs are "
                             f"{list(sys.input_labels)}")
        return list(sys.input_labels).index(disturbance), list(sys.output_labels).index(sensor)

    def frf(self, freqs_hz: Sequence[float] | np.ndarray | None = None, sensor: str = "y1",
            disturbance: str = "d", plant: control.StateSpace | None = None) -> dict[str, Any]:
        """Disturbance -> sensor frequency response, open loop and every mode.

        Returns ``{"freqs_hz": f, "open_loop": H, "modes": {name: H}}`` with complex
        arrays ``H`` of shape ``(n_freq,)`` (Figures 2-2, 3-3, 5-11).
        """
        base = self.plant if plant is None else self._prepare_evaluation(plant)
        if freqs_hz is None:
            top = 800.0 if self.dt is None else min(800.0, 0.5 / float(self.dt) * 0.999)
            freqs_hz = np.logspace(0, np.log10(top), 1200)
        f = np.asarray(freqs_hz, float)
        i, o = self._siso(base, sensor, disturbance)
        out: dict[str, Any] = {"freqs_hz": f, "sensor": sensor, "disturbance": disturbance}
        out["open_loop"] = frequency_response(base, f, [i], [o])[:, 0, 0]
        modes = {}
        for mode in self._modes:
            cl = closed_loop(base, self._ctrl[mode])
            ii, oo = self._siso(cl, sensor, disturbance)
            modes[mode.name] = frequency_response(cl, f, [ii], [oo])[:, 0, 0]
        out["modes"] = modes
        return out

    def h2_norms(self, sensor: str = "y1", disturbance: str = "d",
                 plant: control.StateSpace | None = None) -> dict[str, float]:
        """H2 norm of disturbance -> sensor, open loop and every mode (ct or dt)."""
        base = self.plant if plant is None else self._prepare_evaluation(plant)
        i, o = self._siso(base, sensor, disturbance)
        out = {"open_loop": h2_norm(base[o, i])}
        for mode in self._modes:
            cl = closed_loop(base, self._ctrl[mode])
            ii, oo = self._siso(cl, sensor, disturbance)
            out[mode.name] = h2_norm(cl[oo, ii])
        return out

    def plot_frf(self, path: str | Path, freqs_hz: Sequence[float] | None = None,
                 sensor: str = "y1", disturbance: str = "d",
                 plant: control.StateSpace | None = None,
                 formats: Sequence[str] = ("png",)) -> list[Path]:
        """Figure of :meth:`frf` (magnitude in dB over frequency), saved to ``path``."""
        from .. import plotting

        data = self.frf(freqs_hz, sensor, disturbance, plant)
        fig, ax = plotting.figure(figsize=(6.4, 3.8))
        f = data["freqs_hz"]
        ax.semilogx(f, plotting.frf_db(data["open_loop"]), color="0.5", lw=1.0,
                    label="open loop")
        for name, H in data["modes"].items():
            ax.semilogx(f, plotting.frf_db(H), lw=1.0,
                        label="no fault" if name == "none" else f"{name} failed")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel(f"|{sensor}/{disturbance}| (dB)")
        ax.set_title(f"{self.method.upper()} library: disturbance to {sensor}")
        ax.legend()
        return plotting.save(fig, path, formats)

    def summary(self) -> dict[str, Any]:
        """JSON-safe description: method, weights, and per mode the design diagnostics."""
        keys = ("method", "converged", "iterations", "rel_gradient", "cost", "stop_reason",
                "start", "time_s", "norm", "optimal_norm", "nstates", "max_real_part",
                "spectral_radius", "design_loop", "evaluation", "failed", "working",
                "structure", "undetected_failures")
        modes = []
        for mode in self._modes:
            rec = self._rec[mode]
            entry = {"code": mode.code, "name": mode.name,
                     "controller_states": int(self._ctrl[mode].nstates)}
            entry.update({k: rec[k] for k in keys if k in rec})
            modes.append(entry)
        try:
            norms = self.h2_norms()
        except (DesignError, ModelError) as exc:  # pragma: no cover
            norms = {"error": str(exc)}
        out = {
            "method": self.method,
            "monitored": [f"u{i + 1}" for i in self.monitored],
            "dt": None if self.dt is None else float(self.dt),
            "plant_states": int(self.plant.nstates),
            "evaluation_states": None if self.evaluation is None else int(
                self.evaluation.nstates),
            "weights": {k: (v if isinstance(v, str | float | int) or v is None else
                            np.asarray(v).tolist()) for k, v in self.options.items()},
            "design_time_s": self.design_time_s,
            "spillover_unstable": [m for m, v in self.spillover.items() if v],
            "structure": (None if self.structure is None else self.structure
                          if isinstance(self.structure, str) else
                          np.asarray(self.structure).tolist()),
            "undetected_failure_unstable": self.undetected_unstable,
            "h2_norm_d_to_y1": norms,
            "modes": modes,
        }
        return _jsonable(out)

    # ------------------------------------------------------------------ helpers
    @classmethod
    def from_preset(
        cls,
        name: str = "m1",
        n_modes: int = 3,
        monitored: Sequence[int] = (0, 1),
        method: str = "sof",
        *,
        dt: float | None = None,
        antialias: tuple[float, int] | None = None,
        eval_modes: int | None = None,
        **kwargs: Any,
    ) -> ControllerLibrary:
        """Library for a preset beam: continuous, or sampled (``dt``) with optional
        anti-aliasing filters ``antialias=(cutoff_hz, order)``; ``eval_modes`` builds
        the evaluation plant the same way with more modes."""
        from ..models import add_antialiasing, discretize, preset

        def build(nm: int) -> control.StateSpace:
            s = preset(name, n_modes=nm).statespace()
            if antialias is not None:
                s = add_antialiasing(s, float(antialias[0]), int(antialias[1]))
            return discretize(s, dt) if dt else s

        ev = build(eval_modes) if eval_modes else None
        return cls(build(n_modes), monitored, method, evaluation=ev, **kwargs)

    def __repr__(self) -> str:
        return (f"ControllerLibrary(method={self.method!r}, modes="
                f"{[m.name for m in self._modes]}, plant_states={self.plant.nstates}, "
                f"dt={self.dt})")
