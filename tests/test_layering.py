"""The layering of ftavc as a checked contract (issue 14).

Data flows one way::

    exceptions, _validation, _json, modes, plotting  (foundation)
    lti                                       (dt-aware LTI core)
    models                                    (plants)
    controllers | fdi | sysid                 (designs on models; siblings do not import each other)
    supervisor                                (sees residual signals and fault modes only)
    simulation | runtime                      (closed loops over designs and the supervisor)
    evaluation | analysis                     (events, false alarms, campaigns; switching stability)
    studies                                   (scenario files, runner, report)
    cli                                       (command line)

A module may import from its own package and from any *lower* layer.  The test parses
every module of ``src/ftavc`` (no import is executed), so a string import through
``importlib`` would slip past it: those are forbidden outside ``ftavc.cli``'s
sub-command discovery.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "ftavc"

LAYERS: list[set[str]] = [
    {"exceptions", "_validation", "_progress", "_json", "modes", "plotting", "__init__",
     "__version__"},
    {"lti"},
    {"models"},
    {"controllers", "fdi", "sysid"},
    {"supervisor"},
    {"simulation", "runtime"},
    {"evaluation", "analysis", "export", "hil"},
    {"studies"},
    {"cli", "__main__"},
]
RANK = {name: i for i, layer in enumerate(LAYERS) for name in layer}
#: layers whose members may import each other (the foundation's small modules; the CLI's
#: ``python -m ftavc`` entry point)
OPEN_LAYERS = {0, RANK["cli"]}


def _top(rel: Path) -> str:
    parts = rel.with_suffix("").parts
    return parts[0]


def _imports(path: Path, root: Path = SRC) -> list[tuple[int, str]]:
    """(line, top-level ftavc package) of every ftavc import in ``path`` (under ``root``)."""
    rel = path.relative_to(root)
    pkg = list(rel.parent.parts)  # package path of the module, relative to ftavc
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - (node.level - 1)] if node.level > 1 else pkg
                mod = base + (node.module.split(".") if node.module else [])
                names = [mod[0]] if mod else [a.name for a in node.names]
            elif node.module and (node.module == "ftavc" or node.module.startswith("ftavc.")):
                mod = node.module.split(".")[1:]
                names = [mod[0]] if mod else [a.name for a in node.names]
            else:
                continue
            out += [(node.lineno, n) for n in names]
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name.split(".")[1]) for a in node.names
                    if a.name.startswith("ftavc.")]
    return out


def _modules() -> list[Path]:
    return sorted(p for p in SRC.rglob("*.py") if "__pycache__" not in p.parts)


def test_every_package_has_a_layer():
    tops = {_top(p.relative_to(SRC)) for p in _modules()}
    missing = sorted(t for t in tops if t not in RANK)
    assert not missing, f"packages without a layer in the contract: {missing}"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(SRC)))
def test_imports_go_downwards(path: Path):
    top = _top(path.relative_to(SRC))
    bad = [(line, tgt) for line, tgt in _imports(path)
           if tgt != top and tgt in RANK
           and (RANK[tgt] > RANK[top] or (RANK[tgt] == RANK[top] and RANK[top] not in OPEN_LAYERS))]
    assert not bad, (f"{path.relative_to(SRC)} (layer {RANK[top]}) imports upwards or sideways: "
                     + ", ".join(f"line {ln}: ftavc.{t} (layer {RANK[t]})" for ln, t in bad))


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(SRC)))
def test_no_string_imports(path: Path):
    rel = path.relative_to(SRC)
    if rel.parts[0] == "cli" and rel.name == "__init__.py":
        return  # sub-command discovery
    text = path.read_text(encoding="utf-8")
    calls = [n for n in ast.walk(ast.parse(text)) if isinstance(n, ast.Call)
             and ((isinstance(n.func, ast.Attribute) and n.func.attr == "import_module")
                  or (isinstance(n.func, ast.Name) and n.func.id in {"__import__", "need"}))]
    assert not calls, f"{rel}: string imports at lines {[c.lineno for c in calls]}"


def test_contract_can_fail(tmp_path: Path):
    """Sabotage: an upward import in a model module is caught."""
    fake = tmp_path / "models" / "probe.py"
    fake.parent.mkdir()
    fake.write_text("from ..studies import runner\nfrom . import beam\n", encoding="utf-8")
    found = [t for _, t in _imports(fake, root=tmp_path)]
    assert found == ["studies", "models"]
    assert [t for t in found if RANK[t] >= RANK["models"] and t != "models"] == ["studies"]
