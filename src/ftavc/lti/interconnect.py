"""The one closed-loop interconnection of ftavc: plant, controller and monitor wired by
their signal labels.

Every closed loop in the project (controller-library loop poles, parity and Beard-Jones
residual responses, study frequency responses, switching-stability analysis, the
simulator's per-mode loops) is built here, so the labels, the sign convention and the
treatment of feed-through are the same everywhere.

Conventions (docs/CONVENTIONS.md): the plant's actuators are the inputs labelled
``u1..um``, every other input is exogenous (``d``, ``n1``..., kept with its label); the
sensors are the outputs labelled ``y1..yp``. A controller maps sensors to actuator
commands, ``u_c = K(y)`` (a static gain ``u = -K y`` is a 0-state system with
``D = -K``); a monitor (residual generator) reads plant signals by label: commanded
actuators ``u_i``, exogenous inputs it knows (``d``) and sensors ``y_j``.
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np

from ..exceptions import ModelError
from ._time import sample_time

__all__ = ["closed_loop", "label_indices", "ss_matrices"]

#: largest condition number of ``I - D_yu D_K`` accepted for the algebraic loop
ALGEBRAIC_LOOP_COND = 1e10


def label_indices(labels: Sequence[str], prefix: str) -> list[int]:
    """Indices of the labels that are ``prefix`` or ``prefix`` followed by digits.

    Strict on purpose: ``label_indices(["d", "dA1", "d2"], "d")`` is ``[0, 2]``; a fault
    named ``dA1`` is not a disturbance.
    """
    out = []
    for i, lab in enumerate(labels):
        rest = lab[len(prefix):]
        if lab.startswith(prefix) and (rest == "" or rest.isdigit()):
            out.append(i)
    return out


def ss_matrices(sys: control.StateSpace) -> tuple[np.ndarray, ...]:
    """``(A, B, C, D)`` of ``sys`` as float arrays of consistent shapes (also for 0 states,
    where python-control may return empty arrays of other shapes)."""
    n, m, p = sys.nstates, sys.ninputs, sys.noutputs
    return tuple(np.asarray(M, float).reshape(s) for M, s in (
        (sys.A, (n, n)), (sys.B, (n, m)), (sys.C, (p, n)), (sys.D, (p, m))))


def _is_default(labels: Sequence[str], prefix: str) -> bool:
    return all(lab == f"{prefix}[{i}]" for i, lab in enumerate(labels))


def _wire(names: Sequence[str], available: Sequence[str], what: str, default: str) -> list[int]:
    """Positions in ``available`` of the signals ``names`` (python-control's default labels
    ``u[0]..`` / ``y[0]..`` mean "all of them, in order")."""
    if _is_default(names, default) and len(names) == len(available):
        return list(range(len(available)))
    pos = {lab: i for i, lab in enumerate(available)}
    missing = [lab for lab in names if lab not in pos]
    if missing:
        raise ModelError(f"{what} signals {missing} are not among {list(available)}")
    return [pos[lab] for lab in names]


def _check_time_base(*systems: control.StateSpace) -> float | None:
    dts = [sample_time(s) for s in systems]
    if any((a is None) != (dts[0] is None) for a in dts) or (
            dts[0] is not None and not np.allclose(dts, dts[0], rtol=1e-9, atol=0.0)):
        raise ModelError(f"plant, controller and monitor must share the time base, got dt = "
                         f"{[s.dt for s in systems]}: discretise the plant at the controller's "
                         "dt first")
    return dts[0]


def closed_loop(plant: control.StateSpace, controller: control.StateSpace,
                monitor: control.StateSpace | None = None, *, actuator_faults: bool = False,
                command_outputs: bool = True) -> control.StateSpace:
    r"""Closed loop of ``plant`` with ``u = controller(y) (+ p)`` and an optional monitor.

    With the plant :math:`\dot x = A x + B_w w + B_u u_a`, :math:`y = C x + D_w w + D_u u_a`,
    the controller :math:`\dot x_k = A_k x_k + B_k y`, :math:`u_c = C_k x_k + D_k y` and
    :math:`u_a = u_c + p`, the algebraic loop is solved exactly,
    :math:`y = (I - D_u D_k)^{-1} (C x + D_u C_k x_k + D_w w + D_u p)`, which is the
    interconnection eq. 2-5 / 3-6 of the dissertation closes (with ``D_u = 0`` for the
    modal beam models; identified models have ``D_u != 0``).

    Parameters
    ----------
    plant : StateSpace
        Actuators labelled ``u1..um``, sensors ``y1..yp``; other inputs are exogenous
        and other outputs (performance signals) are passed through.
    controller : StateSpace
        Inputs: sensor labels (a subset of the plant's); outputs: actuator labels. With
        python-control's default labels it must map all sensors to all actuators.
    monitor : StateSpace, optional
        A residual generator whose inputs are plant signal labels (``u_i`` meaning the
        *commanded* actuator signal, exogenous labels such as ``d``, sensors ``y_j``);
        its outputs are appended to the loop's outputs and its states to the loop's.
    actuator_faults : bool
        Add inputs ``p1..pm`` (additive actuator faults, ``u_a = u_c + p``) after the
        exogenous inputs.
    command_outputs : bool
        Append the actuator commands ``u1..um`` to the outputs (after the plant's).

    Returns
    -------
    StateSpace
        Inputs: exogenous (labels kept), then ``p1..pm``; outputs: the plant's, the
        commands, the monitor's; states: plant, controller, monitor. Same ``dt``.

    Raises
    ------
    ModelError
        Unknown labels, a time-base mismatch, or an ill-posed algebraic loop
        (``cond(I - D_u D_k) > 1e10``).

    Examples
    --------
    >>> import control, numpy as np
    >>> P = control.ss([[-1.0]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.0]],
    ...                inputs=["d", "u1"], outputs=["y1"])
    >>> K = control.ss([], [], [], [[-2.0]], inputs=["y1"], outputs=["u1"])
    >>> cl = closed_loop(P, K)
    >>> float(cl.A[0, 0]), list(cl.input_labels), list(cl.output_labels)
    (-3.0, ['d'], ['y1', 'u1'])
    """
    systems = [plant, controller] + ([monitor] if monitor is not None else [])
    for name, s in zip(("plant", "controller", "monitor"), systems, strict=False):
        if not isinstance(s, control.StateSpace):
            raise ModelError(f"{name} must be a python-control StateSpace, got {type(s).__name__}")
    dt = _check_time_base(*systems)
    iu = label_indices(plant.input_labels, "u")
    iy = label_indices(plant.output_labels, "y")
    if not iu or not iy:
        raise ModelError("plant needs actuator inputs 'u1..um' and sensor outputs 'y1..yp', "
                         f"got inputs {list(plant.input_labels)}, outputs "
                         f"{list(plant.output_labels)}")
    iw = [i for i in range(plant.ninputs) if i not in iu]
    u_labels = [plant.input_labels[i] for i in iu]
    y_labels = [plant.output_labels[i] for i in iy]
    sens = _wire(controller.input_labels, y_labels, "controller input", "u")
    acts = _wire(controller.output_labels, u_labels, "controller output", "y")

    A, B, C, D = ss_matrices(plant)
    Ak = ss_matrices(controller)[0]
    n, nk, m, ny, nw = A.shape[0], Ak.shape[0], len(iu), C.shape[0], len(iw)
    Kd, Kc, Kb = _in_plant_coordinates(controller, [iy[j] for j in sens], acts, ny, m)
    Bw, Bu, Dw, Du = B[:, iw], B[:, iu], D[:, iw], D[:, iu]
    L = np.eye(ny) - Du @ Kd
    if np.linalg.cond(L) > ALGEBRAIC_LOOP_COND:
        raise ModelError("algebraic loop is ill-posed: I - D_yu D_K is singular "
                         f"(cond = {np.linalg.cond(L):.3g}); the plant's feed-through and "
                         "the controller's direct term cancel")
    Cy = np.linalg.solve(L, np.hstack([C, Du @ Kc]))
    Dyw, Dyp = np.linalg.solve(L, Dw), np.linalg.solve(L, Du)
    Cu = Kd @ Cy + np.hstack([np.zeros((m, n)), Kc])
    Duw, Dup = Kd @ Dyw, Kd @ Dyp
    Acl = np.block([[A, np.zeros((n, nk))], [np.zeros((nk, n)), Ak]])
    Acl += np.vstack([Bu @ Cu, Kb @ Cy])
    Bw_cl = np.vstack([Bw + Bu @ Duw, Kb @ Dyw])
    Bp_cl = np.vstack([Bu @ (Dup + np.eye(m)), Kb @ Dyp])
    # signal rows available to a monitor / the outputs: [y; u_c; w]
    sig_labels = list(plant.output_labels) + u_labels + [plant.input_labels[i] for i in iw]
    SX = np.vstack([Cy, Cu, np.zeros((nw, n + nk))])
    SW = np.vstack([Dyw, Duw, np.eye(nw)])
    SP = np.vstack([Dyp, Dup, np.zeros((nw, m))])
    out_rows = list(range(ny)) + (list(range(ny, ny + m)) if command_outputs else [])
    out_labels = [sig_labels[i] for i in out_rows]
    Ccl, Dw_cl, Dp_cl = SX[out_rows], SW[out_rows], SP[out_rows]
    if monitor is not None:
        rows = _wire(monitor.input_labels, sig_labels, "monitor input", "u")
        Acl, Bw_cl, Bp_cl, Ccl, Dw_cl, Dp_cl = _append_monitor(
            monitor, (SX[rows], SW[rows], SP[rows]), Acl, Bw_cl, Bp_cl, Ccl, Dw_cl, Dp_cl)
        out_labels += list(monitor.output_labels)
    in_labels = [plant.input_labels[i] for i in iw]
    Bcl, Dcl = Bw_cl, Dw_cl
    if actuator_faults:
        Bcl, Dcl = np.hstack([Bw_cl, Bp_cl]), np.hstack([Dw_cl, Dp_cl])
        in_labels += [f"p{k + 1}" for k in range(m)]
    args = (Acl, Bcl.reshape(Acl.shape[0], len(in_labels)), Ccl, Dcl)
    kw = {"inputs": in_labels, "outputs": out_labels}
    return control.ss(*args, dt, **kw) if dt is not None else control.ss(*args, **kw)


def _in_plant_coordinates(controller: control.StateSpace, sensor_rows: list[int],
                          acts: list[int], ny: int, m: int) -> tuple[np.ndarray, ...]:
    """The controller on all plant outputs and all actuators: ``u_c = Kc xk + Kd y``,
    ``xk' = Ak xk + Kb y`` (selection matrices from the label wiring)."""
    _, Bk, Ck, Dk = ss_matrices(controller)
    S = np.zeros((len(sensor_rows), ny))
    S[np.arange(len(sensor_rows)), sensor_rows] = 1.0
    T = np.zeros((m, len(acts)))
    T[acts, np.arange(len(acts))] = 1.0
    return T @ Dk @ S, T @ Ck, Bk @ S


def _append_monitor(monitor: control.StateSpace, V: tuple[np.ndarray, ...], Acl, Bw_cl,
                    Bp_cl, Ccl, Dw_cl, Dp_cl) -> tuple[np.ndarray, ...]:
    """Cascade a monitor reading the loop signals ``v = VX x + VW w + VP p``: its states
    after the loop's, its outputs after the loop's."""
    Am, Bm, Cm, Dm = ss_matrices(monitor)
    VX, VW, VP = V
    nm, nl = Am.shape[0], Acl.shape[0]
    Acl = np.block([[Acl, np.zeros((nl, nm))], [Bm @ VX, Am]])
    Ccl = np.block([[Ccl, np.zeros((Ccl.shape[0], nm))], [Dm @ VX, Cm]])
    return (Acl, np.vstack([Bw_cl, Bm @ VW]), np.vstack([Bp_cl, Bm @ VP]), Ccl,
            np.vstack([Dw_cl, Dm @ VW]), np.vstack([Dp_cl, Dm @ VP]))
