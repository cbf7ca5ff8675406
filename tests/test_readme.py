"""The README's front page runs as written: its Python examples in order, and every ``hgrain``
command of its shell blocks (``hgrain demo`` is tests/test_demo.py's, on a smaller ensemble; the
two install commands are what CI itself runs).  Its links, and those of the pages in docs/,
point at files that exist."""

from __future__ import annotations

import json
import os
import re
import shlex

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
README = os.path.join(ROOT, "README.md")


def _blocks(lang):
    with open(README, encoding="utf-8") as fh:
        text = fh.read()
    return re.findall(rf"```{lang}\n(.*?)```", text, flags=re.S)


def test_readme_is_a_front_page():
    with open(README, encoding="utf-8") as fh:
        assert len(fh.read().splitlines()) <= 250


def test_python_examples_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = "\n".join(_blocks("python"))
    assert "packing.jam" in code and "entropy.check_htheorem" in code
    namespace = {}
    exec(compile(code, "README.md", "exec"), namespace)  # noqa: S102 (the README's own code)
    assert namespace["p"].converged and namespace["q"].n == namespace["p"].n
    assert namespace["ly"].max_rel_dev < 1e-12
    assert (tmp_path / "p.npz").exists()


def _commands():
    cmds = []
    for block in _blocks("bash"):
        for line in block.splitlines():
            line = line.split("#")[0].strip()
            if line.startswith("hgrain ") and not line.startswith("hgrain demo"):
                cmds.append(shlex.split(line)[1:])
    return cmds


def test_shell_commands_run(tmp_path, monkeypatch, capsys):
    from hgrain.cli import main

    monkeypatch.chdir(tmp_path)
    cmds = _commands()
    assert [c[0] for c in cmds] == ["pack", "forces", "ensemble", "stats", "htheorem"]
    for args in cmds:
        rc = main(args)
        out = capsys.readouterr().out
        assert rc == 0, (args, out)
        if "--json" in args:
            json.loads(out)


@pytest.mark.parametrize("page", ["README.md", "docs/README.md", "docs/guide.md",
                                  "docs/results.md", "docs/physics.md", "docs/examples.md"])
def test_links_point_at_files(page):
    path = os.path.join(ROOT, page)
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    missing = []
    for target in re.findall(r"\]\(([^)#\s]+)\)", text):
        if "://" in target:
            continue
        if not os.path.exists(os.path.normpath(os.path.join(os.path.dirname(path), target))):
            missing.append(target)
    assert not missing, missing
