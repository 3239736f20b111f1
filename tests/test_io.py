"""Atomic writes (saem_repro.io): temporaries of writers killed with SIGKILL are removed by
the next write of the same file; those of live writers and of other files are not."""

from __future__ import annotations

import os
import signal
import subprocess
import sys

import pandas as pd
import pytest

from saem_repro.io import _HOST, provenance, write_csv, write_table


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    return proc.pid


def test_next_write_removes_temporaries_of_dead_writers_only(tmp_path):
    dead, live = _dead_pid(), os.getppid()
    orphan = tmp_path / f".t.csv.{_HOST}.{dead}.abc123.csv"
    in_flight = tmp_path / f".t.csv.{_HOST}.{live}.def456.csv"
    other_host = tmp_path / f".t.csv.elsewhere.{dead}.ghi789.csv"
    other_file = tmp_path / f".u.csv.{_HOST}.{dead}.jkl012.csv"
    for p in (orphan, in_flight, other_host, other_file):
        p.write_text("partial")
    write_csv(pd.DataFrame({"x": [1]}), tmp_path / "t.csv")
    assert not orphan.exists()
    assert in_flight.exists() and other_host.exists() and other_file.exists()
    assert pd.read_csv(tmp_path / "t.csv")["x"].tolist() == [1]


def test_a_sigkilled_writer_leaves_only_its_temporary_behind(tmp_path):
    dest = tmp_path / "big.csv"
    code = (
        "import sys, time\n"
        "from saem_repro.io import atomic_path\n"
        "with atomic_path(sys.argv[1]) as tmp:\n"
        "    tmp.write_text('half')\n"
        "    print('writing', flush=True)\n"
        "    time.sleep(60)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", code, str(dest)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "writing"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    left = [p.name for p in tmp_path.iterdir()]
    assert not dest.exists() and len(left) == 1 and left[0].startswith(f".big.csv.{_HOST}.{proc.pid}.")
    write_csv(pd.DataFrame({"x": [2]}), dest)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.csv"]


def test_write_table_writes_what_pandas_writes_by_suffix(tmp_path):
    """The one table writer (CLI ``run --out``, the workflow's run_seeds.py): the bytes of
    pandas' own ``to_parquet`` / ``to_csv`` without index, moved into place atomically."""
    frame = pd.DataFrame({"iteration": [0, 1], "value": [0.1 + 0.2, 1 / 3], "env": ["chain", "chain"]})
    for suffix, write in ((".parquet", frame.to_parquet), (".csv", frame.to_csv)):
        write(tmp_path / f"direct{suffix}", index=False)
        with provenance({"who": "test"}):
            write_table(frame, tmp_path / "sub" / f"table{suffix}")
        assert (tmp_path / "sub" / f"table{suffix}").read_bytes() == (
            tmp_path / f"direct{suffix}"
        ).read_bytes()
        assert (tmp_path / "sub" / f"table{suffix}.provenance.json").is_file()
    assert pd.read_csv(tmp_path / "sub" / "table.csv")["value"].tolist() == frame["value"].tolist()
    with pytest.raises(ValueError, match=r"expected a \.parquet or \.csv file"):
        write_table(frame, tmp_path / "table.tsv")
    assert not (tmp_path / "table.tsv").exists()


@pytest.mark.parametrize("with_nan", [False, True])
def test_write_csv_of_a_wide_frame_is_what_pandas_writes(tmp_path, monkeypatch, with_nan):
    """A frame wider than WIDE_COLUMNS (an alpha.csv of a large model) takes the row
    formatter: the same bytes as pandas' to_csv, including quoted names, -0.0, inf and
    subnormals; a NaN sends it back to pandas (whose empty field it then writes)."""
    import numpy as np

    from saem_repro.io import WIDE_COLUMNS

    rng = np.random.default_rng(0)
    values = rng.normal(size=(8, WIDE_COLUMNS + 5)) * 10.0 ** rng.integers(
        -20, 20, size=(8, WIDE_COLUMNS + 5)
    )
    values[0, :4] = [-0.0, np.inf, 5e-324, 1e300]
    if with_nan:
        values[1, 2] = np.nan
    frame = pd.DataFrame(values, columns=[f"s:{i}" for i in range(values.shape[1])])
    frame.insert(0, "name", ['a,"b"', "", " c ", "d\ne", "e\rf", "'g'", "plain", 'x"y'])
    frame.insert(0, "action", np.arange(8, dtype=np.int64) - 3)
    frame.insert(5, 'odd, "label"', np.arange(8, dtype=np.int64))
    to_csv = pd.DataFrame.to_csv
    if not with_nan:  # the row formatter, not pandas, writes it
        monkeypatch.setattr(pd.DataFrame, "to_csv", None)
    write_csv(frame, tmp_path / "wide.csv")
    to_csv(frame, tmp_path / "ref.csv", index=False, float_format="%.17g")
    assert (tmp_path / "wide.csv").read_bytes() == (tmp_path / "ref.csv").read_bytes()
