"""Assembly of one loop configuration: plant + controller + monitor -> discrete LTI.

For a fault mode (controller, monitor), a plant, actuator gains ``g``, a sensor mask and
the guard's overrides, :func:`assemble` builds ``x+ = Phi x + Gamma w, z = H x + J w``
with ``x = [x_plant, x_controller, x_monitor, (x_delay)]`` and the exogenous inputs
``w = [d, noise, p, bias, dither, hold, clip]``:

* ``hold`` (one per sensor) enters the measured sensor signal *after* the mask: a
  replaced sensor sample (mask 0) takes the value of this input (the guard's last good
  value, ``Guard(policy="hold")``), 0 when it is not used;
* ``clip`` (one per actuator) replaces the command of an actuator whose command mask is
  set (the guard's actuator limit): ``u_cmd = clip`` instead of ``C_k x_k + D_k y + q``.

The algebraic signals ``s = [y_meas, u_cmd, u_app]`` are solved from
``(I - M_s) s = N_x x + N_w w`` (checked for an ill-posed loop); a continuous loop is
then discretised exactly (ZOH, :func:`ftavc.lti.zoh`).
"""

from __future__ import annotations

import numpy as np

from ..exceptions import ModelError
from ..lti import zoh
from .lifting import Config

__all__ = ["N_BASE_GROUPS", "assemble", "input_offsets", "monitor_input"]

N_BASE_GROUPS = 5  # d, noise, p, bias, dither; then hold, clip (only when used)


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


def _algebraic(sim, plant, ctrl, g, smask, dmask, cmask, ox, ow, nwf):
    """``s = Sx x + Sw w`` for the algebraic signals ``s = [y_meas, u_cmd, u_app]``."""
    _, Bp, Cp, Dp = plant
    _, _, Ck, Dk = ctrl
    mu, my, nd = sim.mu, sim.my, len(sim.d_idx)
    os_ = np.cumsum([0, my, mu, mu])
    ns, nx = int(os_[-1]), int(ox[-1])
    Ms = np.zeros((ns, ns))
    Nx = np.zeros((ns, nx))
    Nw = np.zeros((ns, nwf))
    S = np.diag(smask)
    Dpu = Dp[sim.y_idx][:, sim.u_idx]
    ym, uc, ua = (slice(os_[i], os_[i + 1]) for i in range(3))
    xp, xk, xd = slice(ox[0], ox[1]), slice(ox[1], ox[2]), slice(ox[3], ox[4])
    wd, wn, wp, wb, wq = (slice(ow[i], ow[i + 1]) for i in range(5))
    Ms[ym, ua] = S @ Dpu
    Nx[ym, xp] = S @ Cp[sim.y_idx]
    if nd:
        Nw[ym, wd] = S @ Dp[sim.y_idx][:, sim.d_idx]
    Nw[ym, wn] = S @ (Dp[sim.y_idx][:, sim.n_idx] if sim.n_idx else np.eye(my))
    Nw[ym, wb] = S
    Ms[uc, ym] = Dk
    Nx[uc, xk] = Ck
    Nw[uc, wq] = np.diag(dmask)
    if nwf > ow[N_BASE_GROUPS]:  # guard overrides in use
        Nw[ym, ow[5]:ow[6]] = np.eye(my)
        if np.any(cmask):
            keep = np.diag(1.0 - cmask)
            Ms[uc] = keep @ Ms[uc]
            Nx[uc] = keep @ Nx[uc]
            Nw[uc] = keep @ Nw[uc]
            Nw[uc, ow[6]:ow[7]] = np.diag(cmask)
    G = np.diag(g)
    if sim.delay:
        Nx[ua, xd] = G
    else:
        Ms[ua, uc] = G
    Nw[ua, wp] = np.eye(mu)
    IM = np.eye(ns) - Ms
    if np.linalg.cond(IM) > 1e12:
        raise ModelError("the loop has an ill-posed algebraic loop (I - D_plant D_ctrl singular)")
    return np.linalg.solve(IM, Nx), np.linalg.solve(IM, Nw), os_


def _wire_monitor(sim, F, Ax, As, Aw, Zx, Zs, Zw, ox, ow, os_) -> None:
    """Monitor dynamics and raw residual, its inputs wired by label."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (F.A, F.B, F.C, F.D))
    nf, kz = F.nstates, F.noutputs
    A, B = A.reshape(nf, nf), B.reshape(nf, F.ninputs)
    C, D = C.reshape(kz, nf), D.reshape(kz, F.ninputs)
    xf = slice(ox[2], ox[3])
    Ax[xf, xf] = A
    for j, lab in enumerate(F.input_labels):
        tgt = monitor_input(sim, lab)
        if tgt[0] == "w":
            Aw[xf, ow[0] + tgt[1]] += B[:, j]
            Zw[:kz, ow[0] + tgt[1]] += D[:, j]
        elif tgt[0] == "u" and sim.delay:  # the command at the DAC
            Ax[xf, ox[3] + tgt[1]] += B[:, j]
            Zx[:kz, ox[3] + tgt[1]] += D[:, j]
        else:
            col = (os_[0] if tgt[0] == "y" else os_[1]) + tgt[1]
            As[xf, col] += B[:, j]
            Zs[:kz, col] += D[:, j]
    Zx[:kz, xf] = C


def assemble(sim, mode, plant_id: int, g: np.ndarray, smask: np.ndarray, dmask: np.ndarray,
             cmask: np.ndarray, cols: np.ndarray) -> Config:
    """Discrete loop of one configuration, restricted to the input columns ``cols``."""
    plant = sim._plants[plant_id]
    Ap, Bp = plant[0], plant[1]
    ctrl = sim._controller(mode)
    Ak, Bk = ctrl[0], ctrl[1]
    F = sim._monitor(mode)
    mu, my, nd = sim.mu, sim.my, len(sim.d_idx)
    npl, nk = Ap.shape[0], Ak.shape[0]
    nf = 0 if F is None else F.nstates
    ndl = mu if sim.delay else 0
    ox = np.cumsum([0, npl, nk, nf, ndl])
    nx = int(ox[-1])
    kz = sim.n_faults
    ow = input_offsets(nd, my, mu)
    nwf = int(ow[-1] if np.max(cols) >= ow[N_BASE_GROUPS] else ow[N_BASE_GROUPS])
    Sx, Sw, os_ = _algebraic(sim, plant, ctrl, g, smask, dmask, cmask, ox, ow, nwf)
    ns = int(os_[-1])
    ym, uc, ua = (slice(os_[i], os_[i + 1]) for i in range(3))
    xp, xk, xd = slice(ox[0], ox[1]), slice(ox[1], ox[2]), slice(ox[3], ox[4])
    # dynamics x' = Ax x + As s + Aw w
    Ax = np.zeros((nx, nx))
    As = np.zeros((nx, ns))
    Aw = np.zeros((nx, nwf))
    Ax[xp, xp] = Ap
    As[xp, ua] = Bp[:, sim.u_idx]
    if nd:
        Aw[xp, ow[0]:ow[1]] = Bp[:, sim.d_idx]
    if sim.n_idx:
        Aw[xp, ow[1]:ow[2]] = Bp[:, sim.n_idx]
    Ax[xk, xk] = Ak
    As[xk, ym] = Bk
    # outputs z = [r, ym, uc, ua]
    nz = kz + ns
    Zx = np.zeros((nz, nx))
    Zs = np.zeros((nz, ns))
    Zw = np.zeros((nz, nwf))
    Zs[kz:, :] = np.eye(ns)
    if F is not None:
        _wire_monitor(sim, F, Ax, As, Aw, Zx, Zs, Zw, ox, ow, os_)
    if sim.delay:
        As[xd, uc] = np.eye(mu)
        Zs[kz + my:kz + my + mu, :] = 0.0  # record the command at the DAC
        Zx[kz + my:kz + my + mu, xd] = np.eye(mu)
    A = Ax + As @ Sx
    B = Aw + As @ Sw
    H = Zx + Zs @ Sx
    J = Zw + Zs @ Sw
    B, J = B[:, cols], J[:, cols]
    # u_app is not an engine output: it is g * u_cmd + p, filled in after the run
    H, J = H[:kz + my + mu], J[:kz + my + mu]
    Phi, Gam = (A, B) if sim.sampled else zoh(A, B, sim.dt)
    phys = np.r_[np.arange(ox[0], ox[2]), np.arange(ox[3], ox[4])]
    rho = (float(np.max(np.abs(np.linalg.eigvals(Phi[np.ix_(phys, phys)]))))
           if phys.size else 0.0)
    return Config(np.ascontiguousarray(Phi), np.ascontiguousarray(Gam),
                  np.ascontiguousarray(H), np.ascontiguousarray(J),
                  (npl, nk, nf, ndl), rho < 1.0, rho)
