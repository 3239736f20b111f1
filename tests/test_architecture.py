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
    "deep_rl": 7,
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


# --------------------------------------------------------------------------------------
# No private name crosses parts of the package
# --------------------------------------------------------------------------------------
ROOT = PACKAGE.parent
#: Code outside the package that uses it: it may import only public names.
CLIENTS = sorted([*(ROOT / "benchmarks").rglob("*.py"), *(ROOT / "workflow" / "scripts").rglob("*.py")])


def _is_private(dotted: str) -> bool:
    """Does a ``saem_repro.*`` name have a component with a leading underscore (dunders
    such as ``__version__`` are public)?"""
    return any(c.startswith("_") and not c.endswith("__") for c in dotted.split(".")[1:])


def _dotted(node) -> str | None:
    """``a.b.c`` of a chain of attributes on a name, else None."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return ".".join([node.id, *reversed(parts)])


def _private_uses(path: Path, own: str | None) -> list[tuple[int, str]]:
    """``(line, name)`` of every private ``saem_repro`` name that ``path`` imports, or reads
    as an attribute of an imported module, from a part of the package other than ``own``
    (``None``: a file outside the package, for which every part is another)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    bound: dict[str, str] = {}  # local name -> the saem_repro name it is bound to
    found = []

    def check(line: int, name: str) -> None:
        if _part(name) != own and _is_private(name):
            # Up to the first private component: ``m._a`` and ``m._a.b`` are one use.
            parts = name.split(".")
            cut = next(i for i, c in enumerate(parts) if i and c.startswith("_") and not c.endswith("__"))
            found.append((line, ".".join(parts[: cut + 1])))

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] == "saem_repro":
                for alias in node.names:
                    check(node.lineno, f"{node.module}.{alias.name}")
                    bound[alias.asname or alias.name] = f"{node.module}.{alias.name}"
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "saem_repro":
                    check(node.lineno, alias.name)
                    if alias.asname:
                        bound[alias.asname] = alias.name
                    else:
                        bound["saem_repro"] = "saem_repro"
    for node in ast.walk(tree):
        name = _dotted(node) if isinstance(node, ast.Attribute) else None
        if name is not None and name.split(".")[0] in bound:
            root, *rest = name.split(".")
            check(node.lineno, ".".join([bound[root], *rest]))
    return sorted(set(found))


def _violations(path: Path) -> list[tuple[int, str]]:
    rel = path.relative_to(ROOT)
    own = rel.parts[1].removesuffix(".py") if rel.parts[0] == "saem_repro" else None
    return _private_uses(path, own)


@pytest.mark.parametrize("path", MODULES + CLIENTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_private_name_crosses_parts(path):
    """Inside one part (``sampling``, ``learners``, ...) modules may share private names;
    another part, the benchmarks and the workflow's scripts use only public ones."""
    bad = [f"line {line}: {name}" for line, name in _violations(path)]
    assert not bad, f"{path.relative_to(ROOT)} uses private names of another part: {bad}"


def test_the_private_name_rule_sees_violations(tmp_path):
    """The checker finds a private import, a private attribute of an imported module and a
    private module, and lets public names, dunders and same-part imports through."""
    src = tmp_path / "probe.py"
    src.write_text(
        "from saem_repro.sampling.kernels import _n_blocks, LANES\n"
        "from saem_repro.sampling import kernels as k\n"
        "import saem_repro.models._arrays\n"
        "from saem_repro import __version__\n"
        "k._reduce(1)\n"
        "k._reduce.py_func(2)\n"
        "k.lengths(1)\n",
        encoding="utf-8",
    )
    assert _private_uses(src, None) == [
        (1, "saem_repro.sampling.kernels._n_blocks"),
        (3, "saem_repro.models._arrays"),
        (5, "saem_repro.sampling.kernels._reduce"),
        (6, "saem_repro.sampling.kernels._reduce"),
    ]
    assert _private_uses(src, "sampling") == [(3, "saem_repro.models._arrays")]
