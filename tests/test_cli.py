"""The single-run command line: a good run, and every refusal (one line, exit 2, no file)."""

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from saem_repro.cli import build_parser, main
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


GOOD_POMDP = """discount: 0.999
values: reward
states: 2
actions: 2
observations: 1
start: uniform
T: * uniform
O: * : * : * 1.0
R: 0 : 0 : * : * 1.0
R: 1 : 1 : * : * 0.5
"""

#: Files a bad case may need, written into tmp_path before the call (never an output).
INPUTS = {
    "big.pomdp": GOOD_POMDP.replace("0.5\n", "-1e308\n"),
    "nan.pomdp": GOOD_POMDP.replace("0.5\n", "nan\n"),
    "g1.pomdp": GOOD_POMDP.replace("0.999", "1.0"),
    "wrong.csv": "input,action,probability\nwalls,stay,1.0\n",
    "short.csv": "input,action,probability\n1,a,0.5\n1,b,0.5\n",
    "cols.csv": "a,b\n1,2\n",
    "g1.csv": "input,action,probability\n0,0,0.5\n0,1,0.5\n",
    "text.csv": "input,action,probability\n" + "".join(f"{s},{a},half\n" for s in "12345" for a in "ab"),
    "rows.csv": "input,action,probability\n" + "".join(f"{s},{a},0.7\n" for s in "12345" for a in "ab"),
}

BAD = [
    (["run", "--env", "chain", "--m", "0"], "--m"),
    (["run", "--env", "chain", "--m", "-3"], "--m"),
    (["run", "--env", "chain", "--m", "ten"], "--m"),
    (["run", "--env", "chain", "--m", "99999999999999999999999"], "environment steps"),
    (["run", "--env", "chain", "--m", "1000000000000"], "memory"),
    (["run", "--env", "chain", "--m", "1000", "--iterations", "2000000"], "--max-steps"),
    (["run", "--env", "chain", "--m", "5", "--iterations", "99999999999"], "--iterations"),
    (["run", "--env", "chain", "--m", "5", "--variant", "finite", "--horizon", "0"], "--horizon"),
    (["run", "--env", "chain", "--m", "5", "--horizon", "5"], "--horizon"),
    (["run", "--env", "chain", "--m", "5", "--delta", "0.5"], "--delta"),
    (["run", "--env", "chain", "--m", "5", "--delta", "1.0"], "--delta"),
    (["run", "--env", "chain", "--m", "5", "--delta", "nan"], "--delta"),
    (["run", "--env", "chain", "--m", "5", "--delta", "1e999"], "--delta"),
    (["run", "--env", "hallway", "--m", "5", "--delta", "0.9"], "--delta"),
    (["run", "--env", "chain", "--m", "5", "--q0", "-1"], "--q0"),
    (["run", "--env", "chain", "--m", "5", "--q0", "nan"], "--q0"),
    (["run", "--env", "chain", "--m", "5", "--seed", "-1"], "--seed"),
    (["run", "--env", "maze", "--m", "5"], "--env"),
    (["run", "--env", "missing.pomdp", "--m", "5"], "--env"),
    (["run", "--env", "big.pomdp", "--m", "5"], "big.pomdp:"),
    (["run", "--env", "nan.pomdp", "--m", "5"], "nan.pomdp:"),
    (["run", "--env", "chain", "--m", "5", "--schedule", "fast"], "--schedule"),
    (["run", "--env", "chain", "--m", "5", "--variant", "finite"], "--horizon"),
    (["run", "--env", "chain", "--m", "5", "--algo", "magic"], "learner"),
    (["run", "--env", "chain", "--m", "5", "--param", "eps=0.1"], "--param"),
    (["run", "--env", "chain", "--m", "5", "--param", "eps"], "--param"),
    (["run", "--env", "chain", "--m", "5", "--policy-out", "{tmp}/p.txt"], "--policy-out"),
    (["run", "--env", "chain", "--m", "5", "--out", "{tmp}/run.txt"], "--out"),
    (["run", "--env", "chain", "--m", "5", "--out", "/proc/run.parquet"], "--out"),
    (["run", "--env", "chain", "--m", "5", "--out", "{tmp}"], "--out"),
    (["run", "--env", "chain", "--m", "5", "--unknown", "1"], "unrecognized"),
    (["run", "--m", "5"], "--env"),
    (["evaluate", "--env", "chain", "--policy", "missing.csv"], "--policy"),
    (["evaluate", "--env", "chain", "--policy", "wrong.csv"], "wrong.csv:2"),
    (["evaluate", "--env", "chain", "--policy", "short.csv"], "incomplete"),
    (["evaluate", "--env", "chain", "--policy", "cols.csv"], "missing column"),
    (["evaluate", "--env", "chain", "--policy", "text.csv"], "text.csv:2"),
    (["evaluate", "--env", "chain", "--policy", "rows.csv"], "sums to 1.4"),
    (["evaluate", "--env", "g1.pomdp", "--policy", "g1.csv"], "needs gamma < 1"),
    (["run", "--env", "g1.pomdp", "--m", "5"], "--variant finite --horizon H"),
    (
        ["run", "--env", "hallway", "--m", "5", "--variant", "terminal", "--delta", "0.99"],
        "does not use delta",
    ),
    (["run", "--env", "hallway", "--m", "5", "--init", "uniform"], "--init needs --nodes"),
    (["run", "--env", "hallway", "--m", "5", "--nodes", "2", "--init", "dirichlet:-1"], "--init"),
    (["run", "--env", "hallway", "--m", "5", "--nodes", "0"], "--nodes"),
    (["hallway-model", "--out", "{tmp}/hallway.txt"], "--out"),
    (["warm-jit", "--out", "{tmp}/report.csv"], "--out"),
    (["frobnicate"], "invalid choice"),
]


@pytest.mark.parametrize("args,key", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, monkeypatch, args, key):
    """Every bad input: one stderr line naming the problem, exit status 2, no file written."""
    monkeypatch.chdir(tmp_path)
    for name, text in INPUTS.items():
        (tmp_path / name).write_text(text)
    before = set(tmp_path.iterdir())
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if args[0] == "run" and "--out" not in args:
        args += ["--out", str(tmp_path / "run.parquet")]
    assert main(args) == 2
    captured = capsys.readouterr()
    assert captured.err.count("\n") == 1 and "error" in captured.err and key in captured.err, captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    assert set(tmp_path.iterdir()) == before


def test_default_delta_is_valid_for_a_discount_close_to_one(tmp_path):
    """A file with gamma = 0.999 runs without --delta; the default is (1 + gamma)/2."""
    path = tmp_path / "g.pomdp"
    path.write_text(GOOD_POMDP)
    out = tmp_path / "run.csv"
    assert main(["run", "--env", str(path), "--m", "3", "--iterations", "1", "--out", str(out)]) == 0
    assert pd.read_csv(out)["delta"].iloc[0] == pytest.approx(0.9995, abs=1e-15)


def test_non_finite_final_value_is_an_error(tmp_path, capsys):
    """A learner whose last value is -inf cannot end with exit status 0 or leave a file."""
    from saem_repro.learners.base import _LOADED, FunctionLearner, LearningResult, register_learner

    def diverge(model, *, m, iterations, seed, progress=None):
        table = pd.DataFrame(
            {"iteration": [0, 1], "env_steps": [0, m], "value": [0.0, -np.inf], "wall_time_s": [0.0, 0.0]}
        )
        return LearningResult(table=table, policy=model.uniform_policy())

    register_learner(FunctionLearner("diverging", "test learner with a -inf value", diverge))
    try:
        out = tmp_path / "run.csv"
        assert main(["run", "--env", "chain", "--algo", "diverging", "--m", "2", "--out", str(out)]) == 2
    finally:
        del _LOADED["diverging"]
    assert "-inf is not finite" in capsys.readouterr().err and not list(tmp_path.iterdir())


def test_evaluate_prints_the_exact_value_of_a_stored_policy(tmp_path, capsys):
    out, pol = tmp_path / "run.csv", tmp_path / "policy.csv"
    args = ["run", "--env", "hallway", "--m", "20", "--iterations", "3", "--out", str(out)]
    assert main([*args, "--policy-out", str(pol), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--env", "hallway", "--policy", str(pol)]) == 0
    printed = float(capsys.readouterr().out.split("value ")[1].split()[0])
    assert printed == pd.read_csv(out)["value"].iloc[-1]  # the same exact evaluation, bit for bit


def test_help_and_version(capsys):
    from saem_repro import __version__

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"saem-repro {__version__}"
    assert main(["--help"]) == 0
    top = capsys.readouterr().out
    assert "example:" in top and "saem-repro run --env chain" in top and "``" not in top
    assert main(["run", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    # Every option of every sub-command has help text that states its default.
    parser = build_parser()
    subparsers = next(a for a in parser._actions if a.dest == "command").choices
    for name, sub in subparsers.items():
        formatter = sub._get_formatter()
        for action in sub._actions:
            if action.dest == "help":
                continue
            assert action.help, (name, action.dest)
            assert action.required or "default" in formatter._get_help_string(action), (name, action.dest)
    assert "(1 + gamma)/2" in text


def test_run_accepts_the_finite_variant_on_a_pomdp(tmp_path):
    """Regression: the default delta was passed to --variant finite, which refuses it."""
    out = tmp_path / "run.csv"
    args = ["run", "--env", "hallway", "--m", "5", "--iterations", "1", "--variant", "finite"]
    assert main([*args, "--horizon", "10", "--out", str(out)]) == 0
    assert (pd.read_csv(out)["horizon"] == 10).all()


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


def test_eval_every_option(tmp_path, capsys):
    out = tmp_path / "run.csv"
    args = ["run", "--env", "chain", "--m", "5", "--iterations", "5", "--no-progress", "--out", str(out)]
    assert main([*args, "--eval-every", "2"]) == 0
    assert pd.read_csv(out)["iteration"].tolist() == [0, 2, 4, 5]
    out.unlink()
    assert main([*args, "--eval-every", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--eval-every" in err and not out.exists()


def test_uppercase_pomdp_suffix_is_a_file_env(tmp_path):
    """pomdp-solve names its examples *.POMDP."""
    from saem_repro.models import load_env

    path = tmp_path / "UNDISCOUNTED.POMDP"
    path.write_text(UNDISCOUNTED)
    assert load_env(str(path)).discount == 1.0
