"""report.html reads top-down: structure (html.parser), formatting, and a real browser render.

The summary here is synthetic (two runs, a declared deviation that failed, complex
eigenvalues, float noise), so the test is fast and independent of any study's numbers.
The browser test renders the page in headless Chromium and is skipped when
``/usr/bin/chromium`` is absent.
"""

from __future__ import annotations

import copy
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from ftavc.studies.report import fmt_value, render_report, unit_of, verdict_of, write_report

CHROMIUM = Path("/usr/bin/chromium")


def _png(path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(2, 1.5))
    ax.plot([0, 1], [0, 1])
    fig.savefig(path)
    plt.close(fig)
    return path


def _run(delay: float) -> dict:
    return {
        "description": "a run",
        "timeseries": "timeseries.npz",
        "events": [{"fault": "u1", "onset": 0.2, "detection_time": 0.2 + delay,
                    "detection_delay": delay, "isolated_as": "u1",
                    "isolated_correctly": True, "clearance": None}],
        "false_alarm_list": [],
        "metrics": {"max_detection_delay": delay, "false_alarms": 0, "switches": 1,
                    "mode_sequence": ["none", "u1"], "thresholds": [0.0423017, 0.0581584],
                    "y_rms": 0.44444019517790045},
        "design": {"fdi": {"method": "beard_jones",
                           "fixed_eigenvalues": [{"re": -2.5, "im": 30.0},
                                                 {"re": -2.5, "im": -30.0},
                                                 {"re": -1e-13, "im": 0.0}]},
                   "controllers": {"none": {"iterations": 7, "cost": 270.0526084352005}}},
    }


def _summary(verdict: str | None = "DEVIATION", runs: int = 2) -> dict:
    checks = [
        {"metric": "main.max_detection_delay", "op": "<=", "required": 0.1,
         "measured": 0.015400000000000025, "passed": True,
         "why": "detection within 100 ms of the fault", "deviation": ""},
        {"metric": "noisy.false_alarms", "op": "==", "required": 0, "measured": 3,
         "passed": False, "why": "single filter",
         "deviation": "the dissertation's single filter declares nothing on the lab beam"},
        {"metric": "study.frf_order_ok", "op": "==", "required": True, "measured": True,
         "passed": True, "why": "", "deviation": ""},
    ]
    names = ["main", "noisy"][:runs]
    s = {
        "study": "synthetic", "title": "Synthetic study for the report test",
        "description": "Two runs of nothing in particular.", "figures": ["3-5"],
        "kind": "ftc", "seed": 0, "quick": False, "ftavc_version": "0.0",
        "scenario_file": "synthetic.toml", "primary_run": "main",
        "metrics": {"frf_order_ok": True,
                    "attenuation_db": {"none": 23.76268350643736, "u1": 0.38119686830929256},
                    "filter_fixed_eigenvalues": [{"re": -2.357e-13, "im": 0.0}]},
        "runs": {n: _run(0.015400000000000025 if n == "main" else 0.044) for n in names},
        "claim": {"text": "both faults are detected", "passed": verdict == "PASS",
                  "checks": checks, "failed_known_deviations": ["noisy.false_alarms"],
                  "failed_unexpected": []},
        "notes": ["a note without a full stop"],
    }
    if "noisy" in s["runs"]:
        s["runs"]["noisy"]["timeseries"] = "timeseries_noisy.npz"
    if verdict is not None:
        s["claim"]["verdict"] = verdict
    return s


SCENARIO = "[study]\nname = 'synthetic'\n" + "# a long scenario line\n" * 200


@pytest.fixture
def figs(tmp_path):
    return [(_png(tmp_path / "frf_modes.png"), "closed-loop FRF per fault mode"),
            (_png(tmp_path / "timeseries.png"), "time history, run 'main'"),
            (_png(tmp_path / "timeseries_noisy.png"), "time history, run 'noisy'"),
            (_svg(tmp_path / "automaton.svg"), "supervisor automaton")]


def _svg(path: Path) -> Path:
    path.write_text("<svg xmlns='http://www.w3.org/2000/svg' width='40' height='20'>"
                    "<rect width='40' height='20' fill='#888'/></svg>")
    return path


class Outline(HTMLParser):
    """Sections in document order, text inside / outside <details>, classes seen."""

    def __init__(self):
        super().__init__()
        self.events: list[tuple[str, str]] = []  # (kind, label)
        self.depth_details = 0
        self.text_out: list[str] = []
        self.text_in: list[str] = []
        self.classes: list[str] = []
        self.hrefs: list[str] = []
        self._heading: str | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if a.get("class"):
            self.classes.append(a["class"])
        if tag == "a" and a.get("href"):
            self.hrefs.append(a["href"])
        if tag == "details":
            self.depth_details += 1
            self.events.append(("details", a.get("id", "")))
        elif tag in ("h1", "h2"):
            self._heading = ""
        elif tag == "img":
            self.events.append(("img", a.get("alt", "")))
        elif tag == "div" and "banner" in (a.get("class") or ""):
            self.events.append(("banner", a["class"]))
        elif tag == "nav":
            self.events.append(("nav", ""))

    def handle_endtag(self, tag):
        if tag == "details":
            self.depth_details -= 1
        elif tag in ("h1", "h2") and self._heading is not None:
            self.events.append((tag, self._heading.strip()))
            self._heading = None

    def handle_data(self, data):
        if self._heading is not None:
            self._heading += data
        (self.text_in if self.depth_details else self.text_out).append(data)

    def first(self, kind: str, label: str | None = None) -> int:
        for i, (k, lab) in enumerate(self.events):
            if k == kind and (label is None or lab.startswith(label)):
                return i
        raise AssertionError(f"no {kind} {label!r} in {self.events}")


def _outline(text: str) -> Outline:
    p = Outline()
    p.feed(text)
    p.close()
    return p


def test_sections_read_top_down(figs):
    o = _outline(render_report(_summary(), SCENARIO, figs))
    order = [o.first("h1"), o.first("banner"), o.first("nav"), o.first("h2", "Claim checks"),
             o.first("h2", "Figures"), o.first("img"), o.first("h2", "Figures of merit"),
             o.first("details")]
    assert order == sorted(order), o.events
    # the automaton diagram comes first among the figures, then the study figure
    imgs = [lab for k, lab in o.events if k == "img"]
    assert imgs[0].lower().startswith("supervisor automaton")
    assert "data:image/svg+xml;base64," in render_report(_summary(), SCENARIO, figs)
    assert imgs[1].lower().startswith("closed-loop frf")
    # every figure is before the figures of merit; details hold design and scenario
    assert max(i for i, (k, _) in enumerate(o.events) if k == "img") < o.first(
        "h2", "Figures of merit")
    kinds = [lab for k, lab in o.events if k == "details"]
    assert "scenario" in kinds and any(k.startswith("design-") for k in kinds)


def test_no_summary_dump_and_bounded_text(figs):
    text = render_report(_summary(), SCENARIO, figs)
    o = _outline(text)
    visible = "".join(o.text_out)
    assert len(visible) < 8000, len(visible)
    assert len(visible) + len("".join(o.text_in)) < 40000
    assert "summary.json" in o.hrefs  # linked, not copied
    assert '"claim"' not in text and "failed_unexpected" not in text
    assert "a long scenario line" in "".join(o.text_in)
    assert "a long scenario line" not in visible


def test_numbers_units_and_complex(figs):
    text = render_report(_summary(), SCENARIO, figs)
    o = _outline(text)
    visible = "".join(o.text_out) + "".join(o.text_in)
    assert "0.015400000000000025" not in text and "15.4" in visible
    assert "15.4\xa0ms" in visible and "100\xa0ms" in visible  # delays in ms, with units
    assert "fault units" in visible  # thresholds
    assert "dB" in visible
    for raw in (r"'re'", r'"re"', r"\bre: ", r"\bim: ", r"\(-2\.5[+-]30j\)"):
        assert not re.search(raw, visible), raw
    assert "-2.5 \u00b1 30j" in visible  # a conjugate pair printed once as a ± bj
    assert "23.76" in visible and "23.762683" not in visible  # 4 significant digits


def test_sentences_and_deviation_separate(figs):
    o = _outline(render_report(_summary(), SCENARIO, figs))
    visible = "".join(o.text_out)
    assert "Single filter." in visible
    assert "Single filterKnown" not in visible.replace(" ", "")
    assert "Known deviation from the dissertation:" in visible
    assert "A note without a full stop." in visible
    assert "Detection within 100 ms of the fault." in visible


@pytest.mark.parametrize("verdict, passed, cls", [
    ("PASS", True, "pass"), ("DEVIATION", False, "deviation"), ("FAIL", False, "fail"),
    (None, True, "pass"), (None, False, "fail")])
def test_verdict_banner_colours(figs, verdict, passed, cls):
    s = _summary(verdict)
    s["claim"]["passed"] = passed
    assert verdict_of(s["claim"]) == (verdict or ("PASS" if passed else "FAIL"))
    o = _outline(render_report(s, SCENARIO, figs))
    banner = o.events[o.first("banner")][1].split()
    assert banner == ["banner", cls]
    text = render_report(s, SCENARIO, figs)
    colour = {"pass": "#1a7f37", "deviation": "#bf8700", "fail": "#cf222e"}[cls]
    assert f".banner.{cls}{{background:{colour}}}" in text.replace(
        ".badge.pass,", "").replace(".badge.fail,", "").replace(".badge.deviation,", "")
    assert "badge deviation" in text  # the failed declared deviation


def test_toc_only_for_multi_run(figs):
    assert "nav" in [k for k, _ in _outline(render_report(_summary(), SCENARIO, figs)).events]
    one = _summary(runs=1)
    o = _outline(render_report(one, SCENARIO, figs[:2]))
    assert "nav" not in [k for k, _ in o.events]


def test_same_summary_same_bytes(figs, tmp_path):
    s = _summary()
    a = write_report(tmp_path / "a.html", s, SCENARIO, figs).read_bytes()
    b = write_report(tmp_path / "b.html", copy.deepcopy(s), SCENARIO, figs).read_bytes()
    assert a == b


def test_fmt_value_rules():
    assert fmt_value(0.015400000000000025) == "0.0154"
    assert fmt_value(0.044, "s", ms=True) == "44&nbsp;ms"
    assert fmt_value(2.0026456019824194e-13) == "2.003&times;10<sup>-13</sup>"
    assert fmt_value({"re": 1.5, "im": -2.0}) == "1.5 &minus; 2j"
    assert fmt_value(["none", "u1"]) == "none &rarr; u1"
    assert fmt_value(np.float64(3.0).item()) == "3"
    assert unit_of("main.max_detection_delay") == "s"
    assert unit_of("thresholds") == "fault units"
    assert unit_of("nominal_residual_peak_ratio") is None
    rows = fmt_value([{"true_hz": 6.5, "error_pct": 1.25}, {"true_hz": 26.1, "error_pct": 0.5}])
    # the head gives the unit once: "true (Hz)", not "true hz (Hz)"
    assert rows.startswith("<table>") and "true (Hz)" in rows and "error (%)" in rows
    assert " hz" not in rows and " pct" not in rows


@pytest.mark.skipif(not CHROMIUM.exists() or shutil.which("chromium") is None,
                    reason="headless Chromium not installed")
def test_renders_in_headless_chromium(figs, tmp_path):
    page = write_report(tmp_path / "report.html", _summary(), SCENARIO, figs)
    shot = tmp_path / "shot.png"
    common = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
              "--no-first-run", "--disable-background-networking",
              "--disable-component-update", "--disable-sync",
              f"--user-data-dir={tmp_path / 'profile'}", "--window-size=1280,2000"]
    dom = subprocess.run(common + ["--dump-dom", page.as_uri()], capture_output=True,
                         text=True, timeout=120)
    assert dom.returncode == 0, dom.stderr[-2000:]
    assert "Claim: DEVIATION" in dom.stdout and "<details" in dom.stdout
    got = subprocess.run(common + [f"--screenshot={shot}", page.as_uri()],
                         capture_output=True, text=True, timeout=120)
    assert got.returncode == 0, got.stderr[-2000:]
    from PIL import Image

    with Image.open(shot) as im:
        assert im.size == (1280, 2000)
        px = np.asarray(im.convert("RGB"), float)
    # the amber banner is drawn near the top of the page: its colour is on screen
    amber = np.all(np.abs(px[:700] - [0xbf, 0x87, 0x00]) < 12, axis=-1)
    assert amber.sum() > 5000
