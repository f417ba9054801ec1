"""Every figure has labelled axes with units, legends that name what is drawn, logarithmic
frequency axes, readable mode names, and legends outside the data.

Checked by matplotlib introspection (scales, labels, legend texts, artist positions) on
figures built from small synthetic inputs, not by comparing pixels.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from ftavc import plotting
from ftavc.studies import figures as sf


def _arrays(n: int = 2000) -> dict:
    t = np.arange(n) * 5e-4
    fa = np.zeros((n, 2), bool)
    fa[t >= 0.3, 0] = True
    fa[(t >= 0.6) & (t < 0.8), 1] = True
    rng = np.random.default_rng(0)
    r = np.abs(rng.normal(size=(n, 2))) * 0.01 + fa * 0.5
    mode = np.zeros(n, int)
    mode[t > 0.31] = 1
    mode[t > 0.62] = 3
    return {"t": t, "fault_active": fa, "fault_names": ["u1", "u2"], "residual": r,
            "threshold": [0.04, 0.05], "mode": mode, "mode_codes": [0, 1, 2, 3],
            "mode_names": ["none", "u1", "u2", "u1+u2"], "y": rng.normal(size=(n, 3))}


def _legend_texts(ax) -> list[str]:
    leg = ax.get_legend()
    assert leg is not None, f"axes {ax.get_ylabel()!r} has no legend"
    return [t.get_text() for t in leg.get_texts()]


def _legend_outside_or_clear(fig, ax) -> None:
    """The legend lies outside the axes (right of it), so it covers no data."""
    fig.canvas.draw()
    lb = ax.get_legend().get_window_extent()
    axb = ax.get_window_extent()
    assert lb.x0 >= axb.x1 - 1, (lb, axb)


def test_mode_label_reads_as_words():
    assert plotting.mode_label("none") == "no fault"
    assert plotting.mode_label("u1") == "u1 failed"
    assert plotting.mode_label("u1+u2") == "u1+u2 failed"
    assert plotting.mode_label("open loop") == "open loop"
    assert plotting.mode_label("added_mass") == "added mass"


def test_freq_grid_dense_at_low_frequency():
    f = plotting.freq_grid(1.0, 1000.0, 2000)
    assert f[0] == pytest.approx(1.0) and f[-1] == pytest.approx(1000.0)
    ratios = f[1:] / f[:-1]
    assert np.ptp(ratios) < 1e-9  # log-spaced
    # 1-5 Hz (where the first mode's flank is) gets hundreds of points, not a handful
    assert np.count_nonzero((f >= 1) & (f <= 5)) > 400
    with pytest.raises(ValueError):
        plotting.freq_grid(0.0, 10.0)


def test_timeseries_figure_labels_units_legends():
    fig = sf.timeseries_fig(_arrays(), "demo [main]")
    ax = fig.axes
    assert ax[0].get_title() == "demo"  # no internal "[main]" tag
    assert "(V)" in ax[1].get_ylabel()
    assert "fault units" in ax[2].get_ylabel()
    assert ax[3].get_xlabel() == "time (s)"
    texts = _legend_texts(ax[2])
    assert any(t.startswith("threshold u1") for t in texts)
    assert any(t.startswith("threshold u2") for t in texts)
    assert "residual u1" in texts and "residual u2" in texts
    assert [t.get_text() for t in ax[3].get_yticklabels()] == [
        "no fault", "u1 failed", "u2 failed", "u1+u2 failed"]
    # fault traces: one row per fault, every bar the same height, centred on its row
    assert [t.get_text() for t in ax[0].get_yticklabels()] == ["u1", "u2"]
    for j, coll in enumerate(ax[0].collections):
        for path in coll.get_paths():
            ys = path.vertices[:, 1]
            assert (ys.min() + ys.max()) / 2 == pytest.approx(j)
            assert ys.max() - ys.min() == pytest.approx(0.6)
    for a in ax:
        if a.get_legend() is not None:
            _legend_outside_or_clear(fig, a)
    assert sf.clean_title("m3 [noisy]") == "m3, run 'noisy'"


def test_frf_modes_figure_log_axis_band_and_modes():
    f = plotting.freq_grid(1.0, 1000.0, 500)
    s = 2j * np.pi * f
    H = {"open loop": 1 / (s ** 2 + 2 * 0.02 * 40 * s + 40 ** 2),
         "none": 0.1 / (s ** 2 + 2 * 0.2 * 40 * s + 40 ** 2),
         "u1": 0.5 / (s ** 2 + 2 * 0.1 * 40 * s + 40 ** 2),
         "u1+u2": 0.9 / (s ** 2 + 2 * 0.05 * 40 * s + 40 ** 2)}
    fig = sf.frf_modes_fig(f, H, "demo: closed loop", band_hz=(0.0, 600.0),
                           natural_hz=[6.5, 26.1, 58.7, 2000.0])
    ax = fig.axes[0]
    assert ax.get_xscale() == "log"
    assert ax.get_xlabel() == "frequency (Hz)" and "dB" in ax.get_ylabel()
    texts = _legend_texts(ax)
    for want in ("open loop", "no fault", "u1 failed", "u1+u2 failed",
                 "disturbance band 0-600 Hz", "natural frequencies"):
        assert want in texts, (want, texts)
    assert "none" not in texts and "u1" not in texts
    labels = [t.get_text().strip() for t in ax.texts]
    assert labels == ["6.5", "26.1", "58.7"]  # only those inside the axis range
    _legend_outside_or_clear(fig, ax)


def test_parametric_figure():
    f = plotting.freq_grid(1.0, 200.0, 300)
    s = 2j * np.pi * f
    curves = {"nominal": (1 / (s ** 2 + 4 * s + 1600), 0.3 / (s ** 2 + 40 * s + 1600)),
              "added_mass": (1 / (s ** 2 + 4 * s + 1400), 0.3 / (s ** 2 + 40 * s + 1400))}
    fig = sf.parametric_frf_fig(f, curves, "Figure 6-2", natural_hz=[6.0, 26.0])
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and "Hz" in ax.get_xlabel()
    texts = _legend_texts(ax)
    assert "added mass, its controller" in texts and "nominal, open loop" in texts


def test_beam_frf_figure_log_axis_and_labelled_modes(tmp_path):
    from ftavc.models import preset

    beam = preset("m1", n_modes=3)
    fig = sf.beam_frf_fig(beam, fmax=200.0)
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_xlabel() == "frequency (Hz)"
    assert "dB" in ax.get_ylabel()
    texts = _legend_texts(ax)
    assert "natural frequencies" in texts and any(t.startswith("d -> ") for t in texts)
    nums = [float(t.get_text()) for t in ax.texts]
    fn = [f for f in beam.natural_frequencies_hz if f <= 200.0]
    np.testing.assert_allclose(nums, fn, rtol=5e-3)  # labels show 3 significant digits
    # the grid resolves the low-frequency flank: many points below the first mode
    x = ax.lines[0].get_xdata()
    assert np.count_nonzero(x < fn[0]) > 300
    files = sf.beam_frf_figure(beam, tmp_path, fmax=200.0)
    assert [p.suffix for p in files] == [".png", ".svg"] and all(p.exists() for p in files)


def test_natural_frequencies_of_ct_and_dt():
    wn, z = 2 * np.pi * np.array([10.0, 45.0]), 0.02
    blocks = [control.tf([w ** 2], [1, 2 * z * w, w ** 2]) for w in wn]
    filt = control.tf([1.0], [1, 2 * 0.7 * 2000.0, 2000.0 ** 2])  # heavily damped: left out
    sys = control.ss(blocks[0] + blocks[1] + filt)
    f = plotting.natural_frequencies_of(sys)
    np.testing.assert_allclose(f, wn / (2 * np.pi), rtol=1e-9)
    fd = plotting.natural_frequencies_of(control.c2d(sys, 1e-4))
    np.testing.assert_allclose(fd, wn / (2 * np.pi), rtol=1e-9)


def test_save_is_byte_reproducible(tmp_path):
    out = []
    for k in range(2):
        f = plotting.freq_grid(1.0, 100.0, 50)
        fig = sf.frf_modes_fig(f, {"none": 1 / (1 + 1j * f)}, "x", natural_hz=[10.0])
        out.append([p.read_bytes() for p in plotting.save(fig, tmp_path / f"f{k}",
                                                            ("png", "svg"))])
    assert out[0] == out[1]

