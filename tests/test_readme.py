"""The README's code examples run as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


@pytest.mark.parametrize("index", range(len(_blocks())))
def test_readme_example_runs(index, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = _blocks()[index]
    namespace: dict = {}
    exec(compile(code, f"README.md[python block {index}]", "exec"), namespace)
    if "res" in namespace:  # the fault-tolerant loop example
        res = namespace["res"]
        assert res.summary()["false_alarms"] == []
        assert [e["isolated_as"] for e in res.events()] == ["u1", "u1+u2"]
        assert (tmp_path / "ftc.png").exists() and (tmp_path / "out" / "timeseries.npz").exists()
