"""Model interconnections: anti-aliasing filters, sensor-noise inputs, sampling.

All functions take and return python-control ``StateSpace`` objects and keep
input/output names, so that the signal layout (``d``, ``u1..um``, ``n1..nm``;
``y1..ym``) can be found by label downstream (:func:`input_indices`).
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np
import scipy.signal as sig

from .._validation import as_vector, check_positive, check_statespace, is_discrete
from ..exceptions import ModelError
from ..lti import zoh
from ..lti.interconnect import label_indices as _label_indices

__all__ = [
    "add_antialiasing",
    "add_noise_inputs",
    "butterworth",
    "discretize",
    "input_indices",
    "output_indices",
]


def input_indices(sys: control.StateSpace, prefix: str) -> list[int]:
    """Indices of inputs whose label is ``prefix`` or ``prefix`` + digits.

    ``input_indices(sys, "u")`` gives the actuators, ``"d"`` the disturbances and
    ``"n"`` the sensor-noise inputs of models built by :mod:`ftavc.models`.
    """
    return _label_indices(sys.input_labels, prefix)


def output_indices(sys: control.StateSpace, prefix: str = "y") -> list[int]:
    """Indices of outputs whose label is ``prefix`` or ``prefix`` + digits."""
    return _label_indices(sys.output_labels, prefix)


def butterworth(order: int = 4, cutoff_hz: float = 600.0) -> tuple[np.ndarray, ...]:
    """Analog Butterworth low-pass ``(A, B, C, D)`` with unit DC gain."""
    if order < 1:
        raise ModelError(f"anti-aliasing order must be >= 1, got {order}")
    check_positive(cutoff_hz, "cutoff_hz")
    z, p, k = sig.butter(order, 2 * np.pi * cutoff_hz, analog=True, output="zpk")
    A, B, C, D = sig.zpk2ss(z, p, k)
    return A, B, C, D


def add_antialiasing(
    sys: control.StateSpace, cutoff_hz: float = 600.0, order: int = 4
) -> control.StateSpace:
    """Append a Butterworth low-pass on every output (the sensor anti-aliasing filters).

    The dissertation's hardware used 4-pole Butterworth filters at 600 Hz (Ch. III,
    "Experimental Model"). The filter states are appended after the plant states and
    named ``aa<k>_<j>`` (output k, filter state j). Continuous-time ``sys`` only:
    filter first, then :func:`discretize`.
    """
    check_statespace(sys)
    if is_discrete(sys):
        raise ModelError("add_antialiasing needs a continuous-time model; discretise afterwards")
    Af, Bf, Cf, Df = butterworth(order, cutoff_hz)
    ny = sys.noutputs
    nf = Af.shape[0]
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    Afb = np.kron(np.eye(ny), Af)
    Bfb = np.kron(np.eye(ny), Bf)
    Cfb = np.kron(np.eye(ny), Cf)
    Dfb = np.kron(np.eye(ny), Df)
    n = sys.nstates
    A2 = np.block([[A, np.zeros((n, ny * nf))], [Bfb @ C, Afb]])
    B2 = np.vstack([B, Bfb @ D])
    C2 = np.hstack([Dfb @ C, Cfb])
    D2 = Dfb @ D
    states = list(sys.state_labels) + [f"aa{k + 1}_{j + 1}" for k in range(ny) for j in range(nf)]
    return control.ss(
        A2, B2, C2, D2, inputs=list(sys.input_labels), outputs=list(sys.output_labels),
        states=states, name=f"{sys.name}_aa",
    )


def add_noise_inputs(sys: control.StateSpace, rms: float | Sequence[float]) -> control.StateSpace:
    """Append one input per output, ``n_k``, that adds ``rms_k * n_k`` to output k.

    Drive ``n_k`` with unit-variance noise to get sensor noise of RMS ``rms_k``.
    Call before :func:`add_antialiasing` to have the noise filtered like the sensor.
    """
    check_statespace(sys)
    ny = sys.noutputs
    r = np.broadcast_to(as_vector(rms, "rms"), (ny,)) if np.ndim(rms) == 0 else as_vector(
        rms, "rms", ny
    )
    check_positive(r, "rms", allow_zero=True)
    B = np.hstack([np.asarray(sys.B), np.zeros((sys.nstates, ny))])
    D = np.hstack([np.asarray(sys.D), np.diag(r)])
    inputs = list(sys.input_labels) + [f"n{k + 1}" for k in range(ny)]
    return control.ss(
        sys.A, B, sys.C, D, sys.dt, inputs=inputs, outputs=list(sys.output_labels),
        states=list(sys.state_labels), name=f"{sys.name}_noise",
    )


def discretize(sys: control.StateSpace, dt: float) -> control.StateSpace:
    """Exact zero-order-hold discretisation, keeping names.

    ``Phi = e^{A T}``, ``Gamma = int_0^T e^{A s} ds B``, computed from the matrix
    exponential of the augmented matrix ``[[A, B], [0, 0]] T`` (:func:`ftavc.lti.zoh`), as
    ``control.c2d(sys, dt, 'zoh')``. The columns of ``Gamma`` are the discrete fault
    directions of the actuators (see :mod:`ftavc.fdi.beard_jones`).
    """
    check_statespace(sys)
    if is_discrete(sys):
        raise ModelError(f"discretize needs a continuous-time model, got dt={sys.dt}")
    check_positive(dt, "dt")
    Phi, Gamma = zoh(sys.A, sys.B, dt)
    return control.ss(
        Phi, Gamma, sys.C, sys.D, dt, inputs=list(sys.input_labels),
        outputs=list(sys.output_labels), states=list(sys.state_labels), name=f"{sys.name}_d",
    )
