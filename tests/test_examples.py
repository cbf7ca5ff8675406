"""The examples of the documentation site (docs/examples/*.py) run as written and draw their
figures."""

from __future__ import annotations

import os
import runpy
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = sorted(f for f in os.listdir(os.path.join(ROOT, "docs", "examples"))
                  if f.endswith(".py"))


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_runs_and_draws(name, tmp_path, monkeypatch, capsys):
    out = tmp_path / "figure.png"
    monkeypatch.setattr(sys, "argv", [name, str(out)])
    runpy.run_path(os.path.join(ROOT, "docs", "examples", name), run_name="__main__")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert capsys.readouterr().out.strip()
