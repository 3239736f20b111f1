"""Imports only run down the layers (README, "Architecture"); checked on the source with ast.

Every ``import saem_repro.X`` / ``from saem_repro.X import ...`` (also inside functions)
of a module in layer ``r`` must name a module of a lower layer or of the module's own
package. ``saem_repro/__init__.py`` (the version) is importable from everywhere.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "saem_repro"

#: Layer of each top-level part of the package, lowest first.
LAYERS = {
    "errors": 0,
    "provenance": 0,
    "io": 1,
    "models": 2,
    "policies": 3,
    "sampling": 4,
    "evaluation": 4,
    "learners": 5,
    "planners": 5,
    "oracles": 5,
    "analysis": 6,
    "workflow_config": 6,
    "gym": 6,
    "warm_jit": 7,
    "cli": 8,
    "__main__": 9,
}


def _part(module: str) -> str:
    return module.split(".")[1] if module.count(".") else ""


def _imports(path: Path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, node.module
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py" or p.parent != PACKAGE)


def test_every_part_of_the_package_has_a_layer():
    parts = {p.relative_to(PACKAGE).parts[0].removesuffix(".py") for p in MODULES}
    assert parts <= set(LAYERS), parts - set(LAYERS)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_run_down_the_layers(path):
    own = path.relative_to(PACKAGE).parts[0].removesuffix(".py")
    upward = [
        f"line {line}: {module}"
        for line, module in _imports(path)
        if module.startswith("saem_repro.") and _part(module) != own and LAYERS[_part(module)] >= LAYERS[own]
    ]
    assert not upward, f"{path.name} (layer {LAYERS[own]}) imports upwards: {upward}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_production_module_imports_the_oracles(path):
    """``oracles/`` holds test and benchmark oracles only: production code (exact EM's
    expected statistic included, in ``evaluation/``) never imports them, whatever its layer."""
    if path.relative_to(PACKAGE).parts[0] == "oracles":
        return
    found = [f"line {line}: {module}" for line, module in _imports(path) if _part(module) == "oracles"]
    assert not found, f"{path.name} imports a test oracle: {found}"
