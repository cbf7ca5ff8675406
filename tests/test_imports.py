"""The house rules on imports: one direction between the packages, and private stays private.

Read from the source by ``ast`` (nothing is imported), so a rule broken in a branch a test never
runs is still found.
"""

from __future__ import annotations

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: the library's packages, bottom first: each may import only those before it
ORDER = ("packing", "forces", "stats", "entropy", "hgrain")


def _modules():
    for pkg in ORDER:
        for folder, _, files in os.walk(os.path.join(ROOT, pkg)):
            for name in sorted(files):
                if name.endswith(".py"):
                    path = os.path.join(folder, name)
                    yield pkg, os.path.relpath(path, ROOT), path


def _imports(path):
    """(line, module path, imported names) of every import in a file, relative ones resolved
    to nothing (the library uses none)."""
    with open(path, encoding="utf-8") as fh:
        tree = ast.parse(fh.read(), filename=path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name, ()
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, node.module, tuple(a.name for a in node.names)


def _private(module, names):
    """Whether ``from module import names`` reaches a private module or name."""
    parts = module.split(".")[1:]
    return any(p.startswith("_") for p in parts) or any(
        n.startswith("_") and not n.startswith("__") for n in names)


def test_no_module_imports_a_private_name_of_another_package():
    bad = []
    for pkg, rel, path in _modules():
        for line, module, names in _imports(path):
            top = module.split(".")[0]
            if top in ORDER and top != pkg and _private(module, names):
                bad.append(f"{rel}:{line}: {module} {names}")
    assert not bad, "\n".join(bad)


def test_packages_import_only_those_below_them():
    bad = []
    for pkg, rel, path in _modules():
        allowed = set(ORDER[:ORDER.index(pkg) + 1])
        for line, module, _ in _imports(path):
            top = module.split(".")[0]
            if top in ORDER and top not in allowed:
                bad.append(f"{rel}:{line}: {pkg} imports {module}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("module,names,private", [
    ("stats._angles", ("TWO_PI",), True), ("stats.pooled", ("_network_and_forces",), True),
    ("stats.angles", ("TWO_PI",), False), ("packing", ("__version__",), False)])
def test_the_rule_itself(module, names, private):
    assert _private(module, names) is private
