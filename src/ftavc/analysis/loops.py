"""Closed-loop matrices of every (plant fault configuration, controller) pair with the
simulator's jump maps: :func:`closed_loop_modes`, built by
:func:`ftavc.lti.interconnect.closed_loop`."""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np

from .._validation import check_positive, is_discrete
from ..exceptions import ModelError
from ..lti import zoh
from ..lti.interconnect import closed_loop, ss_matrices
from ..models.signals import input_indices, output_indices
from ..modes import FaultMode
from .systems import CONTROLLER_INIT, SCENARIOS, LoopMode, SwitchedSystem


def _library_modes(library) -> list[FaultMode]:
    for attr in ("keys", "modes"):
        f = getattr(library, attr, None)
        if callable(f):
            try:
                keys = list(f())
                break
            except TypeError:
                continue
    else:
        keys = list(library)
    modes = [k for k in keys if isinstance(k, FaultMode)]
    if not modes:
        raise ModelError("the controller library has no FaultMode keys")
    return sorted(set(modes), key=lambda m: (len(m.failed), m.failed))


def _pairs(modes: list[FaultMode], scenario: str) -> list[tuple[FaultMode, FaultMode]]:
    """(true plant configuration, active controller) pairs of a scenario."""
    if scenario == "matched":
        return [(m, m) for m in modes]
    out = []
    for ctrl in modes:
        for pl in modes:
            if scenario == "all" or set(ctrl.failed) <= set(pl.failed):
                out.append((pl, ctrl))
    # a controller that does not command an actuator does not care whether it works:
    # (F, M) with F within M is the loop (M, M); keep one per distinct loop
    seen, uniq = set(), []
    for pl, ctrl in out:
        key = (tuple(sorted(set(pl.failed) - set(ctrl.failed))), ctrl)
        if scenario == "all" or key not in seen:
            seen.add(key)
            uniq.append((pl, ctrl))
    return uniq


def _interconnect(Ap, Bpu, Cpy, Dpu, K: control.StateSpace, g, dt: float | None):
    """Closed loop ``[x_p; x_k]`` of plant and controller, applied input ``g * u_cmd``
    (:func:`ftavc.lti.interconnect.closed_loop`); also ``S`` with ``[y; u_cmd] = S x``."""
    my, mu = Cpy.shape[0], Bpu.shape[1]
    G = np.diag(g)
    ins, outs = [f"u{k + 1}" for k in range(mu)], [f"y{k + 1}" for k in range(my)]
    args = (Ap, Bpu @ G, Cpy, Dpu @ G)
    plant = control.ss(*args, dt, inputs=ins, outputs=outs) if dt is not None else \
        control.ss(*args, inputs=ins, outputs=outs)
    Ak, Bk, Ck, Dk = ss_matrices(K)
    kw = {"inputs": outs, "outputs": ins}
    ctrl = control.ss(Ak, Bk, Ck, Dk, dt, **kw) if dt is not None else \
        control.ss(Ak, Bk, Ck, Dk, **kw)
    cl = closed_loop(plant, ctrl)
    return ss_matrices(cl)[0], ss_matrices(cl)[2]


def closed_loop_modes(plant: control.StateSpace, library, scenario: str = "reconfiguration",
                      *, dt: float | None = None, controller_init: str = "reset",
                      monitored: Sequence[int] | None = None) -> SwitchedSystem:
    """Closed-loop matrices of every relevant (plant fault configuration, controller) pair.

    Parameters
    ----------
    plant : StateSpace
        Plant with actuator inputs ``u1..um`` and sensors ``y1..ym`` (other inputs, e.g.
        ``d`` and noise, are exogenous and ignored). Continuous, or discrete.
    library : mapping FaultMode -> StateSpace
        The controller library (``ftavc.controllers.ControllerLibrary`` or a dict):
        every controller from all sensors to all actuator commands.
    scenario : {"matched", "reconfiguration", "all"}
        ``"matched"``: loops (M, M) only. ``"reconfiguration"``: also every loop in
        which faults have occurred that the active controller does not know yet
        (plant F strictly containing controller M: the detection delay). ``"all"``:
        every pair (also wrong isolation and repaired actuators).
    dt : float, optional
        Sample time of a sampled-data loop (plant ZOH at ``dt``). Taken from the
        controllers when they are discrete. With continuous (or continuous static)
        controllers and a continuous plant the loop is continuous; use
        :meth:`SwitchedSystem.discretize` for its exact discretisation.
    controller_init : {"reset", "keep", "bumpless"}
        Jump map at a controller switch, the simulator's rule
        (``ftavc.simulation.Simulator(controller_init=...)``): new controller state zero;
        old state kept if the dimensions match; or the least-squares state reproducing
        the last command, ``C_new x_k = u_cmd - D_new y``. A change of the plant
        configuration alone (fault onset / repair) keeps the state (identity).
    monitored : sequence of int, optional
        Restrict to modes whose failed actuators are all in ``monitored``.

    Returns
    -------
    SwitchedSystem
        Modes named ``"plant <F> / ctrl <M>"``. Every transition between two loops is
        allowed (conservative: the graph does not encode which fault events can follow
        which); a controller change applies the jump map, a plant change alone does not.
    """
    if not isinstance(plant, control.StateSpace):
        raise ModelError(f"plant must be a StateSpace, got {type(plant).__name__}")
    if scenario not in SCENARIOS:
        raise ModelError(f"scenario must be one of {SCENARIOS}, got {scenario!r}")
    if controller_init not in CONTROLLER_INIT:
        raise ModelError(f"controller_init must be one of {CONTROLLER_INIT}, got "
                         f"{controller_init!r}")
    iu, iy = input_indices(plant, "u"), output_indices(plant, "y")
    if not iu or not iy:
        raise ModelError("plant needs actuator inputs 'u1..' and sensor outputs 'y1..'")
    mu, my = len(iu), len(iy)
    modes = _library_modes(library)
    if monitored is not None:
        mon = {int(a) for a in monitored}
        modes = [m for m in modes if set(m.failed) <= mon]
    for m in modes:
        if any(a >= mu for a in m.failed):
            raise ModelError(f"fault mode {m} names an actuator the plant does not have "
                             f"({mu} actuators)")
    ctrls, dts = _controllers(plant, library, modes, my, mu, dt)
    sampled = bool(dts)
    Ap, Bp, Cp, Dp = ss_matrices(plant)
    Bpu, Cpy, Dpu = Bp[:, iu], Cp[iy], Dp[np.ix_(iy, iu)]
    h = dts.pop() if sampled else None
    if sampled and not is_discrete(plant):
        Ap, Bpu = zoh(Ap, Bpu, h)
    for m, K in ctrls.items():
        if K.nstates and not sampled and is_discrete(K):
            raise ModelError(f"controller for mode {m} is in the wrong time domain")
    loops: list[LoopMode] = []
    for pl, ctrl in _pairs(modes, scenario):
        g = np.ones(mu)
        g[list(pl.failed)] = 0.0
        A, S = _interconnect(Ap, Bpu, Cpy, Dpu, ctrls[ctrl], g, h)
        loops.append(LoopMode(f"plant {pl.name} / ctrl {ctrl.name}", A, pl, ctrl,
                              Ap.shape[0], ctrls[ctrl].nstates, S))
    jumps = {}
    for i, li in enumerate(loops):
        for j, lj in enumerate(loops):
            if i != j and li.controller_mode != lj.controller_mode:
                jumps[(i, j)] = _jump(li, lj, ss_matrices(ctrls[lj.controller_mode]),
                                      controller_init, my)
    info = {"scenario": scenario, "controller_init": controller_init,
            "time_domain": "discrete (sampled-data, plant ZOH)" if sampled else "continuous",
            "plant_states": int(Ap.shape[0]), "modes": [m.name for m in modes],
            "excluded": "residual generator (cascade; marginal fixed eigenvalues at s=0)"}
    return SwitchedSystem(loops, h, jumps, None, info)


def _controllers(plant, library, modes, my: int, mu: int, dt: float | None):
    """The library's controllers of ``modes`` (checked: all sensors to all actuators) and
    the set of sample times of plant, controllers and ``dt`` (at most one allowed)."""
    ctrls = {}
    dts = set()
    for m in modes:
        K = library[m]
        if not isinstance(K, control.StateSpace):
            raise ModelError(f"controller for mode {m} is not a StateSpace")
        if K.ninputs != my or K.noutputs != mu:
            raise ModelError(f"controller for mode {m} maps {K.ninputs} -> {K.noutputs} "
                             f"signals; expected all {my} sensors -> all {mu} actuators")
        if is_discrete(K):
            if K.dt is True:
                raise ModelError(f"controller for mode {m} is discrete with dt=True")
            dts.add(float(K.dt))
        ctrls[m] = K
    if is_discrete(plant):
        if plant.dt is True:
            raise ModelError("plant is discrete with unspecified dt=True")
        dts.add(float(plant.dt))
    if dt is not None:
        check_positive(dt, "dt")
        if dts and any(abs(d - dt) > 1e-12 * dt for d in dts):
            raise ModelError(f"dt={dt} differs from the controllers'/plant's sample time {dts}")
        dts.add(float(dt))
    if len(dts) > 1:
        raise ModelError(f"controllers and plant have different sample times {sorted(dts)}")
    return ctrls, dts


def _jump(li: LoopMode, lj: LoopMode, Kj, rule: str, my: int) -> np.ndarray:
    """State map at a controller switch from loop ``li`` to ``lj`` (simulator's rule)."""
    npl, nk_i, nk_j = li.n_plant, li.n_controller, lj.n_controller
    J = np.zeros((npl + nk_j, npl + nk_i))
    J[:npl, :npl] = np.eye(npl)
    if nk_j == 0:
        return J
    if rule == "keep" and nk_i == nk_j:
        J[npl:, npl:] = np.eye(nk_j)
    elif rule == "bumpless":
        _, _, Ck, Dk = Kj
        S = li.S  # [y; u_cmd] of the old loop as a function of its state
        target = S[my:] - Dk @ S[:my]
        J[npl:, :] = np.linalg.pinv(Ck) @ target
    return J
