"""The layout's rules: imports go one way (runtime <- skill_library <- training) and no module passes 600 lines."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# package -> packages it must never import
FORBIDDEN = {"hetskills_runtime": ("skill_library", "training"), "skill_library": ("training",)}


def imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_imports_go_one_way(package):
    bad = [f"{p.relative_to(ROOT)} imports {name}" for p in sorted((ROOT / package).rglob("*.py"))
           for name in imported_packages(p) if name in FORBIDDEN[package]]
    assert not bad, "; ".join(bad)


def test_no_module_is_longer_than_600_lines():
    long = [f"{p.relative_to(ROOT)}: {n}" for folder in ("hetskills_runtime", "skill_library", "training", "benchmarks", "scripts")
            for p in sorted((ROOT / folder).rglob("*.py")) if (n := len(p.read_text().splitlines())) > 600]
    assert not long, ", ".join(long)
