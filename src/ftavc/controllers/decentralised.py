"""Decentralised (block-diagonal) H2 control of collocated actuator/sensor pairs.

Chapters II and V mention distributed / decentralised vibration control; this is the
H2 counterpart of the diagonal Levine-Athans SOF (``structure="diagonal"``): every
working actuator ``u_k`` is driven by its own dynamic SISO controller ``K_k`` from its
collocated sensor ``y_k`` only, so the controller is block diagonal,

.. math::  u = \\operatorname{blkdiag}(K_1, \\dots, K_r)\\, [y_1; \\dots; y_r].

Design: **sequential loop closing** on the generalized plant ``P`` of Figure 5-6
(:func:`ftavc.controllers.generalized_plant`, the same ``w, z`` as the centralised H2
design). Loop ``k`` is the H2-optimal controller (:func:`ftavc.controllers.h2_design`,
the two Riccati equations of Chapter V) of the one-input one-output problem

.. math::  \\min_{K_k} \\|T_{zw}(P, K_k \\mid K_j, j \\ne k \\text{ closed})\\|_2,

i.e. of ``P`` with the other loops (already designed) closed and ``u_k -> y_k`` as the
only free channel; loops not designed yet are open (``u_j = 0``). ``sweeps > 1`` re-
designs every loop with all the others closed (Gauss-Seidel). Each step's previous
``K_k`` (or ``K_k = 0``) is a feasible candidate of its own problem, so the full cost
``||T_zw||_2`` never increases from one step to the next (recorded in
``cost_history``); it stays at or above the centralised optimum, which is the minimum
over *all* controllers (``cost_ratio >= 1``).

Limits: the result is a stationary point of the block-diagonal problem, not its global
optimum (which is non-convex); loop ``k``'s controller has the order of ``P`` plus all
the other loops' controllers, so the order grows with every step (``max_states``
guards it); every loop is only guaranteed stable *with all the earlier loops closed*:
a loop whose partner actuator fails (an undetected failure) may go unstable, which
:class:`~ftavc.controllers.ControllerLibrary` checks as for SOF
(``"undetected_failures"``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import control
import numpy as np

from .._validation import check_statespace, is_discrete
from ..exceptions import DesignError, ModelError
from ..models.signals import input_indices
from .h2 import _partition, closed_loop_lft, generalized_plant, h2_design, h2_norm
from .output_feedback import collocation_matrix

__all__ = ["collocated_pairs", "decentralised_h2", "decentralised_h2_design"]


def collocated_pairs(sys: control.StateSpace, actuators: Sequence[int]) -> list[int]:
    """The sensor index paired with each (0-based) actuator, by ``u<k>``/``y<k>`` labels.

    Falls back to sensor ``k`` for actuator ``k`` when the labels do not pair up; a
    :class:`ModelError` when an actuator has no sensor.
    """
    iu = input_indices(sys, "u")
    E = collocation_matrix([sys.input_labels[i] for i in iu], list(sys.output_labels))
    out = []
    for a in actuators:
        if E is not None and E[a].any():
            out.append(int(np.flatnonzero(E[a])[0]))
        elif E is None and a < sys.noutputs:
            out.append(int(a))
        else:
            raise ModelError(f"actuator u{a + 1} has no collocated sensor y{a + 1}")
    return out


def _close_others(parts, loops: dict[int, control.StateSpace], k: int, sensor_of: list[int],
                  dt):
    """``P`` seen from pair ``k`` (inputs ``[w, u_k]``, outputs ``[z, y_k]``) with the
    loops in ``loops`` (control index -> SISO controller) closed, the rest open."""
    A, B1, B2, C1, C2, D11, D12, D21, D22 = parts
    o = sorted(j for j in loops if j != k)
    so, sk = [sensor_of[j] for j in o], sensor_of[k]
    blocks = [loops[j] for j in o]
    nk = sum(b.nstates for b in blocks)
    Ako = np.zeros((nk, nk))
    Bko = np.zeros((nk, len(o)))
    Cko = np.zeros((len(o), nk))
    Dko = np.zeros((len(o), len(o)))
    r = 0
    for i, b in enumerate(blocks):
        s = slice(r, r + b.nstates)
        Ako[s, s], Bko[s, i] = np.asarray(b.A), np.asarray(b.B)[:, 0]
        Cko[i, s], Dko[i, i] = np.asarray(b.C)[0], float(np.asarray(b.D)[0, 0])
        r += b.nstates
    C2o, D21o, D22ok, D22oo = C2[so], D21[so], D22[np.ix_(so, [k])], D22[np.ix_(so, o)]
    try:
        M = np.linalg.inv(np.eye(len(o)) - Dko @ D22oo)
    except np.linalg.LinAlgError as exc:
        raise DesignError("decentralised loops are ill-posed (I - D_K D22 singular)") from exc
    # u_o = Fx x + Fk xo + Fw w + Fu u_k ; y_o = C2o x + D21o w + D22ok u_k + D22oo u_o
    Fx, Fk, Fw, Fu = M @ Dko @ C2o, M @ Cko, M @ Dko @ D21o, M @ Dko @ D22ok
    B2o, B2k = B2[:, o], B2[:, [k]]
    Abig = np.block([[A + B2o @ Fx, B2o @ Fk],
                     [Bko @ (C2o + D22oo @ Fx), Ako + Bko @ D22oo @ Fk]])
    Bw = np.vstack([B1 + B2o @ Fw, Bko @ (D21o + D22oo @ Fw)])
    Bu = np.vstack([B2k + B2o @ Fu, Bko @ (D22ok + D22oo @ Fu)])
    D12o, D22ko = D12[:, o], D22[np.ix_([sk], o)]
    Cz = np.hstack([C1 + D12o @ Fx, D12o @ Fk])
    Cy = np.hstack([C2[[sk]] + D22ko @ Fx, D22ko @ Fk])
    Dzw, Dzu = D11 + D12o @ Fw, D12[:, [k]] + D12o @ Fu
    Dyw, Dyu = D21[[sk]] + D22ko @ Fw, D22[np.ix_([sk], [k])] + D22ko @ Fu
    args = (Abig, np.hstack([Bw, Bu]), np.vstack([Cz, Cy]), np.block([[Dzw, Dzu],
                                                                         [Dyw, Dyu]]))
    return control.ss(*args, dt) if dt is not None else control.ss(*args)


def _block_controller(loops: dict[int, control.StateSpace], sensor_of: list[int], ncon: int,
                      nmeas: int, dt) -> control.StateSpace:
    """The block-diagonal controller ``y (nmeas) -> u (ncon)`` of the SISO loops."""
    order = sorted(loops)
    nk = sum(loops[j].nstates for j in order)
    Ak, Bk = np.zeros((nk, nk)), np.zeros((nk, nmeas))
    Ck, Dk = np.zeros((ncon, nk)), np.zeros((ncon, nmeas))
    r = 0
    for j in order:
        b, s = loops[j], slice(r, r + loops[j].nstates)
        Ak[s, s], Bk[s, sensor_of[j]] = np.asarray(b.A), np.asarray(b.B)[:, 0]
        Ck[j, s], Dk[j, sensor_of[j]] = np.asarray(b.C)[0], float(np.asarray(b.D)[0, 0])
        r += b.nstates
    return control.ss(Ak, Bk, Ck, Dk, dt) if dt is not None else control.ss(Ak, Bk, Ck, Dk)


def decentralised_h2_design(P: control.StateSpace, nmeas: int, ncon: int,
                            sensor_of: Sequence[int], *, sweeps: int = 1,
                            max_states: int = 400) -> tuple[control.StateSpace, dict[str, Any]]:
    """Block-diagonal H2 controller of the generalized plant ``P`` (module docstring).

    ``sensor_of[j]`` is the measured output (``0..nmeas-1``) of control ``j``. Returns
    the controller ``y -> u`` (``nmeas`` inputs, ``ncon`` outputs, zero off the pairs)
    and a record: ``cost`` (``||T_zw||_2``), ``cost_history`` (after every loop design,
    first entry with all loops open when that loop is stable, else ``inf``), ``steps``,
    ``loop_orders``, ``closed_loop_poles``, ``max_real_part`` / ``spectral_radius``.
    """
    P = check_statespace(P, "P")
    if len(sensor_of) != ncon or len(set(sensor_of)) != ncon or not all(
            0 <= s < nmeas for s in sensor_of):
        raise ModelError(f"sensor_of must give {ncon} distinct sensors in 0..{nmeas - 1}, "
                         f"got {list(sensor_of)}")
    if not (isinstance(sweeps, int) and sweeps >= 1):
        raise ModelError(f"sweeps must be an integer >= 1, got {sweeps!r}")
    parts = _partition(P, nmeas, ncon)
    dt = P.dt if is_discrete(P) else None
    sensor_of = [int(s) for s in sensor_of]
    loops: dict[int, control.StateSpace] = {}

    def cost() -> float:
        K = _block_controller(loops, sensor_of, ncon, nmeas, dt)
        try:
            return h2_norm(closed_loop_lft(P, K, nmeas, ncon))
        except DesignError:
            return float("inf")

    history = [cost()]
    steps = []
    for sweep in range(sweeps):
        for k in range(ncon):
            Pk = _close_others(parts, loops, k, sensor_of, dt)
            if Pk.nstates > max_states:
                raise DesignError(f"decentralised H2: loop u{k + 1} would have "
                                  f"{Pk.nstates} states (> max_states={max_states}); "
                                  "use fewer sweeps")
            Kk, rec = h2_design(Pk, 1, 1)
            loops[k] = Kk
            history.append(cost())
            steps.append({"sweep": sweep + 1, "loop": k, "order": int(Kk.nstates),
                          "loop_norm": float(rec["norm"])})
    K = _block_controller(loops, sensor_of, ncon, nmeas, dt)
    cl = closed_loop_lft(P, K, nmeas, ncon)
    poles = np.linalg.eigvals(np.asarray(cl.A, float))
    record: dict[str, Any] = {"method": "decentralised h2 (sequential loop closing)",
                              "discrete": dt is not None, "sweeps": sweeps,
                              "cost": history[-1], "cost_history": history, "steps": steps,
                              "loop_orders": [int(loops[k].nstates) for k in range(ncon)],
                              "sensor_of": sensor_of, "closed_loop_poles": poles}
    if dt is not None:
        record["spectral_radius"] = float(np.max(np.abs(poles)))
        stable = record["spectral_radius"] < 1.0
    else:
        record["max_real_part"] = float(np.max(poles.real))
        stable = record["max_real_part"] < 0.0
    if not stable or not np.isfinite(history[-1]):  # pragma: no cover - each step is optimal
        raise DesignError("decentralised H2: the final block-diagonal loop is not stable")
    return K, record


def decentralised_h2(plant: control.StateSpace, working: Sequence[int], *, Ws: object = 1.0,
                     Wm: object | None = None, R: object = 1e-2, noise: float = 1e-2,
                     sweeps: int = 1) -> tuple[control.StateSpace, dict[str, Any]]:
    """Decentralised H2 controller of the working actuators of a labelled beam ``plant``.

    Builds the same generalized plant as the centralised H2 library
    (:func:`generalized_plant` with ``actuators=working``), pairs each working ``u_k``
    with ``y_k`` (:func:`collocated_pairs`), designs by
    :func:`decentralised_h2_design`, and also the centralised optimum for comparison:
    the record holds ``centralised_cost`` and ``cost_ratio`` (``>= 1``). Returns the
    controller from the measured sensors ``y1..yp`` to the working actuators.
    """
    plant = check_statespace(plant, "plant")
    working = [int(a) for a in working]
    if not working:
        raise ModelError("decentralised_h2 needs at least one working actuator")
    P, nmeas, ncon = generalized_plant(plant, Ws=Ws, Wm=Wm, R=R, noise=noise,
                                       actuators=working)
    sensor_of = collocated_pairs(plant, working)
    K, rec = decentralised_h2_design(P, nmeas, ncon, sensor_of, sweeps=sweeps)
    _, crec = h2_design(P, nmeas, ncon)
    rec["centralised_cost"] = float(crec["norm"])
    rec["cost_ratio"] = float(rec["cost"] / crec["norm"]) if crec["norm"] > 0 else 1.0
    rec["pairs"] = [f"u{a + 1}-{plant.output_labels[s]}"
                    for a, s in zip(working, sensor_of, strict=True)]
    return K, rec
