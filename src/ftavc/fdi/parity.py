"""Parity-relation residual generators and the observer library (Chapter II, eq. 2-6..2-8).

The plant is written in transfer-function form (Gertler, 1998)

.. math::

    y = M(q)\\,u + S(q)\\,p                                                    (2-6)

    r = W(q)\\,[\\,y - M(q)\\,u\\,]                                            (2-7)

    W(q)\\,S(q) = Z(q)                                                        (2-8)

with ``u`` the known inputs, ``p`` the additive actuator faults, ``S`` the
fault-to-output transfer and ``Z`` a diagonal "slow" first-order response, so that
residual ``r_i`` responds to fault ``p_i`` only, as ``Z_i(q) p_i``.

Realisation
-----------
``W = Z S^{-1}`` is built in state space, never by polynomial algebra. For each column
``s_i`` of the (square) fault transfer with relative degree ``rho_i`` (0 when
``D s_i != 0``, else the first ``k`` with ``C A^(k-1) b_i != 0``), let
``p_i(s) = ((s + a_i) / a_i)^rho_i`` (``Z_i = 1 / p_i`` when the order of ``Z_i`` equals
``rho_i``; a higher order is put in series). Then

.. math::

    s_i(s)\\,p_i(s) = C (sI - A)^{-1} p_i(A)\\, b_i + c_{\\rho_i} C A^{\\rho_i - 1} b_i

so ``S diag(p)`` is the biproper system ``(A, [p_i(A) b_i], C, Dt)`` with the decoupling
matrix ``Dt = [c_rho C A^(rho-1) b_i]``. When ``Dt`` is invertible its inverse is
``(A - Bt Dt^-1 C, Bt Dt^-1, -Dt^-1 C, Dt^-1)``: a proper ``W`` whose poles are exactly
the invariant zeros of ``S`` and the poles ``-a_i`` of ``Z``. Discrete time is the same
algebra in the shift ``z`` with ``Z_i = ((1 - rho_i) / (z - rho_i))``, ``rho_i = e^{-T/tau_i}``.

Hence the "instability factor associated with the inversion" (Chapter IV): a
non-minimum-phase zero of ``S`` becomes an unstable pole of ``W``; such designs raise
:class:`~ftavc.exceptions.DesignError` naming the zeros.

Zeros at ``s = 0`` (strain-rate sensing)
----------------------------------------
With strain-rate (current) sensors ``S(s) = s H(s)``: the triple ``(A, [b_1 b_2], C)``
has an invariant zero at ``s = 0`` (``z = 1``) per fault -- a static actuator load is
invisible to a velocity sensor. ``Z S^{-1}`` then contains one integrator per residual.
It cancels exactly in the noise-free error path but integrates noise and model error
(a random walk): the generator is only *marginally* stable. ``dc_zeros`` decides:

* ``"washout"`` (default): the target is shaped, ``Z'(s) = Z(s) s / (s + eps)``
  (discrete ``(z - 1) / (z - e^{-eps T})``), ``eps = 1 / washout_time_constant``. The
  integrators become leaky, ``W' S = Z'`` holds exactly and the generator is stable.
  A step fault gives the first-order rise of ``Z`` followed by a slow decay (time
  constant ``washout_time_constant``, default 20 ``tau``): detection is on the rise, a
  supervisor must latch (see ``docs/parity.md``).
* ``"marginal"``: keep ``W = Z S^{-1}`` with its integrators; the residual tracks a
  step fault with ``Z`` exactly, ``is_stable`` is False, ``is_marginal`` True and the
  poles are listed in ``marginal_poles`` (like the Beard-Jones fixed eigenvalues).
* ``"error"``: raise :class:`DesignError`.

Closed loop and the observer library
------------------------------------
The dissertation designs "fault observers based on the closed loop system for each of
the fault case scenarios". With ``controller`` (a StateSpace from all sensors to all
actuator commands, :mod:`ftavc.controllers` convention), ``M`` is the closed-loop map
from the known exogenous inputs (the disturbance ``d``) to ``y`` and ``S`` the
closed-loop map from the additive actuator faults to ``y``. Static output feedback
leaves the invariant zeros unchanged (row operations on the Rosenbrock matrix), so the
closed-loop design inherits the zeros at ``s = 0``. :class:`ObserverLibrary` holds one
such generator per :class:`~ftavc.modes.FaultMode`.

Layout: :mod:`.parity_design` (the generator and its design), :mod:`.parity_loop` (closed
loops and simulation), :mod:`.parity_space` (parity space); this module holds the observer
library and re-exports every public name.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import control
import numpy as np

from .._validation import check_statespace
from ..exceptions import DesignError, ModelError
from ..models.signals import input_indices
from ..modes import FaultMode, mode_from_name
from .parity_design import DC_ZERO_POLICIES, ParityGenerator, design_parity
from .parity_loop import closed_loop, fault_loop, simulate_lti
from .parity_space import ParitySpaceGenerator, design_parity_space

__all__ = [
    "ObserverLibrary",
    "ParityGenerator",
    "ParitySpaceGenerator",
    "closed_loop",
    "design_parity",
    "design_parity_space",
    "fault_loop",
    "simulate_lti",
]

_ = DC_ZERO_POLICIES  # re-exported


# --------------------------------------------------------------------------- library
class ObserverLibrary:
    """One parity generator per fault mode, each designed on that mode's closed loop.

    "Fault observers were designed based on the closed loop system for each of the
    fault case scenarios. This set of observers is referred to as the observer library."
    (Chapter II, Fault-Tolerant Control; Figure 2-3). The supervisor selects
    ``library[mode]`` with the same :class:`~ftavc.modes.FaultMode` that selects the
    controller.

    Parameters
    ----------
    plant : StateSpace
        Design model (``d``, ``u1..um`` -> ``y1..yp``).
    controllers : mapping FaultMode -> StateSpace, or a controller library
        Anything with ``items()`` or with ``modes`` and ``__getitem__`` (e.g.
        :class:`ftavc.controllers.ControllerLibrary`). Each controller maps all sensors to
        all actuator commands.
    faults : sequence of int, optional
        Monitored actuators (the same for every mode; default: the union of the failed
        actuators of the modes, or all actuators).
    closed_loop : bool
        ``True`` (default, the dissertation) designs on each mode's closed loop; ``False``
        designs the open-loop generator once and shares it (mode independent).
    **design_kwargs
        Passed to :func:`design_parity` (``time_constant``, ``dc_zeros``, ...).
    """

    def __init__(
        self,
        plant: control.StateSpace,
        controllers: Any,
        faults: Sequence[int] | None = None,
        *,
        closed_loop: bool = True,
        **design_kwargs: Any,
    ) -> None:
        check_statespace(plant, "plant")
        pairs = _controller_items(controllers)
        if not pairs:
            raise ModelError("controllers is empty")
        if faults is None:
            failed = sorted({i for m, _ in pairs for i in m.failed})
            faults = failed or list(range(len(input_indices(plant, "u"))))
        self.plant = plant
        self.faults = tuple(int(f) for f in faults)
        self.closed_loop = bool(closed_loop)
        self._gen: dict[FaultMode, ParityGenerator] = {}
        shared = None
        for m, K in pairs:
            if self.closed_loop:
                try:
                    g = design_parity(plant, self.faults, controller=K, mode=m, **design_kwargs)
                except DesignError as exc:
                    raise DesignError(f"mode {m.name}: {exc}") from exc
            else:
                if shared is None:
                    shared = design_parity(plant, self.faults, **design_kwargs)
                g = shared
            self._gen[m] = g

    @property
    def modes(self) -> list[FaultMode]:
        return list(self._gen)

    @property
    def fault_names(self) -> list[str]:
        return next(iter(self._gen.values())).fault_names

    def __getitem__(self, mode: FaultMode | str | int) -> ParityGenerator:
        m = _as_mode(mode)
        if m not in self._gen:
            raise KeyError(f"no observer for mode {m.name}; library has "
                           f"{[x.name for x in self._gen]}")
        return self._gen[m]

    def __contains__(self, mode: object) -> bool:
        try:
            return _as_mode(mode) in self._gen  # type: ignore[arg-type]
        except (ModelError, TypeError):
            return False

    def __iter__(self):
        return iter(self._gen)

    def __len__(self) -> int:
        return len(self._gen)

    def items(self):
        return self._gen.items()

    def monitor(self, mode: FaultMode | str | int) -> control.StateSpace:
        return self[mode].monitor

    def __repr__(self) -> str:
        kind = "closed-loop" if self.closed_loop else "shared open-loop"
        return (f"ObserverLibrary({kind}, faults={self.fault_names}, "
                f"modes={[m.name for m in self._gen]})")

    def summary(self) -> list[dict[str, Any]]:
        """Per mode: stability, zeros at the boundary, defining-property error."""
        out = []
        for m, g in self._gen.items():
            out.append({
                "mode": m.name, "stable": g.is_stable, "marginal": g.is_marginal,
                "states": g.monitor.nstates, "inputs": list(g.monitor.input_labels),
                "property_error": g.info["property_error"],
                "boundary_zeros": len(g.info["boundary_zeros"]),
            })
        return out


def _as_mode(mode: Any) -> FaultMode:
    if isinstance(mode, FaultMode):
        return mode
    if isinstance(mode, str):
        return mode_from_name(mode)
    if isinstance(mode, int | np.integer):
        from ..modes import mode_from_code

        return mode_from_code(int(mode))
    if isinstance(mode, Iterable):
        return FaultMode(tuple(mode))
    raise ModelError(f"cannot read a fault mode from {mode!r}")


def _controller_items(controllers: Any) -> list[tuple[FaultMode, control.StateSpace]]:
    if isinstance(controllers, Mapping):
        items = list(controllers.items())
    elif hasattr(controllers, "items") and callable(controllers.items):
        items = list(controllers.items())
    elif hasattr(controllers, "modes"):
        modes = controllers.modes() if callable(controllers.modes) else controllers.modes
        items = [(m, controllers[m]) for m in modes]
    else:
        raise ModelError(
            "controllers must be a mapping FaultMode -> StateSpace or a ControllerLibrary"
        )
    out = []
    for m, K in items:
        K = getattr(K, "controller", K)
        K = getattr(K, "statespace", K) if not isinstance(K, control.StateSpace) else K
        if callable(K) and not isinstance(K, control.StateSpace):
            K = K()
        if not isinstance(K, control.StateSpace):
            raise ModelError(f"controller for mode {m} is not a StateSpace ({type(K).__name__})")
        out.append((_as_mode(m), K))
    return out
