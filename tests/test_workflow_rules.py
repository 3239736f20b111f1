"""Static checks of the workflow's rules: one invocation style, scripts that run by hand,
and a rule graph in the docs that names every rule of the default target."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
RULES = sorted((ROOT / "workflow" / "rules").glob("*.smk"))
SCRIPTS = sorted((ROOT / "workflow" / "scripts").glob("*.py"))
# The rule files of the default target (`rule all` in the Snakefile); fsc, beyond and the
# analyses are targets of their own.
DEFAULT_TARGET_FILES = ("models.smk", "runs.smk", "aggregate.smk", "report.smk")
ACTION = re.compile(r"^\s+(shell|script|run|notebook|wrapper|template_engine|cwl):", re.M)


def _rules(text: str) -> dict[str, str]:
    """``{rule name: its body}`` of one rule file."""
    parts = re.split(r"^rule (\w+):\n", text, flags=re.M)
    return dict(zip(parts[1::2], parts[2::2]))


@pytest.mark.parametrize("path", RULES, ids=lambda p: p.name)
def test_every_rule_runs_a_command_line(path):
    """Each rule that computes something runs one shell command (`python -m saem_repro ...`
    or `python workflow/scripts/<name>.py ...`): the log shows a command that can be run by
    hand, and no rule depends on Snakemake's script or in-process interfaces."""
    for name, body in _rules(path.read_text(encoding="utf-8")).items():
        actions = ACTION.findall(body)
        assert actions in ([], ["shell"]), f"{path.name}: rule {name} uses {actions}"


def test_the_style_check_sees_other_styles():
    body = _rules('rule a:\n    input:\n        "x"\n    script:\n        "s.py"\n')["a"]
    assert ACTION.findall(body) == ["script"]


@pytest.mark.parametrize("path", SCRIPTS, ids=lambda p: p.name)
def test_every_script_is_a_command_line_program(path):
    """A script defines ``main(argv=None)`` with argparse and runs it under ``__main__``;
    none reads the ``snakemake`` object that only Snakemake's ``script:`` injects."""
    text = path.read_text(encoding="utf-8")
    tree = ast.parse(text)
    mains = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "main"]
    assert mains, f"{path.name}: no main()"
    assert "argparse" in text, f"{path.name}: no argparse parser"
    assert 'if __name__ == "__main__":' in text, f"{path.name}: main() is never called"
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    assert "snakemake" not in names, f"{path.name}: reads the injected snakemake object"


def test_the_rule_graph_in_the_docs_names_every_rule_of_the_default_target():
    svg = (ROOT / "docs" / "rulegraph.svg").read_text(encoding="utf-8")
    shown = set(re.findall(r">([a-z_0-9]+)</text>", svg))
    expected = {"all"}
    for name in DEFAULT_TARGET_FILES:
        expected |= set(_rules((ROOT / "workflow" / "rules" / name).read_text(encoding="utf-8")))
    assert expected - shown == set(), "docs/rulegraph.svg is stale: snakemake --rulegraph | dot -Tsvg"
