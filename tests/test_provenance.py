"""Provenance records and their sidecars (saem_repro.provenance, saem_repro.io)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from saem_repro import __version__
from saem_repro.io import atomic_path, provenance, write_csv, write_text_atomic
from saem_repro.models import chain
from saem_repro.models.tabular import TabularModel
from saem_repro.provenance import (
    config_hash,
    environment,
    format_provenance_line,
    input_models,
    model_hash,
    read_sidecar,
    record,
    sidecar_path,
)

STABLE = ("package_version", "git_commit", "git_dirty", "python", "numpy", "numba", "snakemake")


def test_environment_names_the_versions_of_this_process():
    import numba

    env = environment()
    assert env["package_version"] == __version__
    assert env["numpy"] == np.__version__ and env["numba"] == numba.__version__
    assert env["python"] == ".".join(map(str, sys.version_info[:3]))
    head = subprocess.run(
        ["git", "-C", str(_source_root()), "rev-parse", "HEAD"], capture_output=True, text=True
    )
    if head.returncode == 0:
        assert env["git_commit"] == head.stdout.strip()
        assert isinstance(env["git_dirty"], bool)
    else:
        assert env["git_commit"] is None


def _source_root():
    from pathlib import Path

    import saem_repro

    return Path(saem_repro.__file__).resolve().parents[1]


def test_config_hash_ignores_key_order_and_sees_every_value():
    a = {"seeds": [0, 1], "envs": {"chain": {"delta": "gamma", "ms": [10]}}}
    b = {"envs": {"chain": {"ms": [10], "delta": "gamma"}}, "seeds": [0, 1]}
    assert config_hash(a) == config_hash(b)
    c = {"seeds": [0, 2], "envs": {"chain": {"delta": "gamma", "ms": [10]}}}
    assert config_hash(c) != config_hash(a)
    # Cluster resources cannot change a result and are not part of the hash.
    assert config_hash({**a, "resources": {"run": {"threads": 2}}}) == config_hash(a)
    # NumPy scalars hash like the Python numbers they stand for.
    assert config_hash({"m": np.int64(10)}) == config_hash({"m": 10})


def test_model_hash_changes_with_any_probability_or_name():
    base = chain()
    same = chain()
    assert model_hash(base) == model_hash(same)
    P = np.array(base.P)
    P[0, 0] = np.roll(P[0, 0], 1)
    moved = TabularModel(P=P, R=base.R, start=base.start, discount=base.discount, name=base.name)
    assert model_hash(moved) != model_hash(base)
    renamed = TabularModel(
        P=base.P,
        R=base.R,
        start=base.start,
        discount=base.discount,
        name=base.name,
        state_names=[f"x{i}" for i in range(base.P.shape[1])],
    )
    assert model_hash(renamed) != model_hash(base)


def test_record_is_stable_and_sidecar_adds_only_volatile_fields(tmp_path):
    rec = record({"a": 1}, seed=3, models={"chain": chain()}, rule="test")
    assert rec == record({"a": 1}, seed=3, models={"chain": chain()}, rule="test")
    assert rec["seed"] == 3 and rec["models"]["chain"] == model_hash(chain()) and rec["rule"] == "test"
    for key in STABLE:
        assert key in rec
    out = tmp_path / "t.csv"
    with provenance(rec):
        write_csv(pd.DataFrame({"x": [1.0]}), out)
    side = read_sidecar(out)
    assert {k: v for k, v in side.items() if k not in ("created_utc", "host", "argv")} == rec
    assert side["created_utc"].endswith("+00:00")


def test_sidecars_only_inside_the_context_and_never_for_a_failed_write(tmp_path):
    write_text_atomic(tmp_path / "plain.md", "x")
    assert not sidecar_path(tmp_path / "plain.md").exists()
    rec = record(None)
    with provenance(rec):
        write_text_atomic(tmp_path / "a.md", "x")
        with pytest.raises(RuntimeError), atomic_path(tmp_path / "b.csv") as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
        with provenance(None):
            write_text_atomic(tmp_path / "c.md", "x")
    assert json.loads(sidecar_path(tmp_path / "a.md").read_text())["package"] == "saem-repro"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.md", "a.md.provenance.json", "c.md", "plain.md"]


def test_aggregate_inherits_model_hashes_and_refuses_mixed_inputs(tmp_path):
    for name, digest in (("r1.csv", "aa"), ("r2.csv", "aa"), ("r3.csv", "bb")):
        with provenance(record(None, models={"chain": digest})):
            write_text_atomic(tmp_path / name, "x")
    assert input_models([tmp_path / "r1.csv", tmp_path / "r2.csv", tmp_path / "none.csv"]) == {"chain": "aa"}
    with pytest.raises(ValueError, match="r3.csv"):
        input_models([tmp_path / "r1.csv", tmp_path / "r3.csv"])


def test_provenance_line_states_commit_versions_config_seeds_models():
    rec = record({"a": 1}, seeds=[1, 0], models={"chain": "ab" * 32})
    line = format_provenance_line(rec)
    assert f"saem-repro {__version__}" in line and f"NumPy {np.__version__}" in line
    assert rec["config_hash"][:16] in line and "seeds [0, 1]" in line and "chain abababab" in line
    if rec["git_commit"]:
        assert rec["git_commit"][:12] in line


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "saem_repro", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_cli_info_prints_the_environment_record(tmp_path):
    proc = _cli("info", "--json")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == json.loads(json.dumps(environment()))
    cfg = tmp_path / "c.yaml"
    cfg.write_text("seeds: [0, 1]\n")
    proc = _cli("info", "--configfile", str(cfg))
    assert proc.returncode == 0 and config_hash({"seeds": [0, 1]}) in proc.stdout
    bad = _cli("info", "--configfile", str(tmp_path / "missing.yaml"))
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_cli_run_writes_a_sidecar_per_output(tmp_path):
    out, pol = tmp_path / "run.parquet", tmp_path / "run.policy.csv"
    proc = _cli(
        "run",
        "--env",
        "chain",
        "--m",
        "5",
        "--seed",
        "7",
        "--iterations",
        "2",
        "--out",
        str(out),
        "--policy-out",
        str(pol),
    )
    assert proc.returncode == 0, proc.stderr
    for path in (out, pol):
        side = read_sidecar(path)
        assert side["seed"] == 7
        assert side["models"] == {"chain": model_hash(chain())}
        assert side["parameters"]["m"] == 5 and side["parameters"]["iterations"] == 2
        assert side["config_hash"] == config_hash(side["parameters"])
