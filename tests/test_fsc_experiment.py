"""The FSC experiment driver: runs, reference, summary, figure and its command line."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from saem_repro.analysis.fsc_experiment import gradient_cell, markdown, plot_fsc, run_cell, summarise
from saem_repro.cli.fsc import main


@pytest.fixture(scope="module")
def tables():
    runs = pd.concat(
        [
            run_cell(
                "hallway", "hallway", n, 40, [0, 1], 4, "constant:0.7", 0.99, "dirichlet:1", checkpoints=2
            )
            for n in (1, 2)
        ],
        ignore_index=True,
    )
    grad = pd.concat(
        [gradient_cell("hallway", "hallway", n, 2, 5, 0.1, polish_steps=3 * (n - 1)) for n in (1, 2)],
        ignore_index=True,
    )
    return runs, grad


def test_summary_rows_match_the_runs(tables):
    runs, grad = tables
    assert set(runs["iteration"]) == {0, 2, 4}  # checkpoints every 2 iterations and the last
    table = summarise(runs, grad)
    assert len(table) == 2 and (table["n_runs"] == 2).all()
    for _, row in table.iterrows():
        last = runs[(runs["n_nodes"] == row["n_nodes"]) & (runs["iteration"] == 4)]
        assert row["final_mean"] == pytest.approx(last["value"].mean(), rel=1e-12)
        assert row["final_max"] == last["value"].max()
        assert last.loc[last["value"].idxmax(), "seed"] == row["best_seed"]
        assert row["gradient_best"] == grad[grad["n_nodes"] == row["n_nodes"]]["value"].max()
    assert "gradient_best" in markdown(table, grad)
    fig = plot_fsc(runs, grad, "hallway")
    assert len(fig.axes) == 1 and len(fig.axes[0].lines) == 4  # 2 curves + 2 reference lines
    assert np.all((grad["eta_rows_deterministic"] >= 0) & (grad["eta_rows_deterministic"] <= 1))
    # N = 1 without the polish reports Adam's value; N = 2 polished from it never ends lower.
    plain, polished = grad[grad["n_nodes"] == 1], grad[grad["n_nodes"] == 2]
    assert (plain["value"] == plain["adam_value"]).all() and (plain["polish_steps"] == 0).all()
    assert (polished["value"] > polished["adam_value"]).all() and (polished["polish_steps"] == 3).all()
    with pytest.raises(ValueError, match="polish_steps"):
        gradient_cell("hallway", "hallway", 1, 1, 1, 0.1, polish_steps=-1)


def test_command_line_writes_outputs_and_rejects_bad_arguments(tmp_path, capsys, tables):
    runs, grad = tables
    runs.to_parquet(tmp_path / "r.parquet")
    grad.to_csv(tmp_path / "g.csv", index=False)
    args = ["report", "--runs", str(tmp_path / "r.parquet"), "--gradient", str(tmp_path / "g.csv")]
    args += [
        "--csv",
        str(tmp_path / "fsc.csv"),
        "--md",
        str(tmp_path / "fsc.md"),
        "--figure",
        str(tmp_path / "f"),
    ]
    assert main(args) == 0
    assert (tmp_path / "f_hallway.png").is_file() and len(pd.read_csv(tmp_path / "fsc.csv")) == 2
    capsys.readouterr()
    base = ["runs", "--env", "hallway", "--label", "h", "--nodes", "2", "--m", "10", "--seeds", "0-1"]
    base += ["--iterations", "2", "--delta", "0.99", "--out", str(tmp_path / "x.parquet")]
    for bad in (
        ["--schedule", "constant:2", "--init", "uniform"],
        ["--schedule", "constant:1", "--init", "nope"],
    ):
        assert main(base + bad) == 2
        err = capsys.readouterr().err.strip()
        assert err and "\n" not in err
    assert main(["runs", "--env", "hallway", "--nodes", "0"]) == 2
    assert not (tmp_path / "x.parquet").exists()


@pytest.mark.slow
def test_fsc_target_dry_run_passes_each_cells_settings(tmp_path):
    """``snakemake -n fsc`` on the quick FSC config: one runs job per cell, and an extra
    variant's prior / restarts reach its command line (the main grid's do not change)."""
    from workflow_helpers import copy_workflow, snakemake

    work = copy_workflow(tmp_path / "wf")
    quick = "config/test/fsc_quick.yaml"
    out = snakemake(work, "-n", "-p", "--cores", "1", "fsc", "--configfile", quick, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    text = out.stdout + out.stderr
    cmds = [line for line in text.splitlines() if "saem_repro.cli.fsc runs" in line]
    # every output under the profile's folders (fsc-quick), none under results/fsc/
    assert all("--out results/fsc-quick/fsc/runs/" in c for c in cmds), cmds
    assert "figures/fsc-quick/fsc_hallway.png" in text and "results/fsc/" not in text
    assert len(cmds) == 8  # 2 N x 2 m main cells, 4 extra variants
    prior = [c for c in cmds if "--prior 1e-05 --prior-until 0.5" in c]
    restarts = [c for c in cmds if "--restarts 2 " in c]
    assert len(prior) == 1 and "dirichlet_1-p1e-05u0.5" in prior[0]
    assert len(restarts) == 1 and "dirichlet_1-r2s0.25" in restarts[0]
    assert sum("--prior 0.0 --prior-until - --restarts 1 " in c for c in cmds) == 6


def test_gradient_command_polishes_and_refuses_a_negative_polish(tmp_path, capsys):
    out = tmp_path / "g.csv"
    args = ["gradient", "--env", "hallway", "--label", "h", "--nodes", "2", "--restarts", "1"]
    args += ["--steps", "2", "--lr", "0.1", "--out", str(out)]
    assert main(args + ["--polish-steps", "2"]) == 0
    table = pd.read_csv(out)
    assert table["polish_steps"].tolist() == [2] and table["value"].iloc[0] >= table["adam_value"].iloc[0]
    out.unlink()
    capsys.readouterr()
    assert main(args + ["--polish-steps", "-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "polish_steps" in err and "\n" not in err and not out.exists()
