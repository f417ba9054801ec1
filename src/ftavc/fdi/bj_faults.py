"""Beard-Jones fault parsing: the input/output layout of the plant, the fault
specifications (actuator, sensor, disturbance, explicit vectors) and the design model with
the appended fault states of eq. 3-14..3-16."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from ..exceptions import ModelError
from ..models.signals import input_indices, output_indices
from ._linalg import (
    is_negligible,
)
from .bj_records import _Fault


class _Layout:
    """Where the actuators, disturbances, noise inputs and sensors are in ``sys``."""

    def __init__(self, sys: control.StateSpace, disturbance: str):
        labels = list(sys.input_labels)
        self.input_labels = labels
        act = input_indices(sys, "u")
        dist = input_indices(sys, "d")
        noise = input_indices(sys, "n")
        if not act and not dist:
            act = list(range(sys.ninputs))  # unlabelled model: every input is an actuator
        self.actuators = act
        self.disturbances = dist
        self.noise = noise
        if disturbance not in ("known", "fault", "unknown", "ignore"):
            raise ModelError(
                f"disturbance must be 'known', 'fault' (alias 'unknown') or 'ignore', "
                f"got {disturbance!r}"
            )
        self.disturbance = "fault" if disturbance == "unknown" else disturbance
        known = list(act)
        if self.disturbance == "known":
            known += dist
        self.known = sorted(known)
        self.outputs = list(range(sys.noutputs))
        self.output_labels = list(sys.output_labels)
        ylab = output_indices(sys, "y")
        self.sensor_names = (
            [f"y{i + 1}" for i in range(sys.noutputs)] if len(ylab) != sys.noutputs
            else list(sys.output_labels)
        )


def _fault_items(faults: Any, n: int) -> list[Any]:
    """The fault specifications as a list (a FaultMode gives its failed actuators; an
    ``n x k`` matrix its columns; a single specification a one-item list)."""
    items: list[Any]
    if hasattr(faults, "failed") and not isinstance(faults, (str, np.ndarray)):
        faults = list(faults.failed)  # a FaultMode: its failed actuators
    if isinstance(faults, np.ndarray) and faults.ndim == 2 and faults.dtype.kind in "fc":
        items = [faults[:, j] for j in range(faults.shape[1])]
        if faults.shape[0] != n:
            raise ModelError(
                f"faults: explicit direction matrix must have {n} rows (the model states), "
                f"got {faults.shape}"
            )
    elif isinstance(faults, (int, np.integer, str, Mapping)) or (
        isinstance(faults, np.ndarray) and faults.ndim == 1 and faults.dtype.kind == "f"
    ):
        items = [faults]
    else:
        try:
            items = list(faults)
        except TypeError as exc:
            raise ModelError(
                f"faults must be a list of fault specifications, got {faults!r}"
            ) from exc

    if not items:
        raise ModelError("faults: at least one fault direction is needed")
    return items


def _check_fault_list(out: list[_Fault], lay: _Layout, names: Sequence[str] | None,
                      disturbance: Any) -> None:
    """Finite, nonzero directions; unmonitored disturbance directions appended
    (``disturbance="fault"``); user names applied; no fault listed twice (in place)."""
    for f in out:
        for arr, what in ((f.b, "direction"), (f.d, "output part")):
            if not np.all(np.isfinite(arr)):
                raise ModelError(f"fault {f.name!r}: {what} has a non-finite entry")
        if not np.any(f.b) and not np.any(f.d):
            raise ModelError(f"fault {f.name!r}: the fault direction is zero")
    n_listed = len(out)
    if lay.disturbance == "fault":
        present = {f.name for f in out}
        for j in range(len(lay.disturbances)):
            fd = disturbance(j)
            if fd.name not in present:
                fd.monitored = False
                out.append(fd)
    if names is not None:
        names = list(names)
        # names of the listed faults, or of every direction (appended disturbances too)
        if len(names) not in (n_listed, len(out)):
            raise ModelError(f"names must have {n_listed} entries, got {len(names)}")
        for f, nm in zip(out, names):
            f.name = str(nm)
    seen = [f.name for f in out]
    dup = {s for s in seen if seen.count(s) > 1}
    if dup:
        raise ModelError(f"faults: {sorted(dup)} listed twice")


def _parse_faults(
    sys: control.StateSpace, faults: Any, lay: _Layout, names: Sequence[str] | None
) -> list[_Fault]:
    A = np.asarray(sys.A, float)
    B = np.asarray(sys.B, float)
    D = np.asarray(sys.D, float)
    n, p = A.shape[0], D.shape[0]
    na = len(lay.actuators)
    act_names = [f"u{i + 1}" for i in range(na)]
    out: list[_Fault] = []

    def actuator(i: int) -> _Fault:
        if not (0 <= i < na):
            raise ModelError(
                f"fault index {i} out of range: the model has {na} actuator(s) "
                f"({', '.join(act_names) or 'none'}), indices 0..{na - 1}"
            )
        col = lay.actuators[i]
        return _Fault(act_names[i], "actuator", B[:, col].copy(), D[:, col].copy(), index=i)

    def sensor(j: int) -> _Fault:
        if not (0 <= j < p):
            raise ModelError(f"sensor fault y{j + 1} out of range: the model has {p} outputs")
        e = np.zeros(p)
        e[j] = 1.0
        return _Fault(lay.sensor_names[j], "sensor", np.zeros(n), e, index=j)

    def disturbance(j: int) -> _Fault:
        col = lay.disturbances[j]
        return _Fault(
            lay.input_labels[col], "disturbance", B[:, col].copy(), D[:, col].copy(), index=col
        )

    items = _fault_items(faults, n)

    n_vec = 0
    for it in items:
        if isinstance(it, (bool, np.bool_)):
            raise ModelError(f"faults: {it!r} is not a fault specification")
        if isinstance(it, (int, np.integer)):
            out.append(actuator(int(it)))
        elif isinstance(it, str):
            s = it.strip()
            if s.startswith("u") and s[1:].isdigit() and int(s[1:]) >= 1:
                out.append(actuator(int(s[1:]) - 1))
            elif s.startswith("y") and s[1:].isdigit() and int(s[1:]) >= 1:
                out.append(sensor(int(s[1:]) - 1))
            elif s in [lay.input_labels[c] for c in lay.disturbances]:
                j = [lay.input_labels[c] for c in lay.disturbances].index(s)
                out.append(disturbance(j))
            else:
                raise ModelError(
                    f"faults: {it!r} is not an actuator ('u1'..), sensor ('y1'..) or "
                    f"disturbance label of the model"
                )
        elif isinstance(it, Mapping):
            vec = it.get("direction", it.get("vector"))
            dvec = it.get("output", it.get("feedthrough"))
            b = np.zeros(n) if vec is None else np.asarray(vec, float).ravel()
            dd = np.zeros(p) if dvec is None else np.asarray(dvec, float).ravel()
            if b.size != n or dd.size != p:
                raise ModelError(
                    f"faults: explicit fault needs a direction of length {n} and an output "
                    f"part of length {p}, got {b.size} and {dd.size}"
                )
            n_vec += 1
            out.append(
                _Fault(str(it.get("name", f"v{n_vec}")), "vector", b, dd,
                       monitored=bool(it.get("monitored", True)))
            )
        else:
            b = np.asarray(it, float).ravel()
            if b.size != n:
                raise ModelError(
                    f"faults: explicit fault vector must have {n} entries (the model states), "
                    f"got {b.size}"
                )
            n_vec += 1
            out.append(_Fault(f"v{n_vec}", "vector", b, np.zeros(p)))
    _check_fault_list(out, lay, names, disturbance)
    return out


@dataclass
class _Model:
    A: np.ndarray
    C: np.ndarray
    Bk: np.ndarray  # known inputs
    Dk: np.ndarray
    F: np.ndarray  # BJ directions (n_a x k)
    faults: list[_Fault]
    n_plant: int
    state_labels: list[str]


def _build_model(
    sys: control.StateSpace, faults: list[_Fault], lay: _Layout, alpha: Any, augment: Any,
    discrete: bool,
) -> _Model:
    A = np.asarray(sys.A, float)
    B = np.asarray(sys.B, float)
    C = np.asarray(sys.C, float)
    D = np.asarray(sys.D, float)
    n = A.shape[0]
    if augment not in ("auto", True, False):
        raise ModelError(f"augment must be 'auto', True or False, got {augment!r}")
    to_aug = []
    for f in faults:
        has_d = bool(np.any(f.d))
        if f.kind == "sensor":
            f.augmented = True
        elif augment == "auto":
            scale = np.linalg.norm(C @ f.b) + np.linalg.norm(f.d)
            # D column zero or not: structural zeros are exact (0 or ~eps), a real
            # feed-through is >= 1e-10 of |C b|; in between the guard refuses
            f.augmented = has_d and not is_negligible(
                np.linalg.norm(f.d), scale, 1e-12, f"the feed-through column d of {f.name!r}")
        else:
            f.augmented = bool(augment) and (has_d or augment is True)
        if f.augmented:
            to_aug.append(f)
    # alpha: pole of the appended fault state (rad/s, or z in discrete time)
    default_alpha = 1.0 if discrete else 0.0
    if alpha is None:
        alphas = [default_alpha] * len(to_aug)
    elif np.ndim(alpha) == 0:
        alphas = [float(alpha)] * len(to_aug)
    elif isinstance(alpha, Mapping):
        alphas = [float(alpha.get(f.name, default_alpha)) for f in to_aug]
    else:
        alphas = [float(a) for a in alpha]
        if len(alphas) != len(to_aug):
            raise ModelError(
                f"alpha must have one entry per appended fault ({len(to_aug)}: "
                f"{[f.name for f in to_aug]}), got {len(alphas)}"
            )
    for f, a in zip(to_aug, alphas):
        if not np.isfinite(a):
            raise ModelError(f"alpha for fault {f.name!r} must be finite, got {a}")
        if (discrete and abs(a) > 1.0) or (not discrete and a > 0.0):
            raise ModelError(
                f"alpha for fault {f.name!r} = {a:g} gives an unstable fault model "
                f"({'|a| <= 1' if discrete else 'alpha <= 0'} needed)"
            )
    na = len(to_aug)
    Aa = np.zeros((n + na, n + na))
    Aa[:n, :n] = A
    Ca = np.zeros((C.shape[0], n + na))
    Ca[:, :n] = C
    for j, (f, a) in enumerate(zip(to_aug, alphas)):
        Aa[:n, n + j] = f.b
        Aa[n + j, n + j] = a
        Ca[:, n + j] = f.d
        f.alpha = a
        f.mu_state = n + j
    F = np.zeros((n + na, len(faults)))
    for i, f in enumerate(faults):
        if f.augmented:
            F[f.mu_state, i] = 1.0
        else:
            F[:n, i] = f.b
    Bk = np.vstack([B[:, lay.known], np.zeros((na, len(lay.known)))])
    Dk = D[:, lay.known]
    labels = list(sys.state_labels) + [f"mu_{f.name}" for f in to_aug]
    return _Model(Aa, Ca, Bk, Dk, F, faults, n, labels)
