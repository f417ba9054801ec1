"""Frequency responses of models (``H(j w)`` or ``H(e^{j w T})``)."""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np

from .._validation import check_statespace, is_discrete

__all__ = ["frequency_response"]


def frequency_response(
    sys: control.StateSpace,
    freqs_hz: Sequence[float] | np.ndarray,
    inputs: Sequence[int] | None = None,
    outputs: Sequence[int] | None = None,
) -> np.ndarray:
    """Complex frequency response, shape ``(n_freq, n_outputs, n_inputs)``.

    Evaluated by a Hessenberg-free direct solve per frequency (python-control's
    ``frequency_response``), continuous or discrete by ``sys.dt``; frequencies above
    Nyquist are rejected for discrete models.
    """
    check_statespace(sys)
    f = np.asarray(freqs_hz, float)
    if is_discrete(sys):
        dt = 1.0 if sys.dt is True else float(sys.dt)
        if np.any(f > 0.5 / dt + 1e-9):
            raise ValueError(f"frequencies above Nyquist ({0.5 / dt:g} Hz) for dt={dt}")
    sub = sys
    if inputs is not None or outputs is not None:
        ii = list(range(sys.ninputs)) if inputs is None else list(inputs)
        oo = list(range(sys.noutputs)) if outputs is None else list(outputs)
        sub = control.ss(sys.A, np.asarray(sys.B)[:, ii], np.asarray(sys.C)[oo],
                         np.asarray(sys.D)[np.ix_(oo, ii)], sys.dt)
    resp = control.frequency_response(sub, 2 * np.pi * f, squeeze=False)
    H = np.asarray(resp.complex)  # (ny, nu, nf)
    return np.moveaxis(H, -1, 0)
