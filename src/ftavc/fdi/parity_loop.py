"""Parity relations in the loop: the closed loop ``u = K y + p`` with command outputs
``uc1..ucm`` (:func:`closed_loop`), the loop with a residual generator and sensor noise
(:func:`fault_loop`), both built by :func:`ftavc.lti.interconnect.closed_loop`, and the
exact ZOH simulator of an LTI system on a uniform grid (:func:`simulate_lti`)."""

from __future__ import annotations

from typing import Any

import control
import numpy as np

from .._validation import check_statespace, is_discrete
from ..exceptions import ModelError
from ..lti import sample_time, zoh
from ..lti.interconnect import closed_loop as lti_closed_loop
from ..lti.interconnect import ss_matrices
from ..models.signals import input_indices, output_indices


def simulate_lti(sys: control.StateSpace, t: np.ndarray, U: np.ndarray) -> np.ndarray:
    """Exact ZOH simulation of ``sys`` from rest on the uniform grid ``t``.

    ``U`` is ``(N, nu)`` or a batch ``(R, N, nu)`` of input records (all simulated
    together, one matrix product per step); returns ``(N, ny)`` or ``(R, N, ny)``.
    Continuous systems are discretised exactly at the step of ``t``.
    """
    t = np.asarray(t, float)
    if t.size < 2:
        raise ModelError("t needs at least two samples")
    h = np.diff(t)
    if not np.allclose(h, h[0], rtol=1e-6, atol=0):
        raise ModelError("t must be uniformly spaced")
    dt = float(h[0])
    n, m = sys.nstates, sys.ninputs
    if is_discrete(sys):
        if not np.isclose(float(sys.dt), dt, rtol=1e-9):
            raise ModelError(f"t has step {dt}, the discrete system has dt={sys.dt}")
        Phi, Gam = np.asarray(sys.A, float), np.asarray(sys.B, float)
    else:
        Phi, Gam = zoh(np.asarray(sys.A, float), np.asarray(sys.B, float).reshape(n, m), dt)
    C, D = np.asarray(sys.C, float), np.asarray(sys.D, float)
    U = np.asarray(U, float)
    single = U.ndim <= 2
    U = U.reshape(1, t.size, m) if single else U
    if U.shape[1:] != (t.size, m):
        raise ModelError(f"U must be (N, {m}) or (R, N, {m}) with N = {t.size}, got {U.shape}")
    R = U.shape[0]
    Y = U @ D.T
    if n:
        GU = U @ Gam.T
        PhiT, CT = Phi.T, C.T
        x = np.zeros((R, n))
        for k in range(t.size):
            Y[:, k] += x @ CT
            x = x @ PhiT + GU[:, k]
    return Y[0] if single else Y


def _ss(A, B, C, D, dt, inputs=None, outputs=None, name=None) -> control.StateSpace:
    A = np.atleast_2d(np.asarray(A, float))
    B = np.asarray(B, float).reshape(A.shape[0], -1) if A.size else np.asarray(B, float)
    kw: dict[str, Any] = {}
    if inputs is not None:
        kw["inputs"] = list(inputs)
    if outputs is not None:
        kw["outputs"] = list(outputs)
    if name is not None:
        kw["name"] = name
    return control.ss(A, B, C, D, 0 if dt is None else dt, **kw)


def closed_loop(plant: control.StateSpace, controller: control.StateSpace) -> control.StateSpace:
    """Closed loop of ``plant`` with ``u = K(q) y + p`` (additive actuator faults ``p``).

    Built by :func:`ftavc.lti.interconnect.closed_loop` (``actuator_faults=True``) and
    relabelled: the commands ``u1..um`` are called ``uc1..ucm`` here.

    Parameters
    ----------
    plant : StateSpace
        Inputs labelled ``d..`` / ``u1..um`` (any order), outputs ``y1..yp``.
    controller : StateSpace
        From all sensors ``y1..yp`` to all actuator commands ``u1..um`` (zero rows for
        removed actuators), the :mod:`ftavc.controllers` convention; a static gain
        ``u = -K y`` is a 0-state system with ``D = -K``.

    Returns
    -------
    StateSpace
        Inputs: the plant's non-actuator inputs (labels kept), then ``p1..pm``; outputs
        ``y1..yp`` followed by the commands ``uc1..ucm``. States: plant, then controller.
    """
    iu = _check_loop(plant, controller)
    cl = lti_closed_loop(plant, _all_to_all(controller, plant, iu), actuator_faults=True)
    outputs = list(plant.output_labels) + [f"uc{j + 1}" for j in range(len(iu))]
    return _ss(cl.A, cl.B, cl.C, cl.D, sample_time(plant), list(cl.input_labels), outputs,
               name="closed_loop")


def _check_loop(plant: control.StateSpace, controller: control.StateSpace) -> list[int]:
    """Named errors for a plant / controller pair that :func:`closed_loop` cannot wire."""
    check_statespace(plant, "plant")
    iu = input_indices(plant, "u")
    iy = output_indices(plant, "y")
    if not iu:
        raise ModelError("plant has no actuator inputs labelled 'u1..um'")
    if len(iy) != plant.noutputs:
        raise ModelError("plant outputs must all be sensors labelled 'y1..yp'")
    K = controller
    if not isinstance(K, control.StateSpace):
        raise ModelError(f"controller must be a python-control StateSpace, got {type(K).__name__}")
    if K.ninputs != plant.noutputs or K.noutputs != len(iu):
        raise ModelError(
            f"controller must map all {plant.noutputs} sensors to all {len(iu)} actuators, "
            f"got {K.ninputs} inputs and {K.noutputs} outputs"
        )
    if is_discrete(plant) != is_discrete(K) or (
        is_discrete(plant) and not np.isclose(float(plant.dt), float(K.dt))
    ):
        raise ModelError(
            f"plant (dt={plant.dt}) and controller (dt={K.dt}) must share the time base"
        )
    return iu


def _all_to_all(K: control.StateSpace, plant: control.StateSpace,
                iu: list[int]) -> control.StateSpace:
    """``K`` with its inputs labelled by the plant's sensors and outputs by its actuators, in
    order (the all-sensors-to-all-actuators convention, whatever ``K``'s own labels)."""
    Ak, Bk, Ck, Dk = ss_matrices(K)
    return _ss(Ak, Bk, Ck, Dk, sample_time(plant), list(plant.output_labels),
               [plant.input_labels[i] for i in iu])


def fault_loop(
    plant: control.StateSpace,
    controller: control.StateSpace,
    monitor: control.StateSpace,
) -> control.StateSpace:
    """Closed loop + residual generator as one LTI system (for exact simulation).

    ``u = K(q) y + p`` drives ``plant``; ``monitor`` receives the commanded signals
    ``u1..um`` (i.e. ``K y``, without the fault), the disturbance inputs it knows (by
    label) and the sensors plus sensor noise ``y + n`` (the noise reaches the FDI filter
    only, as in Figure 2-10).

    Returns
    -------
    StateSpace
        Inputs ``[plant non-actuator inputs (d...), p1..pm, n1..np]``; outputs
        ``[y1..yp, uc1..ucm, f1..fk]``. Discretise it exactly (ZOH) to simulate.
    """
    iu = _check_loop(plant, controller)
    if not isinstance(monitor, control.StateSpace):
        raise ModelError(f"monitor must be a python-control StateSpace, got "
                         f"{type(monitor).__name__}")
    ny, m = plant.noutputs, len(iu)
    other = [lab for i, lab in enumerate(plant.input_labels) if i not in iu]
    ylab = list(plant.output_labels)
    # sensor noise as a plant augmentation: inputs n reach only the monitor's copy of the
    # sensors, the outputs "_ym.." = y + n (not sensor labels: the controller reads y)
    noisy = [f"_ym{j + 1}" for j in range(ny)]
    A, B, C, D = (np.asarray(x, float) for x in (plant.A, plant.B, plant.C, plant.D))
    n = A.shape[0]
    aug = _ss(A, np.hstack([B, np.zeros((n, ny))]), np.vstack([C, C]),
              np.block([[D, np.zeros((ny, ny))], [D, np.eye(ny)]]), sample_time(plant),
              list(plant.input_labels) + [f"_n{j + 1}" for j in range(ny)], ylab + noisy)
    bad = [lab for lab in monitor.input_labels
           if lab not in ylab and lab not in plant.input_labels]
    if bad:
        raise ModelError(f"monitor input {bad[0]!r} is not a plant signal")
    rename = dict(zip(ylab, noisy))
    mon = _ss(monitor.A, monitor.B, monitor.C, monitor.D, sample_time(plant),
              [rename.get(lab, lab) for lab in monitor.input_labels],
              list(monitor.output_labels))
    cl = lti_closed_loop(aug, _all_to_all(controller, plant, iu), mon, actuator_faults=True)
    no = len(other)
    # columns [other, noise, p] -> [other, p, noise]; rows [y, y + n, u_c, f] -> [y, u_c, f]
    cols = list(range(no)) + list(range(no + ny, no + ny + m)) + list(range(no, no + ny))
    rows = list(range(ny)) + list(range(2 * ny, cl.noutputs))
    Bc, Cc, Dc = (np.asarray(x, float) for x in (cl.B, cl.C, cl.D))
    inputs = other + [f"p{j + 1}" for j in range(m)] + [f"n{j + 1}" for j in range(ny)]
    outputs = ylab + [f"uc{j + 1}" for j in range(m)] + list(monitor.output_labels)
    return _ss(cl.A, Bc[:, cols], Cc[rows], Dc[np.ix_(rows, cols)], sample_time(plant),
               inputs, outputs, "fault_loop")
