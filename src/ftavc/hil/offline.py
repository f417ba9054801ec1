"""The offline reference of a hardware-in-the-loop run, and the comparison with it.

:func:`offline_run` is the same loop without sockets or clocks: the same
:class:`~ftavc.hil.plant.PlantModel` stepped with the same runtime in one process,
sample after sample. Given the samples the link *held* (the plant applied the previous
command) and the sensor samples the controller *lost* (stepped as NaN through its
guard), it replays a HIL run exactly; with none (the default) it is the ideal loop.
Lock-step sequencing makes a HIL run a deterministic function of those two sets, so:

* no packet held or lost: the controller's mode sequence equals the ideal loop's and the
  plant outputs match it (:func:`compare`, to a stated tolerance);
* otherwise: they equal the replay with the recorded sets (a slow machine produces late
  counts, not different results), and the difference from the ideal loop is the effect
  of the losses.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .controller_end import mode_code, runtime_sizes, safe_step
from .plant import PlantModel

__all__ = ["OfflineRecord", "compare", "mode_sequence", "offline_run"]


@dataclass
class OfflineRecord:
    """The reference loop's per-sample record."""

    y: np.ndarray     # (n, my + nd) sensor payload
    u: np.ndarray     # (n, mu) command applied by the plant
    mode: np.ndarray  # (n,) mode code in force at each step


def offline_run(model: PlantModel, runtime, *, held: Iterable[int] = (),
                lost: Iterable[int] = ()) -> OfflineRecord:
    """Plant + runtime in one loop; ``held``: samples where the plant keeps the previous
    command; ``lost``: samples the runtime steps with a NaN sample (also held)."""
    my, nd, mu = runtime_sizes(runtime)
    n = model.n
    hold = np.zeros(n, dtype=bool)
    gone = np.zeros(n, dtype=bool)
    hold[list(held)] = True
    gone[list(lost)] = True
    hold |= gone
    nan = np.full(my + nd, np.nan)
    model.reset()
    runtime.reset()
    Y = np.zeros((n, model.payload_size))
    U = np.zeros((n, mu))
    M = np.zeros(n, dtype=np.int64)
    u_prev = np.zeros(mu)
    for k in range(n):
        Y[k] = model.output(k)
        M[k] = mode_code(runtime)
        u, _ = safe_step(runtime, nan if gone[k] else Y[k], my, nd)
        if hold[k]:
            u = u_prev
        U[k] = u
        model.advance(k, u.copy())
        u_prev = u
    return OfflineRecord(Y, U, M)


def mode_sequence(mode: np.ndarray) -> list[list[int]]:
    """``[[sample, code], ...]``: the first sample and every change of the mode record
    (samples with code ``-1``, not stepped, are skipped)."""
    m = np.asarray(mode, dtype=np.int64)
    keep = np.flatnonzero(m >= 0)
    out: list[list[int]] = []
    for k in keep:
        if not out or out[-1][1] != m[k]:
            out.append([int(k), int(m[k])])
    return out


def compare(plant_rec, ctrl_rec, ref: OfflineRecord, rtol: float = 1e-9) -> dict:
    """HIL records against an offline record.

    ``modes_equal``: the controller's per-sample mode codes equal the reference's on
    every stepped sample (and the sequences of changes are equal); ``y_max_rel_err``:
    ``max |y_hil - y_ref| / max |y_ref|`` over finite samples (NaN positions must agree);
    ``y_match``: that error ``<= rtol``.
    """
    stepped = ctrl_rec.stepped
    modes_equal = bool(np.array_equal(ctrl_rec.mode[stepped], ref.mode[stepped]))
    seq_hil = mode_sequence(ctrl_rec.mode)
    seq_ref = mode_sequence(np.where(stepped, ref.mode, -1))
    ya, yb = plant_rec.y, ref.y
    nan_ok = bool(np.array_equal(np.isnan(ya), np.isnan(yb)))
    fin = np.isfinite(ya) & np.isfinite(yb)
    scale = float(np.max(np.abs(yb[fin]))) if fin.any() else 0.0
    err = float(np.max(np.abs(ya[fin] - yb[fin]))) if fin.any() else 0.0
    rel = err / scale if scale > 0 else err
    uerr = float(np.max(np.abs(plant_rec.u - ref.u))) if ref.u.size else 0.0
    return {"modes_equal": modes_equal and seq_hil == seq_ref, "mode_sequence": seq_hil,
            "offline_mode_sequence": seq_ref, "y_max_rel_err": rel,
            "u_max_abs_err": uerr, "nan_positions_equal": nan_ok,
            "y_match": bool(nan_ok and rel <= rtol), "rtol": rtol}
