"""The single-run command line: a good run, and every refusal (one line, exit 2, no file)."""

import subprocess
import sys

import pandas as pd
import pytest

from saem_repro.cli import main
from saem_repro.io import read_policy_csv
from saem_repro.models import chain


def test_run_writes_tidy_table_and_policy(tmp_path):
    out, pol = tmp_path / "run.parquet", tmp_path / "policy.csv"
    assert (
        main(
            [
                "run",
                "--env",
                "chain",
                "--m",
                "20",
                "--seed",
                "1",
                "--iterations",
                "4",
                "--out",
                str(out),
                "--policy-out",
                str(pol),
                "--no-progress",
            ]
        )
        == 0
    )
    table = pd.read_parquet(out)
    assert list(table["iteration"]) == [0, 1, 2, 3, 4]
    for col in ("env", "m", "seed", "value", "env_steps", "wall_time_s", "schedule", "delta", "gamma"):
        assert col in table.columns
    assert (table["env"] == "chain").all() and (table["m"] == 20).all()
    assert table["delta"].iloc[0] == table["gamma"].iloc[0] == 0.99
    policy = read_policy_csv(chain(), pol)
    assert policy.shape == (5, 2)
    assert policy.sum(axis=1) == pytest.approx(1.0)
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_csv_output(tmp_path):
    out = tmp_path / "run.csv"
    assert main(["run", "--env", "chain", "--m", "5", "--iterations", "2", "--out", str(out)]) == 0
    assert len(pd.read_csv(out)) == 3


BAD = [
    (["--env", "chain", "--m", "0"], "--m"),
    (["--env", "chain", "--m", "-3"], "--m"),
    (["--env", "chain", "--m", "ten"], "--m"),
    (["--env", "chain", "--m", "5", "--delta", "0.5"], "--delta"),
    (["--env", "chain", "--m", "5", "--delta", "1.0"], "--delta"),
    (["--env", "hallway", "--m", "5", "--delta", "0.9"], "--delta"),
    (["--env", "maze", "--m", "5"], "--env"),
    (["--env", "missing.pomdp", "--m", "5"], "--env"),
    (["--env", "chain", "--m", "5", "--schedule", "fast"], "--schedule"),
    (["--env", "chain", "--m", "5", "--variant", "finite"], "--horizon"),
    (["--env", "chain", "--m", "5", "--q0", "-1"], "--q0"),
]


@pytest.mark.parametrize("args,key", BAD)
def test_bad_arguments_refused(tmp_path, capsys, args, key):
    out = tmp_path / "run.parquet"
    assert main(["run", *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error" in err and key in err, err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_malformed_pomdp_file_refused(tmp_path, capsys):
    bad = tmp_path / "bad.pomdp"
    bad.write_text("discount: 0.9\nvalues: reward\nstates: 2\nactions: 1\nobservations: 1\nT: 0\n0.5 0.5\n")
    out = tmp_path / "run.parquet"
    assert main(["run", "--env", str(bad), "--m", "5", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.pomdp" in err
    assert not out.exists()


def test_console_entry_point_exit_code(tmp_path):
    """The real process: exit status 2 and a single stderr line."""
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "saem_repro",
            "run",
            "--env",
            "chain",
            "--m",
            "0",
            "--out",
            str(tmp_path / "x.parquet"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1


def test_load_env_builds_hallway_on_every_call():
    """Regression: the ``hallway`` submodule once shadowed the ``hallway()`` function."""
    from saem_repro.models import load_env

    first, second = load_env("hallway"), load_env("hallway")
    assert first.n_states == second.n_states == 60


UNDISCOUNTED = (
    "discount: 1.0\nvalues: cost\nstates: 2\nactions: 2\nobservations: 2\n"
    "T: 0\nidentity\nT: 1\nuniform\nO: *\nuniform\nR: 0 : * : * : * 1\nR: 1 : * : * : * 2\n"
)


def test_undiscounted_file_refused_by_infinite_variant_and_run_by_finite(tmp_path, capsys):
    model = tmp_path / "undiscounted.pomdp"
    model.write_text(UNDISCOUNTED)
    out = tmp_path / "run.csv"
    assert main(["run", "--env", str(model), "--m", "5", "--iterations", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "discount 1.0" in err and "--variant finite --horizon H" in err
    assert not out.exists()
    args = ["run", "--env", str(model), "--m", "50", "--iterations", "2", "--variant", "finite"]
    assert main([*args, "--horizon", "4", "--out", str(out), "--no-progress"]) == 0
    table = pd.read_csv(out)
    # Costs 1 and 2 per step over H + 1 = 5 steps: the finite-horizon value lies in [-10, -5].
    assert table["value"].between(-10, -5).all() and (table["gamma"] == 1.0).all()
