"""Issue 18 item 2: structures from modal data and from an FE modal export.

The FE converter is checked by exporting our own beam's and plate's mode shapes at the
patch edges to CSV (as an FE package would), converting, and comparing the frequency
response with the models' own modal state space.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from ftavc.exceptions import ModelError
from ftavc.models import (
    FETransducer,
    ModalStructure,
    frequency_response,
    from_fe_export,
    load_modal,
    plate_preset,
    preset,
    save_modal,
)

F = np.array([3.0, 17.0, 61.0, 233.0, 900.0, 1700.0])


def _rel(H, ref):
    return np.max(np.abs(H - ref)) / np.max(np.abs(ref))


def _beam_export(beam, tmp_path, displacement=False, delta=1e-6):
    """One CSV per mode: rotations (or displacements) at both ends of every patch."""
    w, phi = beam.eigen()
    k = beam.wavenumbers
    files = []
    for mode in range(beam.n_modes):
        path = tmp_path / f"mode{mode + 1:03d}.csv"
        with path.open("w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(["patch", "x", "nx", "ds", "w_in", "w_out", "delta"] if displacement
                        else ["patch", "x", "nx", "ds", "dwdn"])
            for p in beam.patches:
                for x, nx in ((p.x1, -1.0), (p.x2, 1.0)):
                    if displacement:
                        xs = np.array([x - nx * delta / 2, x + nx * delta / 2])
                        wv = np.sin(np.outer(xs, k)) @ phi[:, mode]
                        wr.writerow([p.name, x, nx, p.width, repr(float(wv[0])),
                                     repr(float(wv[1])), delta])
                    else:
                        slope = (k * np.cos(k * x)) @ phi[:, mode]
                        wr.writerow([p.name, x, nx, p.width, repr(float(nx * slope))])
        files.append(path)
    return w / (2 * np.pi), files


def _beam_transducers(beam):
    return [FETransducer(p.name, p.role, substrate_thickness=beam.beam.thickness,
                         material=p.material, poisson=None) for p in beam.patches]


@pytest.mark.parametrize("sensing", ["strain_rate", "strain"])
def test_fe_export_of_beam_reproduces_modal_statespace(tmp_path, sensing):
    beam = preset("m1", n_modes=12, sensing=sensing)
    fhz, files = _beam_export(beam, tmp_path)
    ms = from_fe_export(files, fhz, beam.damping_ratios, _beam_transducers(beam),
                        sensing=sensing)
    ref = beam.modal_statespace()
    sys = ms.statespace()
    assert sys.input_labels == ref.input_labels and sys.output_labels == ref.output_labels
    assert _rel(frequency_response(sys, F), frequency_response(ref, F)) < 1e-10


def test_fe_export_from_displacements_and_modal_mass(tmp_path):
    beam = preset("m1", n_modes=8)
    fhz, files = _beam_export(beam, tmp_path, displacement=True)
    ref = frequency_response(beam.modal_statespace(), F)
    ms = from_fe_export(files, fhz, 0.05, _beam_transducers(beam))
    assert _rel(frequency_response(ms.statespace(), F), ref) < 1e-6  # finite difference
    # shapes scaled by 3 (not mass-normalised) with their modal masses 9: same model
    for f in files:
        rows = list(csv.reader(f.open()))
        with f.open("w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(rows[0])
            for r in rows[1:]:
                wr.writerow(r[:4] + [repr(3 * float(r[4])), repr(3 * float(r[5])), r[6]])
    ms3 = from_fe_export(files, fhz, 0.05, _beam_transducers(beam), modal_mass=[9.0] * 8)
    assert _rel(frequency_response(ms3.statespace(), F), ref) < 1e-6


def test_fe_export_of_plate_one_csv_with_mode_column(tmp_path):
    plate = plate_preset("plate4", n_modes=30)
    w, phi = plate.eigen()
    t, wq = np.polynomial.legendre.leggauss(16)
    path = tmp_path / "plate_edges.csv"
    with path.open("w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["mode", "patch", "x", "y", "nx", "ny", "ds", "dwdx", "dwdy"])
        for p in plate.patches:
            xs = (p.x2 - p.x1) / 2 * t + p.center[0]
            ys = (p.y2 - p.y1) / 2 * t + p.center[1]
            pts = []
            for xe, nx in ((p.x1, -1), (p.x2, 1)):
                pts += [(xe, y, nx, 0, ww * p.size[1] / 2) for y, ww in zip(ys, wq)]
            for ye, ny in ((p.y1, -1), (p.y2, 1)):
                pts += [(x, ye, 0, ny, ww * p.size[0] / 2) for x, ww in zip(xs, wq)]
            X = np.array([q[0] for q in pts])
            Y = np.array([q[1] for q in pts])
            gx, gy = plate.mode_slopes(X, Y)
            gx, gy = gx @ phi, gy @ phi
            for mode in range(plate.n_modes):
                for i, (x, y, nx, ny, ds) in enumerate(pts):
                    wr.writerow([mode + 1, p.name, x, y, nx, ny, repr(float(ds)),
                                 repr(float(gx[i, mode])), repr(float(gy[i, mode]))])
    trans = [FETransducer(p.name, p.role, plate.plate.thickness, p.material, p.poisson)
             for p in plate.patches]
    ms = from_fe_export(path, w / (2 * np.pi), plate.damping_ratios, trans)
    ref = plate.modal_statespace()
    assert _rel(frequency_response(ms.statespace(), F), frequency_response(ref, F)) < 1e-10
    # sabotage: a transducer declared as a beam patch (no 1/(1 - nu)) is caught
    bad = [FETransducer(p.name, p.role, plate.plate.thickness, p.material, None)
           for p in plate.patches]
    msb = from_fe_export(path, w / (2 * np.pi), plate.damping_ratios, bad)
    assert _rel(frequency_response(msb.statespace(), F), frequency_response(ref, F)) > 0.1


def _example(n=5):
    rng = np.random.default_rng(3)
    return ModalStructure(frequencies_hz=np.linspace(10, 300, n), damping=0.02,
                          input_matrix=rng.standard_normal((n, 3)),
                          output_matrix=rng.standard_normal((2, n)),
                          input_names=["d", "u1", "u2"])


@pytest.mark.parametrize("suffix", [".npz", ".mat", ".json", ".csv"])
def test_file_round_trip(tmp_path, suffix):
    ms = _example()
    path = save_modal(ms, tmp_path / f"m{suffix}")
    back = load_modal(path)
    assert back.input_names == ("d", "u1", "u2") and back.output_names == ("y1", "y2")
    np.testing.assert_allclose(back.input_matrix, ms.input_matrix, rtol=1e-15)
    np.testing.assert_allclose(back.output_matrix, ms.output_matrix, rtol=1e-15)
    np.testing.assert_allclose(back.damping, 0.02)
    assert back.output == "velocity"


def test_statespace_against_hand_built_modes():
    ms = _example(3)
    sys = ms.statespace()
    f = np.array([5.0, 50.0, 500.0])
    w = 2 * np.pi * ms.frequencies_hz
    s = 2j * np.pi * f
    G = np.array([[ms.output_matrix @ np.diag(sk / (sk**2 + 2 * 0.02 * w * sk + w**2))
                   @ ms.input_matrix] for sk in s])[:, 0]
    np.testing.assert_allclose(frequency_response(sys, f), G, rtol=1e-12)
    disp = ModalStructure(ms.frequencies_hz, 0.02, ms.input_matrix, ms.output_matrix,
                          output="displacement", input_names=ms.input_names)
    np.testing.assert_allclose(frequency_response(disp.statespace(), f) * s[:, None, None], G,
                               rtol=1e-12)


def test_clear_errors(tmp_path):
    with pytest.raises(ModelError, match="input_matrix has shape"):
        ModalStructure([1.0, 2.0], 0.1, np.ones((3, 2)), np.ones((1, 2)))
    with pytest.raises(ModelError, match=r"frequencies_hz\[1\] = -2.0"):
        ModalStructure([1.0, -2.0], 0.1, np.ones((2, 2)), np.ones((1, 2)))
    with pytest.raises(ModelError, match="damping has 3 entries"):
        ModalStructure([1.0, 2.0], [0.1, 0.1, 0.1], np.ones((2, 2)), np.ones((1, 2)))
    with pytest.raises(ModelError, match="'x1' is not a valid label"):
        ModalStructure([1.0], 0.1, np.ones((1, 2)), np.ones((1, 1)), input_names=["d", "x1"])
    with pytest.raises(ModelError, match="does not exist"):
        load_modal(tmp_path / "nothing.npz")
    p = tmp_path / "m.json"
    p.write_text(json.dumps({"frequencies_hz": [1, 2], "damping": 0.01,
                             "input_matrix": [[1, 2], [3, 4]]}))
    with pytest.raises(ModelError, match="missing key 'output_matrix'"):
        load_modal(p)
    p.write_text(json.dumps({"frequencies_hz": [1, 2], "damping": 0.01, "colour": 3,
                             "input_matrix": [[1, 2], [3, 4]], "output_matrix": [[1, 1]]}))
    with pytest.raises(ModelError, match="unknown key"):
        load_modal(p)
    c = tmp_path / "m.csv"
    c.write_text("frequency_hz,damping,in:d,in:u1,out:y1\n10,0.01,1,2,3\n20,zero,1,2,3\n")
    with pytest.raises(ModelError, match="row 3: column 'damping' = 'zero'"):
        load_modal(c)
    c.write_text("frequency_hz,in:d,out:y1\n10,1,3\n")
    with pytest.raises(ModelError, match="missing column 'damping'"):
        load_modal(c)
    with pytest.raises(ModelError, match="unknown format"):
        load_modal(c.rename(tmp_path / "m.txt"))
    e = tmp_path / "edges.csv"
    e.write_text("mode,patch,ds,dwdn\n1,pairX,0.02,0.5\n")
    with pytest.raises(ModelError, match="patch 'pairX' is not a transducer"):
        from_fe_export(e, [10.0], 0.01, [FETransducer("pair1")])
    e.write_text("mode,patch,ds\n1,pair1,0.02\n")
    with pytest.raises(ModelError, match="row 2: no slope data"):
        from_fe_export(e, [10.0], 0.01, [FETransducer("pair1")])
    e.write_text("mode,patch,ds,dwdn\n1,pair1,0.02,0.5\n")
    with pytest.raises(ModelError, match="no edge points of patch 'pair1' for mode 2"):
        from_fe_export(e, [10.0, 20.0], 0.01, [FETransducer("pair1")])
