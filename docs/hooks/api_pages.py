"""MkDocs hook: the API reference pages, one per layer, generated from the package tree.

Every public module of ``saem_repro`` (no path component starting with ``_``) gets a
``::: module`` block on the page of its layer, so a module added, moved or removed changes
the reference without editing a page; a top-level part of the package that no page claims
stops the build with its name.
"""

from __future__ import annotations

import re
from pathlib import Path

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "saem_repro"

#: Page -> (title, the layer's top-level parts of the package, introduction), lowest layer first.
PAGES = {
    "foundations": (
        "Foundations",
        ("errors", "provenance", "io"),
        "The error hierarchy and the argument checks, provenance records and atomic result files.",
    ),
    "models": ("Models", ("models",), "Tabular MDP/POMDP models, the built-in environments, `.pomdp` files."),
    "policies": ("Policies", ("policies",), "Tabular (memoryless) policies and finite-state controllers."),
    "sampling": (
        "Sampling",
        ("sampling",),
        "The random streams, the packed alias tables and the Numba kernels of the statistic (eq. 38).",
    ),
    "evaluation": (
        "Evaluation",
        ("evaluation",),
        "Exact, model-based evaluation of policies and controllers, and simulation.",
    ),
    "learners": ("Learners", ("learners",), "SAEM, SAEM for controllers, the model-free baselines."),
    "planners": (
        "Planners",
        ("planners",),
        "Model-based solvers: the MDP optimum, memoryless and FSC gradient ascent, Perseus.",
    ),
    "oracles": (
        "Oracles",
        ("oracles",),
        "Plain-Python and NumPy twins of the kernels, used by the tests and the benchmarks only.",
    ),
    "analysis": (
        "Analysis",
        ("analysis",),
        "Theorem 1, aggregation, the claims, the figures and the experiment reports.",
    ),
    "integration": (
        "Integration",
        ("workflow_config", "gym", "warm_jit", "deep_rl"),
        "The workflow's configuration check, the Gymnasium environments, the JIT warm-up and the"
        " deep-RL anchors (PPO, RecurrentPPO: the optional extra `deep`).",
    ),
    "cli": ("Command line", ("cli",), "The `saem-repro` command: one module per sub-command or group."),
}


def public_modules() -> list[str]:
    """Dotted names of the package's public modules, sorted (packages before their modules)."""
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if len(parts) < 2 or any(p.startswith("_") for p in parts[1:]):
            continue
        names.append(".".join(parts))
    return sorted(set(names))


def page_text(title: str, parts: tuple[str, ...], intro: str, modules: list[str]) -> str:
    """The Markdown of one layer's page: a heading, the introduction, one block per module."""
    mine = [m for m in modules if m.split(".")[1] in parts]
    blocks = [f"::: {m}\n    options:\n      show_submodules: false\n" for m in mine]
    return f"# {title}\n\n{intro}\n\n" + "\n".join(blocks)


def on_files(files, config):
    modules = public_modules()
    claimed = {part for _, parts, _ in PAGES.values() for part in parts}
    orphans = sorted({m.split(".")[1] for m in modules} - claimed)
    if orphans:
        raise PluginError(f"docs/hooks/api_pages.py: no API page for saem_repro.{orphans[0]}")
    for page, (title, parts, intro) in PAGES.items():
        files.append(
            File.generated(config, f"api/{page}.md", content=page_text(title, parts, intro, modules))
        )
    return files


#: Sphinx cross-reference roles in docstrings (``:func:`x```) render as plain code here.
_ROLE = re.compile(r":(?:mod|func|class|meth|attr|data|obj|exc|const):(<code>)")


def on_page_content(html, page, config, files):
    return _ROLE.sub(r"\1", html)
