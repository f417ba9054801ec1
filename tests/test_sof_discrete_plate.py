"""Discrete-time SOF library on the sampled plate (issue 18, item 4).

The 4-controller Levine-Athans library designed on the ZOH model of the 100-state ``plate4``
plate at the studies' 5 kHz (``dt = 2e-4`` s), with the library's default criterion
(``sensor_noise="auto"``: white sensor noise of 1e-3 of each sensor's open-loop RMS),
checked against independent references (scipy's discrete Lyapunov solver in diagonally
balanced coordinates, the noisy gradient derived by hand, numpy eigenvalues):

* the library's ``converged`` flag is true to the design: a mode that says converged has
  the relative gradient of the discrete cost with white sensor noise ``V``,
  ``G = 2 ((R + Gamma^T P Gamma) K (C L C^T + V) - Gamma^T P Phi L C^T)`` with ``L``
  driven by ``X0 + Gamma K V K^T Gamma^T``, recomputed here, below ``GRAD_TOL``, and far
  above it at ``1.1 K`` (sabotage); a mode that does not is reported with a
  ``DesignWarning``;
* every controller stabilises the sampled plant with a real margin:
  ``1 - max |z(Phi - Gamma K C)| >= MARGIN`` (measured 1.26e-3 .. 1.38e-3, the lightly damped
  first plate mode; the open-loop sampled plate has 1.25e-3). Noise-free, the nominal
  optimum put a pole at ``z ~ -1 + 1.7e-8`` and where the search ended hung on rounding;
* the gains are bounded, ``max |K| < K_MAX = 1`` (measured 0.06-0.08);
* sabotage: the continuous library's gains (high-gain rate feedback, fastest pole
  ~5e7 1/s on this plate) applied to the same sampled plant are unstable (``max |z|``
  measured 2.9 to 5.9e3), so the stability check can fail.

The discrete library takes ~10 s CPU at 100 states (one BLAS thread), so those tests are
``slow``; the sabotage runs without it (~3 s).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from ftavc.controllers import ControllerLibrary
from ftavc.exceptions import DesignWarning
from ftavc.models import discretize, plate_preset

DT = 2e-4  # s: the plate-ftc sampling (5 kHz)
R = 1e-2  # the library's and plate-ftc's control weight
GRAD_TOL = 1e-5  # independent relative gradient (design tol 1e-7)
K_MAX = 1.0  # bound on max |K| of every discrete controller (measured <= 0.08)
MARGIN = 1e-4  # 1 - max|z| of every sampled loop (measured >= 1.26e-3)


@pytest.fixture(scope="module")
def plants():
    P = plate_preset("plate4", n_modes=50).statespace()
    return P, discretize(P, DT)


@pytest.fixture(scope="module")
def discrete_lib(plants):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        lib = ControllerLibrary(plants[1], (0, 1), "sof", R=R)
    lib.caught_warnings = [str(w.message) for w in caught
                           if issubclass(w.category, DesignWarning)]
    return lib


def _gain(lib, mode) -> np.ndarray:
    """``K`` of ``u = -K y`` over all actuators (failed rows zero)."""
    return -np.asarray(lib[mode].D, float)


def _spectral_radius(Pd, K: np.ndarray) -> float:
    A, B, C = (np.asarray(x, float) for x in (Pd.A, Pd.B, Pd.C))
    return float(np.max(np.abs(np.linalg.eigvals(A - B[:, 1:] @ K @ C))))


def _relative_gradient(Pd, K: np.ndarray, working: list[int], rms) -> float:
    """Relative gradient of ``J = tr(P (X0 + Gamma K V K^T Gamma^T)) + tr(R K V K^T)``,
    ``X0 = Gamma_d Gamma_d^T``, ``Q = C^T C``, ``V = diag(rms^2)``, in scipy-balanced
    coordinates (a diagonal similarity: ``J`` and ``dJ/dK`` unchanged)."""
    A, B, C = (np.asarray(x, float) for x in (Pd.A, Pd.B, Pd.C))
    _, (s, _) = sla.matrix_balance(A, permute=False, separate=True)
    A = A * s[None, :] / s[:, None]
    B = B / s[:, None]
    C = C * s[None, :]
    Bd, Bu = B[:, :1], B[:, 1:][:, working]
    Kw = K[working, :]
    Rw = R * np.eye(len(working))
    V = np.diag(np.square(rms))
    Ac = A - Bu @ Kw @ C
    P = sla.solve_discrete_lyapunov(Ac.T, C.T @ C + C.T @ Kw.T @ Rw @ Kw @ C)
    L = sla.solve_discrete_lyapunov(Ac, Bd @ Bd.T + Bu @ Kw @ V @ Kw.T @ Bu.T)
    M = C @ L @ C.T + V
    first = (Rw + Bu.T @ P @ Bu) @ Kw @ M
    second = Bu.T @ P @ A @ L @ C.T
    return float(np.linalg.norm(first - second)
                 / max(np.linalg.norm(first), np.linalg.norm(second)))


@pytest.mark.slow
def test_discrete_library_converged_flag_is_true(plants, discrete_lib):
    n_conv = 0
    for mode in discrete_lib.modes:
        rec = discrete_lib.record(mode)
        K = _gain(discrete_lib, mode)
        working = [int(w[1:]) - 1 for w in rec["working"]]
        if not rec["converged"]:  # said, not silent
            said = f"working actuators {list(rec['working'])}"
            assert any(said in w for w in discrete_lib.caught_warnings), mode.name
            continue
        n_conv += 1
        assert rec["sensor_noise"]["auto"] is True
        rms = rec["sensor_noise"]["rms"]
        g = _relative_gradient(plants[1], K, working, rms)
        assert g < GRAD_TOL, (mode.name, g)
        # sabotage: a gain 10 % off the optimum is no stationary point
        assert _relative_gradient(plants[1], 1.1 * K, working, rms) > 100 * GRAD_TOL, mode.name
    assert n_conv == len(discrete_lib.modes)  # well posed with "auto": every mode converges


@pytest.mark.slow
def test_discrete_library_stabilises_sampled_plant_with_bounded_gains(plants, discrete_lib):
    for mode in discrete_lib.modes:
        assert discrete_lib[mode].dt == DT
        K = _gain(discrete_lib, mode)
        assert 1.0 - _spectral_radius(plants[1], K) >= MARGIN, mode.name
        assert np.max(np.abs(K)) < K_MAX, (mode.name, np.max(np.abs(K)))


def test_sabotage_continuous_gains_destabilise_sampled_plant(plants):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cont = ControllerLibrary(plants[0], (0, 1), "sof", R=R)
    gains = {mode.name: _gain(cont, mode) for mode in cont.modes}
    for name, K in gains.items():
        assert _spectral_radius(plants[1], K) > 1.0, name  # the stability check can fail
    # the gain bound can fail too: nominal max |K| measured 356 (u1+u2 failed: 0.18)
    assert max(np.max(np.abs(K)) for K in gains.values()) > K_MAX
