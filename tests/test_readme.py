"""The README's Python API example runs and prints what it claims."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def test_python_api_example_runs(capsys):
    section = README.read_text(encoding="utf-8").split("## Python API", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    namespace: dict = {}
    exec(compile(code, "README.md (Python API)", "exec"), namespace)
    out = capsys.readouterr().out
    result, value = namespace["result"], namespace["value"]
    # The printed exact value of the final policy is the table's last value.
    assert np.isclose(value, result.table["value"].iloc[-1], rtol=1e-12, atol=0)
    assert list(result.table["iteration"]) == list(range(21)) and "final policy:" in out


#: Shrinks a README command to a test-sized run: (option, value) replacements and options
#: added when absent, per subcommand. Everything else (envs, variants, nodes, params,
#: output names) is the README's own text.
SMALL = {"--iterations": "2", "--m": "5", "--seconds": "1", "--stages": "2", "--episodes": "50"}
ADD = {"run": ("--iterations", "--m"), "solve": ("--episodes",)}


def readme_cli_commands() -> list[str]:
    """Every ``saem-repro ...`` line of the README's ``bash`` blocks (continuations joined,
    trailing comments dropped), in order."""
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", README.read_text(encoding="utf-8"), re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = re.sub(r"\s+#.*$", "", line).strip()
            if line.startswith("saem-repro "):
                commands.append(line)
    return commands


def _shrunk(argv: list[str]) -> list[str]:
    out = list(argv)
    for i, arg in enumerate(out[:-1]):
        if arg in SMALL:
            out[i + 1] = SMALL[arg]
    for opt in ADD.get(out[0], ()):
        if opt not in out:
            out += [opt, SMALL[opt]]
    return out + (["--no-progress"] if out[0] == "run" else [])


def test_readme_cli_commands_run(tmp_path, monkeypatch):
    """Each README command line runs (exit 0), in order and in one folder, test-sized:
    the ``.pomdp`` files it names are written there first (Tiger, and an undiscounted Tiger
    for the finite-horizon example), so ``evaluate`` reads the policy ``run`` wrote."""
    from saem_repro.cli import main
    from saem_repro.models.pomdp_format import write_pomdp
    from saem_repro.models.tiger import tiger

    commands = readme_cli_commands()
    assert len(commands) >= 8, commands
    monkeypatch.chdir(tmp_path)
    (tmp_path / "path" / "to").mkdir(parents=True)
    write_pomdp(tiger(), tmp_path / "path" / "to" / "problem.pomdp")
    write_pomdp(tiger(discount=1.0), tmp_path / "concert.POMDP")
    for command in commands:
        argv = _shrunk(command.split()[1:])
        assert main(argv) == 0, command


def test_readme_test_commands_are_the_ones_ci_runs():
    """The README's test commands (the fast and the full tier) are exactly what ``.ci/run``
    runs, so CI checks them as written."""
    ci = (README.parent / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    shown = [
        re.sub(r"\s+#.*$", "", line).strip()
        for block in re.findall(r"```bash\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
        for line in block.splitlines()
        if "python -m pytest" in line and not line.lstrip().startswith("SAEM_REPRO_POMDP_FILES")
    ]
    shown = list(dict.fromkeys(shown))
    assert shown == ["python -m pytest", 'HYPOTHESIS_PROFILE=ci python -m pytest -m "slow or hypothesis"']
    assert all(command in (line.strip() for line in ci) for command in shown)
