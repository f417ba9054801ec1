"""Typing protocols of the residual generators and their fault-to-residual internal form.

Every residual generator of :mod:`ftavc.fdi` (Beard-Jones filter, parity generator,
parity-space generator, filter banks) is used the same way by the simulation, the
supervisor and the studies: a ``monitor`` StateSpace from (known inputs, sensors) to one
signal per monitored fault, the monitored ``fault_names``, the sample time ``dt`` and a
JSON ``summary()``. :class:`ResidualGenerator` states that contract
(``isinstance(gen, ResidualGenerator)`` works: it is ``runtime_checkable``).

The **internal form** (as FaultDetectionTools.jl returns ``R``): the residual generator
driven by the plant, seen from the faults (and the decoupled disturbances) to the
residual, ``R_f = Q [G_f; 0]`` for a generator ``Q`` on ``(u, y)`` and a plant
``y = G_u u + G_f f``; with the known inputs included, ``R_u = Q [I; G_u]`` is zero
for a correct design. A caller checks the defining property on it (Beard-Jones: the
response to fault ``i`` stays in ``span C F_i``; parity: ``R_f = Z`` diagonal, the
decoupled block zero). :func:`fault_to_residual` builds it for any monitor and a plant
model whose inputs are the known inputs plus fault inputs (labels matched by name,
``control.interconnect``); :func:`internal_form` returns it for any generator.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable

import control
import numpy as np

from ..exceptions import ModelError

__all__ = ["HasInternalForm", "ResidualGenerator", "fault_to_residual", "internal_form",
           "with_fault_inputs"]


@runtime_checkable
class ResidualGenerator(Protocol):
    """What every residual generator offers (Beard-Jones filter, parity, banks).

    Attributes
    ----------
    monitor : control.StateSpace
        (known inputs, sensors) -> one signal per monitored fault (``f1..fk``).
    fault_names : list of str
        The monitored faults, in the order of the monitor's outputs.
    """

    monitor: control.StateSpace
    fault_names: list[str]

    @property
    def dt(self) -> float | None:
        """Sample time (s), ``None`` in continuous time."""
        ...

    def summary(self) -> dict[str, Any]:
        """JSON-safe description of the design."""
        ...


@runtime_checkable
class HasInternalForm(Protocol):
    """A residual generator that returns its own fault-to-residual internal form."""

    def internal_form(self, model: control.StateSpace | None = None,
                      known: bool = False) -> control.StateSpace:
        """StateSpace from the faults (and decoupled inputs) to the monitor's outputs."""
        ...


def fault_to_residual(monitor: control.StateSpace, model: control.StateSpace,
                      faults: Sequence[str] | None = None, known: bool = False,
                      outputs: Sequence[str] | None = None) -> control.StateSpace:
    """Internal form: ``monitor`` driven by ``model``, from ``faults`` to the residual.

    Parameters
    ----------
    monitor : StateSpace
        Inputs: known inputs and sensors (labels), as every generator's ``monitor``.
    model : StateSpace
        Plant with inputs ``known inputs + faults`` and the sensors as outputs, labelled
        like the monitor's inputs (a fault input must not share a known input's label).
    faults : sequence of str, optional
        Input labels of ``model`` that are faults (or decoupled disturbances); default
        every input of ``model`` the monitor does not read.
    known : bool
        Also keep the known inputs as inputs (their block ``R_u`` must be zero).
    outputs : sequence of str, optional
        Monitor outputs kept (default all).

    Returns
    -------
    StateSpace
        Inputs ``faults`` (after the known inputs when ``known``), outputs the monitor's;
        states: the model's, then the monitor's (series realisation, not minimal).
    """
    mins, mouts = list(monitor.input_labels), list(model.output_labels)
    known_in = [lab for lab in mins if lab not in mouts]
    if faults is None:
        faults = [lab for lab in model.input_labels if lab not in mins]
    absent = [lab for lab in list(faults) + known_in if lab not in model.input_labels]
    if absent:
        raise ModelError(f"fault_to_residual: the model has no input(s) {absent} "
                         f"(inputs {list(model.input_labels)})")
    clash = [f for f in faults if f in known_in]
    if clash:
        raise ModelError(f"fault_to_residual: fault input(s) {clash} share a label with a "
                         "known input of the monitor")
    missing = [lab for lab in mins if lab not in known_in and lab not in mouts]
    if missing:
        raise ModelError(f"fault_to_residual: the monitor reads {missing}, which the model "
                         "does not output")
    outs = list(outputs) if outputs is not None else list(monitor.output_labels)
    inplist = (known_in if known else []) + list(faults)
    plant = control.ss(model.A, model.B, model.C, model.D, model.dt,
                       inputs=list(model.input_labels), outputs=mouts, name="ir_plant")
    mon = control.ss(monitor.A, monitor.B, monitor.C, monitor.D, monitor.dt,
                     inputs=mins, outputs=list(monitor.output_labels), name="ir_monitor")
    sys = control.interconnect([plant, mon], inplist=inplist, outlist=outs,
                               inputs=inplist, outputs=outs, check_unused=False,
                               name="internal_form")
    return control.ss(sys.A, sys.B, sys.C, sys.D, sys.dt, inputs=inplist, outputs=outs,
                      name="internal_form")


def internal_form(generator: Any, model: control.StateSpace | None = None,
                  known: bool = False) -> control.StateSpace:
    """The fault-to-residual internal form of any residual generator.

    Generators with an ``internal_form`` method (Beard-Jones filter, parity generators,
    :class:`~ftavc.fdi.FilterBank`) answer themselves; for any other
    :class:`ResidualGenerator` (e.g. :class:`~ftavc.fdi.DedicatedFilterBank`) ``model``
    is required: a plant with the known inputs and one input per fault, named like the
    generator's ``fault_names`` prefixed ``fault_`` when that name is a known input.
    """
    if isinstance(generator, HasInternalForm):
        return generator.internal_form(model, known=known)
    if not isinstance(generator, ResidualGenerator):
        raise ModelError(f"{type(generator).__name__} is not a residual generator (needs "
                         "monitor, fault_names, dt, summary)")
    if model is None:
        raise ModelError(f"{type(generator).__name__}: give the plant model with fault inputs "
                         "(model=...) to form the internal form")
    return fault_to_residual(generator.monitor, model, _fault_inputs(generator, model),
                             known=known)


def _fault_inputs(generator: Any, model: control.StateSpace) -> list[str]:
    """Fault input labels of ``model``: ``fault_<name>`` if present, else ``<name>``."""
    labels = list(model.input_labels)
    out = []
    for name in generator.fault_names:
        lab = f"fault_{name}" if f"fault_{name}" in labels else name
        if lab not in labels:
            raise ModelError(f"the model has no input for fault {name!r} (looked for "
                             f"'fault_{name}' and {name!r} among {labels})")
        out.append(lab)
    return out


def with_fault_inputs(plant: control.StateSpace, sources: Sequence[str],
                      prefix: str = "fault_") -> control.StateSpace:
    """``plant`` with one more input per label in ``sources``: an additive fault on it.

    Input ``prefix + lab`` has the same ``B``, ``D`` columns as input ``lab`` (an additive
    actuator fault ``u_lab + f`` in open loop), appended after the plant's own inputs.
    """
    labels = list(plant.input_labels)
    bad = [lab for lab in sources if lab not in labels]
    if bad:
        raise ModelError(f"with_fault_inputs: {bad} are not inputs of the plant ({labels})")
    idx = [labels.index(lab) for lab in sources]
    B, D = np.asarray(plant.B, float), np.asarray(plant.D, float)
    return control.ss(plant.A, np.hstack([B, B[:, idx]]), plant.C, np.hstack([D, D[:, idx]]),
                      plant.dt, inputs=labels + [prefix + lab for lab in sources],
                      outputs=list(plant.output_labels), name=f"{plant.name}_faults")
