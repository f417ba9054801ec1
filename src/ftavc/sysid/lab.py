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
* Excitation (``LabSetup.excitation``), scaled to ``amplitude`` V RMS:

  - ``"noise"`` (default): Gaussian white noise (``numpy.random.default_rng(seed)``)
    filtered by an 8th-order digital Butterworth low-pass at ``band_hz`` (600 Hz); the
    shaping filter is stored in ``meta`` so that the identification can weight its
    model reduction by the excitation spectrum;
  - ``"multisine"``: random-phase multisine, equal amplitudes on every FFT line of a
    ``period_s`` period up to ``band_hz`` (periodic, crest factor ~3.5);
  - ``"chirp"``: logarithmic sweep from ``chirp_f0_hz`` to ``band_hz`` over
    ``period_s``, repeated (one input at a time only: time-shifted copies of one sweep
    make the input spectral matrix rank one, so MIMO H1 could not separate the inputs).

  ``simultaneous=True`` drives every listed input at once with independent signals in
  one experiment (``excited = "all"``), the usual MIMO practice; the default excites
  one input per experiment.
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
    excitation: str = "noise"
    period_s: float = 4.0
    chirp_f0_hz: float = 2.0


EXCITATIONS = ("noise", "multisine", "chirp")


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


def multisine(rng: np.random.Generator, n: int, rate_hz: float, band_hz: float,
              period_s: float, amplitude: float, f_lo: float = 0.0) -> np.ndarray:
    """Random-phase multisine: flat amplitude on the lines ``k / period`` in ``(f_lo, band]``.

    ``n`` samples of the periodic signal (period ``round(period_s * rate_hz)`` samples),
    RMS ``amplitude``.
    """
    P = int(round(period_s * rate_hz))
    f = np.fft.rfftfreq(P, 1 / rate_hz)
    lines = (f > max(f_lo, 0.0)) & (f <= band_hz)
    if not lines.any():
        raise ModelError(f"multisine: no frequency line of a {period_s:g} s period lies in "
                         f"({f_lo:g}, {band_hz:g}] Hz")
    X = np.zeros(f.size, complex)
    X[lines] = np.exp(2j * np.pi * rng.random(int(lines.sum())))
    x = np.fft.irfft(X, P)
    x = np.tile(x, -(-n // P))[:n]
    return amplitude * x / np.sqrt(np.mean(x**2))


def chirp(n: int, rate_hz: float, f0: float, f1: float, period_s: float,
          amplitude: float) -> np.ndarray:
    """Logarithmic sweep ``f0 -> f1`` over ``period_s``, repeated; RMS ``amplitude``."""
    if not 0 < f0 < f1:
        raise ModelError(f"chirp: need 0 < f0 < f1, got f0={f0}, f1={f1}")
    P = int(round(period_s * rate_hz))
    t = np.arange(P) / rate_hz
    x = sig.chirp(t, f0, period_s, f1, method="logarithmic", phi=-90)
    x = np.tile(x, -(-n // P))[:n]
    return amplitude * x / np.sqrt(np.mean(x**2))


def _excitation(rng, kind: str, n: int, n_settle: int, sos, fs: float, setup: LabSetup,
                index: int = 0) -> np.ndarray:
    """One input's excitation over ``n_settle + n`` samples (``kind`` of :class:`LabSetup`)."""
    if kind == "noise":
        return _bandlimited(rng, n, sos, setup.amplitude, n_settle)
    if kind == "multisine":
        return multisine(rng, n + n_settle, fs, setup.band_hz, setup.period_s,
                         setup.amplitude)
    return chirp(n + n_settle, fs, setup.chirp_f0_hz, setup.band_hz, setup.period_s,
                 setup.amplitude)


def _check_setup(setup: LabSetup, duration: float, lvl: float, fs: float,
                 simultaneous: bool) -> None:
    if not np.isfinite(fs) or fs <= 0:
        raise ModelError(f"rate_hz must be a positive number, got {fs}")
    if not np.isfinite(duration) or duration <= 0:
        raise ModelError(f"duration must be positive, got {duration}")
    if not np.isfinite(lvl) or lvl < 0:
        raise ModelError(f"noise must be non-negative, got {lvl}")
    if setup.noise_stage not in ("sensor", "adc"):
        raise ModelError(f"noise_stage must be 'sensor' or 'adc', got {setup.noise_stage!r}")
    if setup.excitation not in EXCITATIONS:
        raise ModelError(f"excitation must be one of {EXCITATIONS}, got {setup.excitation!r}")
    if setup.excitation == "chirp" and simultaneous:
        raise ModelError("chirp excitation is one input at a time: time-shifted copies of "
                         "one sweep make the input spectral matrix rank one (use "
                         "'multisine' or 'noise' for simultaneous excitation)")
    if setup.excitation != "noise" and not 0 < setup.period_s <= duration:
        raise ModelError(f"period_s must lie in (0, duration = {duration:g}] s, got "
                         f"{setup.period_s}")


def run_experiment(seed: int = 0, duration: float = 60.0, rate_hz: float | None = None,
                   noise: float | None = None, inputs: Sequence[str] | None = None,
                   setup: LabSetup | None = None, progress: bool = False,
                   simultaneous: bool = False) -> Dataset:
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
    simultaneous : bool
        Excite every input of ``inputs`` at once (independent signals) in one
        experiment labelled ``excited = "all"``.

    Returns
    -------
    Dataset
        One experiment per excited input (the others held at 0 V), outputs in V; or
        one experiment with every input excited (``simultaneous``).
    """
    setup = setup or LabSetup()
    fs = float(rate_hz if rate_hz is not None else setup.rate_hz)
    lvl = float(setup.noise if noise is None else noise)
    _check_setup(setup, duration, lvl, fs, simultaneous)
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
    groups = [excite] if simultaneous else [[name] for name in excite]
    it = groups
    if progress:
        from tqdm import tqdm
        it = tqdm(groups, desc="virtual lab", unit="exp")
    for group in it:
        u = np.zeros((n + n_settle, len(labels_in)))
        for name in group:
            u[:, labels_in.index(name)] = _excitation(rng, setup.excitation, n, n_settle, sos,
                                                      fs, setup)
        name = "all" if simultaneous else group[0]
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
        "excitation": _describe(setup, simultaneous),
        "excitation_kind": setup.excitation,
        "excitation_filter_order": int(setup.band_order) if setup.excitation == "noise"
        else 16,
        "noise": f"{100 * lvl:g}% of each sensor's RMS, {setup.noise_stage} stage",
        "noise_fraction": lvl,
        "simulation": "exact ZOH discretisation at the sample rate (DAC hold), 84 states",
        "natural_frequencies_hz": [
            float(f) for f in preset(setup.preset, n_modes=setup.n_modes).natural_frequencies_hz],
    }
    return Dataset(tuple(exps), fs, tuple(labels_in), tuple(labels_out),
                   (0.0, float(setup.band_hz)), {}, meta)


def _describe(setup: LabSetup, simultaneous: bool) -> str:
    how = "all inputs at once" if simultaneous else "one input at a time"
    if setup.excitation == "noise":
        kind = (f"Gaussian white noise, {setup.band_order}th-order digital Butterworth "
                f"low-pass at {setup.band_hz:g} Hz")
    elif setup.excitation == "multisine":
        kind = (f"random-phase multisine, flat to {setup.band_hz:g} Hz, period "
                f"{setup.period_s:g} s")
    else:
        kind = (f"logarithmic chirp {setup.chirp_f0_hz:g}-{setup.band_hz:g} Hz, period "
                f"{setup.period_s:g} s")
    return f"{kind}, {setup.amplitude:g} V RMS, {how}"
