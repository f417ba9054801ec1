"""Typing protocols and the fault-to-residual internal form (issue 14, item 5).

Independent references: a plain state recursion written here simulates the plant with an
additive actuator fault and the generator's monitor reading the commanded inputs and the
sensors; the internal form driven by the fault alone must give the same signal. The
parity target ``Z(s) = 1/(tau s + 1) * s/(s + eps)`` is the closed form of the design.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from ftavc.controllers import ControllerLibrary
from ftavc.controllers.protocols import SupportsControllerLibrary
from ftavc.exceptions import ModelError
from ftavc.fdi import (
    design_beard_jones,
    design_dedicated_bank,
    design_filter_bank,
    design_parity,
    design_parity_space,
)
from ftavc.fdi.protocols import (
    HasInternalForm,
    ResidualGenerator,
    fault_to_residual,
    internal_form,
    with_fault_inputs,
)
from ftavc.models import discretize, preset

DT = 2e-4
TAU, EPS = 0.05, 1.0 / (20 * 0.05)  # parity defaults: tau, washout 20 tau


@pytest.fixture(scope="module")
def plants():
    ct = preset("m1", n_modes=3).statespace()
    return ct, discretize(ct, DT)


@pytest.fixture(scope="module")
def generators(plants):
    ct, dt = plants
    return {
        "beard_jones": design_beard_jones(dt, [0, 1]),
        "parity": design_parity(ct, [0, 1]),
        "parity_dt": design_parity(dt, [0, 1]),
        "parity_space": design_parity_space(dt, [0, 1], window=6, decouple=["u3"]),
        "filter_bank": design_filter_bank(dt, [0, 1]),
        "dedicated_bank": design_dedicated_bank(dt, [0, 1]),
    }


def _run(sys: control.StateSpace, U: np.ndarray) -> np.ndarray:
    """Plain discrete recursion ``x+ = A x + B u``, ``y = C x + D u`` from rest."""
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    x = np.zeros(A.shape[0])
    Y = np.empty((U.shape[0], C.shape[0]))
    for k, u in enumerate(U):
        Y[k] = C @ x + D @ u
        x = A @ x + B @ u
    return Y


def _plant_and_monitor(plant, monitor, fault_on: str, N: int = 1500, seed: int = 0):
    """Monitor output with commanded inputs + an additive step fault on ``fault_on``."""
    rng = np.random.default_rng(seed)
    labels = list(plant.input_labels)
    U = 0.3 * rng.standard_normal((N, len(labels)))  # commanded inputs and disturbance
    f = np.zeros(N)
    f[200:] = 1.0
    U_true = U.copy()
    U_true[:, labels.index(fault_on)] += f
    Y = _run(plant, U_true)
    sig = {**dict(zip(labels, U.T)), **dict(zip(plant.output_labels, Y.T))}
    M = np.column_stack([sig[lab] for lab in monitor.input_labels])
    return _run(monitor, M), f


def test_every_generator_satisfies_the_protocol(generators):
    for name, g in generators.items():
        assert isinstance(g, ResidualGenerator), name
        assert isinstance(g.monitor, control.StateSpace) and g.dt == DT or g.dt is None
        if name != "dedicated_bank":  # its class lives in bj_bank.py: internal_form() helper
            assert isinstance(g, HasInternalForm), name

    class NotAGenerator:  # sabotage: a monitor alone does not make a residual generator
        monitor = generators["parity"].monitor

    assert not isinstance(NotAGenerator(), ResidualGenerator)
    with pytest.raises(ModelError, match="not a residual generator"):
        internal_form(NotAGenerator())


def test_controller_library_satisfies_its_protocol(plants):
    lib = ControllerLibrary(plants[0], monitored=(0, 1), method="h2")
    assert isinstance(lib, SupportsControllerLibrary)
    assert not isinstance({"none": lib[lib.modes[0]]}, SupportsControllerLibrary)  # no modes


@pytest.mark.parametrize("name, fault", [("beard_jones", "u1"), ("beard_jones", "u2"),
                                         ("parity_dt", "u1"), ("parity_space", "u2"),
                                         ("filter_bank", "u1"), ("dedicated_bank", "u2")])
def test_internal_form_equals_plant_plus_monitor_simulation(plants, generators, name, fault):
    g = generators[name]
    plant = plants[1]
    got, f = _plant_and_monitor(plant, g.monitor, fault)
    if name == "dedicated_bank":
        R = internal_form(g, with_fault_inputs(plant, ["u1", "u2"]))
    elif name == "filter_bank" and g.scheme != "single":
        R = g.internal_form(with_fault_inputs(plant, ["u1", "u2"]))
    else:
        R = g.internal_form()
    F = np.column_stack([f if lab in (f"fault_{fault}", f"p{fault[1:]}") else 0 * f
                         for lab in R.input_labels])
    ref = _run(R, F)
    scale = np.abs(got).max()
    assert scale > 0
    np.testing.assert_allclose(ref, got, atol=1e-7 * scale)
    # sabotage: the other fault's column does not reproduce it
    other = "u2" if fault == "u1" else "u1"
    F2 = np.column_stack([f if lab == f"fault_{other}" else 0 * f for lab in R.input_labels])
    assert np.abs(_run(R, F2) - got).max() > 1e-2 * scale


def test_beard_jones_defining_property_on_the_internal_form(plants, generators):
    bj = generators["beard_jones"]
    R = bj.internal_form(output="residual", known=True)
    N = 800
    f = np.ones(N)
    C = np.asarray(bj.design_model.C)
    F = np.asarray(bj.fault_directions)
    nk = len(bj.info["known_inputs"])
    for i, lab in enumerate(bj.all_fault_names):
        U = np.zeros((N, R.ninputs))
        U[:, R.input_labels.index(f"fault_{lab}")] = f
        r = _run(R, U)
        d = C @ F[:, i]
        perp = r - np.outer(r @ d / (d @ d), d)  # residual outside span C F_i
        assert np.abs(perp).max() <= 1e-8 * np.abs(r).max(), lab
    # the known-input block of the internal form is zero (the filter decouples u, d)
    rng = np.random.default_rng(1)
    U = np.zeros((N, R.ninputs))
    U[:, :nk] = rng.standard_normal((N, nk))
    assert np.abs(_run(R, U)).max() < 1e-9 * np.abs(_run(R, np.column_stack(
        [np.zeros((N, nk)), np.ones((N, R.ninputs - nk))]))).max()


def test_parity_internal_form_is_the_target(generators):
    g = generators["parity"]
    R = g.internal_form()
    assert R.input_labels == ["fault_u1", "fault_u2", "decoupled_u3"]
    for w in (0.3, 5.0, 41.0, 163.7, 1000.0):
        s = 1j * w
        H = np.asarray(R(s))
        z = 1 / (TAU * s + 1) * s / (s + EPS)
        # the series realisation is evaluated as one 12-state system: 1e-6 relative
        np.testing.assert_allclose(H[:, :2], z * np.eye(2), atol=1e-6 * abs(z))
        np.testing.assert_allclose(H[:, 2], 0, atol=1e-6 * abs(z))
    with pytest.raises(ModelError, match="needs the plant"):
        g.internal_form(known=True)


def test_fault_to_residual_errors(plants, generators):
    mon = generators["parity_dt"].monitor
    with pytest.raises(ModelError, match="no input"):
        fault_to_residual(mon, plants[1], faults=["fault_u9"])
    with pytest.raises(ModelError, match="share a label"):
        fault_to_residual(mon, plants[1], faults=["u1"])
    with pytest.raises(ModelError, match="not inputs"):
        with_fault_inputs(plants[1], ["u7"])
    with pytest.raises(ModelError, match="model=..."):
        internal_form(generators["dedicated_bank"])
