"""Band-limited disturbance criterion for the Levine-Athans design (issue 18).

With ``X0 = B_d B_d^T`` the SOF cost ``tr(P X0)`` (eq. 3-6 with an impulsive initial state)
is the squared H2 norm from a *white* disturbance to the weighted outputs. On a plate of
hundreds of modes almost all of that power sits far above the band the structure is
excited in, so the optimal gains grow with the model order. A vibration engineer states
the disturbance as band-limited instead: white noise ``w`` through a stable low-pass
shaping filter ``F = (A_f, B_f, C_f, D_f)`` (default: Butterworth, unit DC gain, corner
``f_c``) into the disturbance input. The design model is then the plant augmented with
the filter::

    x = [x_plant; x_f],  A_aug = [[A, B_d C_f], [0, A_f]],  B_aug = [B_u; 0],
    C_aug = [C, 0],  B_w = [B_d D_f; B_f],  Q_aug = blkdiag(Q, 0),  X0 = B_w B_w^T,

so the cost ``tr(P_aug X0)`` is the squared H2 norm of the closed loop from ``w`` through
``F`` to the weighted outputs. The sensors see the plant only (a plant with feed-through
from the disturbance to the sensors is refused: it would let them see the filter). The
controller stays ``u = -K y``; the closed loop is block triangular, so it is stable iff
the plant's loop ``A - B_u K C`` is (the filter is stable). Discrete plants: the filter
is discretised at the plant's ``dt`` by the exact ZOH (:func:`ftavc.lti.zoh`), the same
augmentation follows.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .._validation import check_statespace, is_discrete
from ..exceptions import ModelError
from ..lti import zoh
from ..models.signals import butterworth, input_indices

__all__ = ["ShapedPlant", "pad_weight", "shape_disturbance", "shaping_filter"]

#: Butterworth order of the default shaping filter (roll-off 40 dB/decade above f_c)
DEFAULT_ORDER = 2


def shaping_filter(band_hz: float, order: int = DEFAULT_ORDER,
                   dt: float | None = None) -> control.StateSpace:
    """Butterworth low-pass of unit DC gain at ``band_hz`` (continuous, or ZOH at ``dt``)."""
    if not (isinstance(band_hz, (int, float, np.floating)) and np.isfinite(band_hz)
            and band_hz > 0):
        raise ModelError(f"disturbance_band_hz must be a positive number of Hz, got {band_hz!r}")
    if not isinstance(order, (int, np.integer)) or order < 1:
        raise ModelError(f"shaping filter order must be an integer >= 1, got {order!r}")
    Af, Bf, Cf, Df = butterworth(int(order), float(band_hz))
    if dt is None:
        return control.ss(Af, Bf, Cf, Df, name="shaping")
    Phi, Gam = zoh(Af, Bf, float(dt))
    return control.ss(Phi, Gam, Cf, Df, float(dt), name="shaping")


def pad_weight(Q: np.ndarray, n: int) -> np.ndarray:
    """``blkdiag(Q, 0)`` of size ``n``: a state weight extended by unweighted states (the
    design-model augmentations of this module and :mod:`._sof_noise`)."""
    Qa = np.zeros((n, n))
    k = Q.shape[0]
    Qa[:k, :k] = Q
    return Qa


@dataclass
class ShapedPlant:
    """The augmented design model of :func:`shape_disturbance`.

    Attributes
    ----------
    sys : StateSpace
        Inputs as the plant's, the disturbance inputs ``d...`` now the white inputs ``w``
        of the filters (same labels), states ``[x_plant; x_f]`` (filter states
        ``wf<k>_<j>``), outputs the plant's.
    n_plant, n_filter : int
        Plant and filter state counts.
    info : dict
        ``{"filter": "butterworth" | "user", "band_hz", "order", "n_filter_states"}``.
    """

    sys: control.StateSpace
    n_plant: int
    n_filter: int
    info: dict

    def weight(self, Q: np.ndarray) -> np.ndarray:
        """``blkdiag(Q, 0)``: the plant's state weight, nothing on the filter states."""
        return pad_weight(Q, self.n_plant + self.n_filter)

    def covariance(self) -> np.ndarray:
        """``X0 = B_w B_w^T`` of the augmented model (``w`` white, unit intensity)."""
        Bw = np.asarray(self.sys.B, float)[:, input_indices(self.sys, "d")]
        return Bw @ Bw.T


def _user_filter(filt: object, nd: int, dt: float | None) -> control.StateSpace:
    if not isinstance(filt, control.StateSpace):
        raise ModelError("disturbance_filter must be a control.StateSpace, got "
                         f"{type(filt).__name__}")
    filt = check_statespace(filt, "disturbance_filter")
    if (filt.ninputs, filt.noutputs) not in ((1, 1), (nd, nd)):
        raise ModelError(f"disturbance_filter must be SISO or {nd} x {nd} (one channel per "
                         f"disturbance input), got {filt.noutputs} x {filt.ninputs}")
    if dt is None and is_discrete(filt):
        raise ModelError("a discrete disturbance_filter cannot shape a continuous plant")
    if dt is not None and not is_discrete(filt):
        Phi, Gam = zoh(np.asarray(filt.A, float), np.asarray(filt.B, float), dt)
        filt = control.ss(Phi, Gam, filt.C, filt.D, dt)
    elif dt is not None and not np.isclose(float(filt.dt), dt):
        raise ModelError(f"disturbance_filter dt={filt.dt} differs from the plant dt={dt}")
    eig = np.linalg.eigvals(np.asarray(filt.A, float)) if filt.nstates else np.zeros(0)
    unstable = np.any(np.abs(eig) >= 1.0) if dt is not None else np.any(eig.real >= 0.0)
    if unstable:
        raise ModelError("disturbance_filter must be asymptotically stable (it shapes a "
                         "stationary disturbance)")
    return filt


def shape_disturbance(plant: control.StateSpace, band_hz: float | None = None,
                      filt: control.StateSpace | None = None,
                      order: int = DEFAULT_ORDER) -> ShapedPlant:
    """Augment ``plant`` with a low-pass shaping filter on its disturbance inputs.

    Parameters
    ----------
    plant : StateSpace
        Inputs labelled ``d...`` (disturbances) and ``u...`` (actuators), continuous or
        discrete; zero feed-through from the disturbances to the outputs.
    band_hz : float, optional
        Corner of the default Butterworth filter (unit DC gain, order ``order``), one per
        disturbance input.
    filt : StateSpace, optional
        A user filter instead (SISO: one copy per disturbance input, or square over
        them), asymptotically stable; continuous filters are ZOH-discretised at a
        discrete plant's ``dt``. Exactly one of ``band_hz`` and ``filt``.

    Returns
    -------
    ShapedPlant
        See the module docstring for the matrices.

    Raises
    ------
    ModelError
        No disturbance input, disturbance feed-through ``D_d != 0``, a bad filter.
    """
    plant = check_statespace(plant, "plant")
    if (band_hz is None) == (filt is None):
        raise ModelError("give exactly one of disturbance_band_hz and disturbance_filter")
    idist = input_indices(plant, "d")
    if not idist:
        raise ModelError("a shaped disturbance needs inputs labelled d (or d1..)")
    nd = len(idist)
    dt = float(plant.dt) if is_discrete(plant) and plant.dt is not True else None
    if is_discrete(plant) and dt is None:
        raise ModelError("a discrete plant needs a numeric dt to discretise the shaping filter")
    A, B, C, D = (np.asarray(x, float) for x in (plant.A, plant.B, plant.C, plant.D))
    Dd = D[:, idist]
    if np.max(np.abs(Dd), initial=0.0) > 0:
        raise ModelError(
            "a shaped disturbance needs zero feed-through from the disturbance to the sensors "
            f"(max |D_d| = {np.max(np.abs(Dd)):.3g}): the sensors would see the filter states")
    if filt is None:
        F = shaping_filter(band_hz, order, dt)
        info = {"filter": "butterworth", "band_hz": float(band_hz), "order": int(order)}
    else:
        F = _user_filter(filt, nd, dt)
        info = {"filter": "user", "band_hz": None, "order": int(F.nstates)}
    Af, Bf, Cf, Df = (np.asarray(x, float) for x in (F.A, F.B, F.C, F.D))
    if F.ninputs == 1 and nd > 1:
        Af, Bf, Cf, Df = (np.kron(np.eye(nd), x) for x in (Af, Bf, Cf, Df))
    n, nf = A.shape[0], Af.shape[0]
    Bd = B[:, idist]
    A2 = np.block([[A, Bd @ Cf], [np.zeros((nf, n)), Af]])
    B2 = np.vstack([B, np.zeros((nf, B.shape[1]))])
    B2[:n, idist] = Bd @ Df
    B2[n:, idist] = Bf
    C2 = np.hstack([C, np.zeros((C.shape[0], nf))])
    per = nf // nd
    states = list(plant.state_labels) + [f"wf{k + 1}_{j + 1}" for k in range(nd)
                                         for j in range(per)]
    kw = {"inputs": list(plant.input_labels), "outputs": list(plant.output_labels),
          "states": states, "name": f"{plant.name}_shaped"}
    args = (A2, B2, C2, D)
    sys = control.ss(*args, dt, **kw) if dt is not None else control.ss(*args, **kw)
    info["n_filter_states"] = int(nf)
    return ShapedPlant(sys=sys, n_plant=n, n_filter=nf, info=info)
