"""Assembly of one loop configuration: plant + controller + monitor -> discrete LTI.

For a fault mode (controller, monitor), a plant, actuator gains ``g``, a sensor mask and
the guard's overrides, :func:`assemble` builds ``x+ = Phi x + Gamma w, z = H x + J w``
with ``x = [x_plant, x_controller, x_monitor, (x_delay)]``, the exogenous inputs
``w = [d, noise, p, bias, dither, hold, clip]`` and the outputs ``z = [r, y_meas, u_cmd]``.

The loop itself is the one interconnection of the project,
:func:`ftavc.lti.closed_loop`; what this module adds is the model of the hardware
between the plant and the controller, :func:`interface_plant` (the plant as the
controller sees it):

* **ADC**: ``y_meas = S (y + noise + bias) + hold``: the sensor mask ``S`` (0 for a
  failed or replaced sensor), sensor noise (at the sensor unless the plant has noise
  inputs ``n1..``), a bias, and ``hold`` (one per sensor), the value a replaced sample
  takes (the guard's last good value, ``Guard(policy="hold")``; 0 when unused);
* **DAC**: ``u_cmd = (1 - c) (v + q_mask q) + c clip``, with ``v`` the controller's
  output, the probing dither ``q`` and the guard's actuator-limit override ``clip``
  (command mask ``c``), an optional one-sample DAC delay, and the applied actuation
  ``u_app = g u_cmd + p`` (actuator gains ``g``: 0 for a failed actuator; additive
  faults ``p``).

The monitor reads ``u_cmd`` (the command actually sent, at the DAC when delayed),
``y_meas`` and the known disturbance.  A continuous loop is discretised exactly (ZOH,
:func:`ftavc.lti.zoh`).
"""

from __future__ import annotations

import control
import numpy as np

from ..exceptions import ModelError
from ..lti import zoh
from ..lti.interconnect import closed_loop
from .lifting import Config

__all__ = ["N_BASE_GROUPS", "assemble", "input_offsets", "interface_plant", "monitor_input"]

N_BASE_GROUPS = 5  # d, noise, p, bias, dither; then hold, clip (only when used)
_GROUPS = ("n", "p", "b", "q", "h", "c")  # labels of the w groups after d


def input_offsets(nd: int, my: int, mu: int) -> np.ndarray:
    """Start of each group of ``w = [d, n, p, b, q, hold, clip]`` (and the end)."""
    return np.cumsum([0, nd, my, mu, my, mu, my, mu])


def monitor_input(sim, lab: str) -> tuple[str, int]:
    """Plant signal feeding the monitor input labelled ``lab``: ``("u"|"y"|"w", index)``."""
    if lab.startswith("u") and lab[1:].isdigit():
        k = int(lab[1:]) - 1
        if 0 <= k < sim.mu:
            return ("u", k)
    if lab.startswith("y") and lab[1:].isdigit():
        k = int(lab[1:]) - 1
        if 0 <= k < sim.my:
            return ("y", k)
    labels = [sim.plant.input_labels[i] for i in sim.d_idx]
    if lab in labels:
        return ("w", labels.index(lab))
    raise ModelError(
        f"monitor input {lab!r} is not a plant signal (u1..u{sim.mu}, y1..y{sim.my}, "
        f"or a disturbance {labels})"
    )


def _ss(A, B, C, D, dt, inputs, outputs) -> control.StateSpace:
    kw = {"inputs": list(inputs), "outputs": list(outputs)}
    args = (A, B.reshape(A.shape[0], len(inputs)), C.reshape(len(outputs), A.shape[0]), D)
    return control.ss(*args, dt, **kw) if dt is not None else control.ss(*args, **kw)


def interface_plant(sim, plant: tuple, g: np.ndarray, smask: np.ndarray, dmask: np.ndarray,
                    cmask: np.ndarray, overrides: bool) -> control.StateSpace:
    """The plant as the controller sees it: plant + ADC + DAC (module docstring).

    Inputs: the exogenous ``w`` (the plant's disturbance labels, then ``n1..``, ``p1..``,
    ``b1..``, ``q1..``, and with ``overrides`` ``h1..``, ``c1..``), then the controller
    output ``u1..um``. Outputs: ``y1..`` (``y_meas``) and ``ucmd1..`` (``u_cmd``). States:
    the plant's, then the DAC delay's. Same time base as the loop.
    """
    Ap, Bp, Cp, Dp = plant
    mu, my, nd, npl = sim.mu, sim.my, len(sim.d_idx), Ap.shape[0]
    ow = input_offsets(nd, my, mu)
    nw = int(ow[-1] if overrides else ow[N_BASE_GROUPS])
    wd, wn, wp, wb, wq, wh, wc = (slice(ow[i], ow[i + 1]) for i in range(7))
    Bu, Du = Bp[:, sim.u_idx], Dp[sim.y_idx][:, sim.u_idx]
    Cy = Cp[sim.y_idx]
    # sent command u_cmd = Kv v + Kw w
    keep = 1.0 - cmask if overrides else np.ones(mu)
    Kv, Kw = np.diag(keep), np.zeros((mu, nw))
    Kw[:, wq] = np.diag(keep * dmask)
    if overrides:
        Kw[:, wc] = np.diag(cmask)
    # applied actuation u_app = G u_cmd + p, or G x_delay + p
    G, ndl = np.diag(g), (mu if sim.delay else 0)
    Pw = np.zeros((mu, nw))
    Pw[:, wp] = np.eye(mu)
    n = npl + ndl
    A, B, C, D = np.zeros((n, n)), np.zeros((n, nw + mu)), np.zeros((my + mu, n)), None
    Ua_x, Ua_w, Ua_v = np.zeros((mu, n)), Pw.copy(), np.zeros((mu, mu))  # u_app
    if sim.delay:
        Ua_x[:, npl:] = G
        A[npl:, npl:] = 0.0
        B[npl:, :nw], B[npl:, nw:] = Kw, Kv
        C[my:, npl:] = np.eye(mu)
        Dc = np.zeros((mu, nw + mu))
    else:
        Ua_w += G @ Kw
        Ua_v = G @ Kv
        Dc = np.hstack([Kw, Kv])
    A[:npl, :npl] = Ap
    A[:npl] += Bu @ Ua_x
    B[:npl, :nw] += Bu @ Ua_w
    B[:npl, nw:] += Bu @ Ua_v
    if nd:
        B[:npl, wd] += Bp[:, sim.d_idx]
    # raw sensor y = Cy x + Du u_app + Dd d + noise (+ bias)
    Yx, Yw, Yv = Du @ Ua_x, Du @ Ua_w, Du @ Ua_v
    Yx[:, :npl] += Cy
    if nd:
        Yw[:, wd] += Dp[sim.y_idx][:, sim.d_idx]
    if sim.n_idx:
        B[:npl, wn] += Bp[:, sim.n_idx]
        Yw[:, wn] += Dp[sim.y_idx][:, sim.n_idx]
    else:
        Yw[:, wn] += np.eye(my)
    Yw[:, wb] += np.eye(my)
    S = np.diag(smask)
    C[:my] = S @ Yx
    D = np.vstack([np.hstack([S @ Yw, S @ Yv]), Dc])
    if overrides:
        D[:my, wh] += np.eye(my)
    dlabels = [sim.plant.input_labels[i] for i in sim.d_idx]
    sizes = np.diff(ow)[1:]
    inputs = dlabels + [f"{p}{k + 1}" for p, m in zip(_GROUPS, sizes, strict=True)
                        for k in range(m)][: nw - nd] + [f"u{k + 1}" for k in range(mu)]
    outputs = [f"y{k + 1}" for k in range(my)] + [f"ucmd{k + 1}" for k in range(mu)]
    return _ss(A, B, C, D, sim.dt if sim.sampled else None, inputs, outputs)


def _monitor_system(sim, F: control.StateSpace, dt) -> control.StateSpace:
    """The monitor reading the interface plant's signals (``u_i`` -> ``ucmd_i``)."""
    A, B, C, D = (np.asarray(m, float) for m in (F.A, F.B, F.C, F.D))
    names = []
    for lab in F.input_labels:
        kind, k = monitor_input(sim, lab)
        names.append(f"ucmd{k + 1}" if kind == "u" else lab)
    nf = F.nstates
    return _ss(A.reshape(nf, nf), B, C, D.reshape(F.noutputs, F.ninputs), dt, names,
               [f"r{i + 1}" for i in range(F.noutputs)])


def assemble(sim, mode, plant_id: int, g: np.ndarray, smask: np.ndarray, dmask: np.ndarray,
             cmask: np.ndarray, cols: np.ndarray) -> Config:
    """Discrete loop of one configuration, restricted to the input columns ``cols``."""
    plant = sim._plants[plant_id]
    mu, my, nd = sim.mu, sim.my, len(sim.d_idx)
    ow = input_offsets(nd, my, mu)
    overrides = bool(np.max(cols) >= ow[N_BASE_GROUPS])
    dt = sim.dt if sim.sampled else None
    Ak, Bk, Ck, Dk = sim._controller(mode)
    K = _ss(Ak, Bk, Ck, Dk, dt, [f"y{k + 1}" for k in range(my)],
            [f"u{k + 1}" for k in range(mu)])
    F = sim._monitor(mode)
    P = interface_plant(sim, plant, g, smask, dmask, cmask, overrides)
    cl = closed_loop(P, K, None if F is None else _monitor_system(sim, F, dt),
                     command_outputs=False)
    npl, nk = plant[0].shape[0], Ak.shape[0]
    nf = 0 if F is None else F.nstates
    ndl = mu if sim.delay else 0
    # closed_loop orders states [plant, delay, controller, monitor]; the engine's layout
    # is [plant, controller, monitor, delay]; outputs [y, u_cmd, r] -> [r, y, u_cmd]
    perm = np.r_[np.arange(npl), npl + ndl + np.arange(nk + nf), npl + np.arange(ndl)]
    kz = sim.n_faults
    rows = np.r_[my + mu + np.arange(kz), np.arange(my + mu)]
    A = np.asarray(cl.A, float)[np.ix_(perm, perm)]
    B = np.asarray(cl.B, float).reshape(A.shape[0], -1)[perm][:, cols]
    H = np.asarray(cl.C, float).reshape(-1, A.shape[0])[np.ix_(rows, perm)]
    J = np.asarray(cl.D, float).reshape(H.shape[0], -1)[rows][:, cols]
    Phi, Gam = (A, B) if sim.sampled else zoh(A, B, sim.dt)
    ox = np.cumsum([0, npl, nk, nf, ndl])
    phys = np.r_[np.arange(ox[0], ox[2]), np.arange(ox[3], ox[4])]
    rho = (float(np.max(np.abs(np.linalg.eigvals(Phi[np.ix_(phys, phys)]))))
           if phys.size else 0.0)
    return Config(np.ascontiguousarray(Phi), np.ascontiguousarray(Gam),
                  np.ascontiguousarray(H), np.ascontiguousarray(J),
                  (npl, nk, nf, ndl), rho < 1.0, rho)
