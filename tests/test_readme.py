"""The README's and docs/*.md's ```python code blocks run as written.

README blocks run one by one, each in a fresh namespace. A docs page reads as one
session: its blocks run in order in one namespace (later blocks continue earlier ones),
in a temporary working directory. A block preceded by ``<!-- not-run -->`` is skipped
(only where running it is impossible, e.g. it needs hardware). ``SETUP`` creates the
files a page's shell commands would have produced (``ftavc study ... --out results/m2``)
before the block that needs them. Pages whose blocks take long are marked slow in ``SLOW``.
"""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = sorted((ROOT / "docs").glob("*.md"))
NOT_RUN = "<!-- not-run -->"
BLOCK = re.compile(r"(<!--\s*not-run\s*-->\s*\n)?```python\n(.*?)```", flags=re.S)

#: Python run before block ``i`` of a page (``(page, i)``; ``i = 0``: before the first): the
#: files the page's shell examples would have written, made the cheapest honest way.
SETUP = {
    ("studies.md", 0): (
        "from pathlib import Path\n"
        "from ftavc.studies import run_study, scenario_text\n"
        "run_study('m2-high-order', 'results/m2', quick=True, progress=False)  "
        "# ftavc study m2-high-order --out results/m2 --quick\n"
        "Path('mine.toml').write_text(scenario_text('m2-high-order'))  "
        "# ftavc study m2-high-order --print > mine.toml\n"),
    ("sysid.md", 2): (  # ftavc identify ... --out ident/ (here: the model of block 0)
        "from pathlib import Path\n"
        "from ftavc.sysid import save_model\n"
        "Path('ident').mkdir(exist_ok=True)\n"
        "save_model(model, 'ident/model')\n"),
}

#: Pages whose blocks take more than ~20 s on a loaded 2-core machine.
SLOW: set[str] = {"studies.md"}  # runs two studies


def blocks(path: Path) -> list[tuple[bool, str]]:
    """``(runnable, code)`` of every ```python block of ``path``."""
    return [(not marker, code) for marker, code in BLOCK.findall(path.read_text())]


def _readme_blocks() -> list[str]:
    return [code for run, code in blocks(README) if run]


@pytest.mark.parametrize("index", range(len(_readme_blocks())))
def test_readme_example_runs(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = _readme_blocks()[index]
    namespace: dict = {}
    exec(compile(code, f"README.md[python block {index}]", "exec"), namespace)
    if "res" in namespace:  # the fault-tolerant loop example
        res = namespace["res"]
        assert res.summary()["false_alarms"] == []
        assert [e["isolated_as"] for e in res.events()] == ["u1", "u1+u2"]
        assert (tmp_path / "ftc.png").exists() and (tmp_path / "out" / "timeseries.npz").exists()


def _doc_params():
    out = []
    for p in DOCS:
        if not any(run for run, _ in blocks(p)):
            continue
        marks = [pytest.mark.slow] if p.name in SLOW else []
        out.append(pytest.param(p, id=p.name, marks=marks))
    return out


@pytest.mark.parametrize("page", _doc_params())
def test_docs_examples_run(page, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict = {"__name__": "__docs__"}
    for i, (run, code) in enumerate(blocks(page)):
        if (page.name, i) in SETUP:
            exec(compile(SETUP[page.name, i], f"{page.name}[setup {i}]", "exec"), namespace)
        if not run:
            continue
        with contextlib.redirect_stdout(io.StringIO()):
            try:
                exec(compile(code, f"{page.name}[python block {i}]", "exec"), namespace)
            except Exception as exc:  # name the page and block in the failure
                raise AssertionError(f"{page.name}, python block {i} fails: "
                                     f"{type(exc).__name__}: {exc}") from exc


def test_block_parser_honours_not_run(tmp_path):
    page = tmp_path / "x.md"
    page.write_text("```python\na = 1\n```\n\n<!-- not-run -->\n```python\nraise SystemExit\n"
                    "```\n")
    assert blocks(page) == [(True, "a = 1\n"), (False, "raise SystemExit\n")]


def test_docs_cite_no_file_outside_the_repository():
    for p in [README, *DOCS]:
        if p.name == "HELPER_BRIEF.md":  # internal working notes, not user documentation
            continue
        text = p.read_text()
        assert "shared/seed" not in text and "/work/" not in text, p.name
