"""Virtual laboratory: the six-pair beam's identification tests, simulated exactly.

The set-up follows Ch. III "Experimental Model" and Ch. IV/V "System Identification":
band-limited (0-600 Hz) white noise applied to each input in turn (the disturbance
patch ``d`` and the six actuators ``u1..u6``), all six PZT sensors recorded through
4-pole Butterworth anti-aliasing filters at 600 Hz.

How it is simulated (exactly)
-----------------------------
* Plant: ``preset("sysid6", n_modes=30)`` (Rayleigh-Ritz beam, many more modes than
  the identified model), strain-rate sensors (1e6 V/A), in modal coordinates, followed
  by the anti-aliasing filters (:func:`ftavc.models.add_antialiasing`): 84 states.
* Sampling: the signal generator and the data acquisition run at the sample rate
  ``rate_hz`` (default 2500 Hz), the DAC holds each input sample (zero-order hold), so
  the continuous plant **discretised exactly by ZOH at the sample rate** is the exact
  map from the recorded input samples to the recorded output samples (no oversampling
  is needed and none is approximated). Modes above Nyquist alias exactly as they would
  in the laboratory, attenuated by the anti-aliasing filters.
* Excitation: Gaussian white noise (``numpy.random.default_rng(seed)``) filtered by an
  8th-order digital Butterworth low-pass at ``band_hz`` (600 Hz), scaled to
  ``amplitude`` V RMS; the shaping filter is stored in ``meta`` so that the
  identification can weight its model reduction by the excitation spectrum.
* Sensor noise: white noise entering **before** the anti-aliasing filter (amplifier
  noise; held at the sample rate and filtered exactly with the sensor), scaled per
  experiment and per sensor to ``noise`` (default 1 %) of that sensor's noise-free RMS.
  ``noise_stage="adc"`` adds it after the filter (white up to Nyquist) instead.
* Each experiment starts from rest; the first ``settle_s`` seconds of response to the
  same excitation are simulated and discarded so that records start in steady state.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import control
import numpy as np
import scipy.signal as sig

from ..exceptions import ModelError
from ..models import add_antialiasing, butterworth, discretize, preset
from .dataset import Dataset, Experiment
from .simulate import simulate

__all__ = ["LabSetup", "excitation_filter", "run_experiment", "true_plant"]


@dataclass(frozen=True)
class LabSetup:
    """Parameters of the virtual laboratory (defaults: the dissertation's set-up)."""

    preset: str = "sysid6"
    n_modes: int = 30
    aa_cutoff_hz: float = 600.0
    aa_order: int = 4
    band_hz: float = 600.0
    band_order: int = 8
    rate_hz: float = 2500.0
    amplitude: float = 1.0
    noise: float = 0.01
    noise_stage: str = "sensor"
    settle_s: float = 2.0


def true_plant(setup: LabSetup = LabSetup(), antialiasing: bool = True) -> control.StateSpace:
    """Continuous true plant of the laboratory (modal coordinates, with the AA filters)."""
    beam = preset(setup.preset, n_modes=setup.n_modes)
    sys = beam.modal_statespace()
    if antialiasing:
        sys = add_antialiasing(sys, setup.aa_cutoff_hz, setup.aa_order)
    return sys


def excitation_filter(band_hz: float, rate_hz: float, order: int = 8) -> np.ndarray:
    """Second-order sections of the digital Butterworth low-pass shaping the excitation."""
    if not 0 < band_hz < rate_hz / 2:
        raise ModelError(f"band_hz ({band_hz}) must lie between 0 and Nyquist ({rate_hz / 2})")
    return sig.butter(order, band_hz, btype="low", fs=rate_hz, output="sos")


def _bandlimited(rng: np.random.Generator, n: int, sos: np.ndarray, amplitude: float,
                 n_settle: int) -> np.ndarray:
    w = rng.standard_normal(n + n_settle)
    x = sig.sosfilt(sos, w)
    return amplitude * x / np.sqrt(np.mean(x[n_settle:] ** 2))


def run_experiment(seed: int = 0, duration: float = 60.0, rate_hz: float | None = None,
                   noise: float | None = None, inputs: Sequence[str] | None = None,
                   setup: LabSetup | None = None, progress: bool = False) -> Dataset:
    """Run the identification tests on the virtual beam and return the dataset.

    Parameters
    ----------
    seed : int
        Seed of every random signal (same seed -> bit-identical dataset).
    duration : float
        Record length of each experiment, s (60 s: 150 000 samples at 2.5 kHz).
    rate_hz : float, optional
        Sample rate (default ``setup.rate_hz`` = 2500 Hz).
    noise : float, optional
        Sensor-noise RMS as a fraction of each sensor's RMS (default 0.01).
    inputs : sequence of str, optional
        Inputs excited, one experiment each (default all: ``d, u1..u6``).
    setup : LabSetup
    progress : bool
        Show a tqdm progress bar over experiments.

    Returns
    -------
    Dataset
        One experiment per excited input (the others held at 0 V), outputs in V.
    """
    setup = setup or LabSetup()
    fs = float(rate_hz if rate_hz is not None else setup.rate_hz)
    lvl = float(setup.noise if noise is None else noise)
    if not np.isfinite(duration) or duration <= 0:
        raise ModelError(f"duration must be positive, got {duration}")
    if lvl < 0:
        raise ModelError(f"noise must be non-negative, got {lvl}")
    if setup.noise_stage not in ("sensor", "adc"):
        raise ModelError(f"noise_stage must be 'sensor' or 'adc', got {setup.noise_stage!r}")
    plant = true_plant(setup, antialiasing=False)
    labels_in = list(plant.input_labels)
    labels_out = list(plant.output_labels)
    excite = labels_in if inputs is None else list(inputs)
    bad = [e for e in excite if e not in labels_in]
    if bad:
        raise ModelError(f"unknown input(s) {bad}; the laboratory has {labels_in}")
    sysd = discretize(add_antialiasing(plant, setup.aa_cutoff_hz, setup.aa_order), 1 / fs)
    # noise path: identity into each sensor, through that sensor's AA filter
    ny = len(labels_out)
    Af, Bf, Cf, Df = butterworth(setup.aa_order, setup.aa_cutoff_hz)
    eye = np.eye(ny)
    noise_d = discretize(control.ss(np.kron(eye, Af), np.kron(eye, Bf), np.kron(eye, Cf),
                                    np.kron(eye, Df)), 1 / fs)
    sos = excitation_filter(setup.band_hz, fs, setup.band_order)
    n = int(round(duration * fs))
    n_settle = int(round(setup.settle_s * fs))
    rng = np.random.default_rng(seed)
    exps = []
    it = excite
    if progress:
        from tqdm import tqdm
        it = tqdm(excite, desc="virtual lab", unit="exp")
    for name in it:
        j = labels_in.index(name)
        u = np.zeros((n + n_settle, len(labels_in)))
        u[:, j] = _bandlimited(rng, n, sos, setup.amplitude, n_settle)
        y = simulate(sysd, u)[n_settle:]
        u = u[n_settle:]
        rms = np.sqrt(np.mean(y**2, axis=0))
        # the noise is always drawn, so that the excitation of later experiments does not
        # depend on the noise level (same seed -> same inputs for any ``noise``)
        w = rng.standard_normal((n + n_settle, ny))
        if lvl > 0:
            v = simulate(noise_d, w)[n_settle:] if setup.noise_stage == "sensor" else w[n_settle:]
            v = v / np.sqrt(np.mean(v**2, axis=0))
            y = y + lvl * rms * v
        exps.append(Experiment(u, y, name))
    meta = {
        "source": "ftavc virtual laboratory",
        "seed": int(seed),
        "preset": setup.preset,
        "n_modes": int(setup.n_modes),
        "antialiasing": f"{setup.aa_order}-pole Butterworth at {setup.aa_cutoff_hz:g} Hz",
        "excitation": f"Gaussian white noise, {setup.band_order}th-order digital Butterworth "
                      f"low-pass at {setup.band_hz:g} Hz, {setup.amplitude:g} V RMS",
        "excitation_filter_order": int(setup.band_order),
        "noise": f"{100 * lvl:g}% of each sensor's RMS, {setup.noise_stage} stage",
        "noise_fraction": lvl,
        "simulation": "exact ZOH discretisation at the sample rate (DAC hold), 84 states",
        "natural_frequencies_hz": [
            float(f) for f in preset(setup.preset, n_modes=setup.n_modes).natural_frequencies_hz],
    }
    return Dataset(tuple(exps), fs, tuple(labels_in), tuple(labels_out),
                   (0.0, float(setup.band_hz)), {}, meta)
