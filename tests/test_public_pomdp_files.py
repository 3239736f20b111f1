"""Every subcommand on every public ``.pomdp`` example file: a result or one clear line.

The files are other projects' examples (pomdp-solve's ``examples/pomdp-files``, APPL/SARSOP's
``examples/POMDP``, POMDPFiles.jl's tests, ...), kept outside the repository and found
through ``SAEM_REPRO_POMDP_FILES`` (a folder, searched recursively). Each subcommand runs
in-process through :func:`saem_repro.cli.main`, so an exception escaping it (a traceback
for a user) fails the test. It must either succeed (exit 0) or exit 2 with exactly one
line on stderr that names the file, and leave no output file behind.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from saem_repro.cli import main
from saem_repro.errors import SaemReproError
from saem_repro.io import write_policy_csv
from saem_repro.models.pomdp_format import read_pomdp

EXTERNAL = os.environ.get("SAEM_REPRO_POMDP_FILES")

#: The 1.6 MB auvnavigation2d and the like take minutes per subcommand: benchmarks only.
MAX_BYTES = 1_000_000


def corpus() -> list[Path]:
    if not EXTERNAL:
        return []
    return sorted(
        p
        for p in Path(EXTERNAL).rglob("*")
        if p.suffix.lower() == ".pomdp" and p.is_file() and 0 < p.stat().st_size <= MAX_BYTES
    )


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    """``(exit status, stdout, stderr)`` of ``saem-repro argv`` run in this process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def subcommands(path: Path, tmp: Path) -> dict[str, tuple[list[str], Path]]:
    """The argument lists tried on ``path`` and the output each one writes."""
    env = ["--env", str(path)]
    small = ["--m", "20", "--iterations", "3", "--no-progress"]
    return {
        "run": (["run", *env, *small, "--out", str(tmp / "run.csv")], tmp / "run.csv"),
        "run --variant finite": (
            ["run", *env, *small, "--variant", "finite", "--horizon", "5", "--out", str(tmp / "fin.csv")],
            tmp / "fin.csv",
        ),
        "run --nodes 2": (
            ["run", *env, *small, "--nodes", "2", "--out", str(tmp / "fsc.csv")],
            tmp / "fsc.csv",
        ),
        "evaluate": (["evaluate", *env, "--policy", str(tmp / "uniform.csv")], None),
        "solve": (
            [
                "solve",
                *env,
                "--seconds",
                "2",
                "--beliefs",
                "200",
                "--episodes",
                "500",
                "--out",
                str(tmp / "sol"),
            ],
            tmp / "sol",
        ),
    }


def write_uniform_policy(path: Path, out: Path) -> bool:
    """The uniform memoryless policy of the file's model as a tidy table (False if the
    file does not read: ``evaluate`` then gets a placeholder and must refuse the model)."""
    try:
        m = read_pomdp(path)
    except SaemReproError:
        out.write_text("input,action,probability\nx,y,1\n")
        return False
    inputs = m.n_policy_inputs
    write_policy_csv(m, np.full((inputs, m.n_actions), 1.0 / m.n_actions), out)
    return True


def check_solve(out_dir: Path) -> list[str]:
    """Bounds bracket the simulated greedy policy: ``lower <= mean + ci + trunc`` and
    ``mean <= upper + ci + trunc`` (``ci`` the 95 % half-width, ``trunc`` the horizon's
    truncation bound; with ``ci = 0`` on deterministic problems, exact ties pass)."""
    table = pd.read_csv(out_dir / "solve.csv")
    bad = []
    for row in table.itertuples():
        slack = row.simulated_ci95 + row.truncation_bound + 1e-9 * max(1.0, abs(row.simulated_mean))
        if not row.lower_bound <= row.simulated_mean + slack:
            bad.append(
                f"[{row.convention}] lower {row.lower_bound} > simulated {row.simulated_mean} + {slack}"
            )
        if not row.simulated_mean <= row.upper_bound + slack:
            bad.append(
                f"[{row.convention}] simulated {row.simulated_mean} > upper {row.upper_bound} + {slack}"
            )
        if not math.isfinite(row.lower_bound) or not math.isfinite(row.upper_bound):
            bad.append(f"[{row.convention}] bounds not finite")
    return bad


def outcome(path: Path, name: str, argv: list[str], output: Path | None) -> tuple[str, list[str]]:
    """``(what happened, problems)`` for one subcommand on one file."""
    rc, stdout, stderr = run_cli(argv)
    lines = stderr.splitlines()
    if rc == 0:
        problems = [] if (output is None or output.exists()) else [f"{name}: exit 0 but no {output}"]
        if name == "solve" and not problems:
            problems += [f"solve: {p}" for p in check_solve(output)]
        return "ok: " + (stdout.strip().splitlines() or [""])[0], problems
    problems = []
    if rc != 2:
        problems.append(f"{name}: exit status {rc}")
    if len(lines) != 1:
        problems.append(f"{name}: {len(lines)} lines on stderr: {stderr!r}")
    elif path.stem not in lines[0]:
        problems.append(f"{name}: the message does not name the file: {lines[0]!r}")
    if output is not None and output.exists():
        problems.append(f"{name}: refused but left {output}")
    return "refused: " + (lines[0] if lines else ""), problems


@pytest.mark.slow
@pytest.mark.skipif(
    not corpus(),
    reason="SAEM_REPRO_POMDP_FILES is not set or holds no .pomdp files (point it at a folder of "
    "public example files, e.g. pomdp-solve's examples/pomdp-files and SARSOP's examples/POMDP)",
)
@pytest.mark.parametrize("path", corpus(), ids=lambda p: p.name)
def test_every_subcommand_gives_a_result_or_one_line(path, tmp_path):
    write_uniform_policy(path, tmp_path / "uniform.csv")
    problems = []
    for name, (argv, output) in subcommands(path, tmp_path).items():
        _, found = outcome(path, name, argv, output)
        problems += found
    assert not problems, f"{path}:\n" + "\n".join(problems)


def test_solve_refuses_an_undiscounted_file_in_one_line(tmp_path):
    """gamma = 1 (six of pomdp-solve's examples): one line naming the model, the reason and
    the alternative, exit 2, no output folder (it was a ZeroDivisionError)."""
    from saem_repro.models.pomdp_format import write_pomdp
    from saem_repro.models.tiger import tiger

    m = tiger()
    path = tmp_path / "undiscounted.pomdp"
    write_pomdp(
        type(m)(P=m.P, R=m.R, start=m.start, discount=1.0, O=m.O, name="undiscounted"),
        path,
    )
    rc, out, err = run_cli(["solve", "--env", str(path), "--stages", "2", "--out", str(tmp_path / "sol")])
    assert rc == 2 and out == "" and err.count("\n") == 1, err
    assert "'undiscounted'" in err and "needs gamma < 1" in err and "--variant finite" in err
    assert "Perseus" in err and not (tmp_path / "sol").exists()
