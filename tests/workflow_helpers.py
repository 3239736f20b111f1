"""Shared helpers of the workflow-level tests (determinism, soak, SLURM): run the quick
configuration in a temporary copy of the workflow and reduce its results to bytes.

The result tables compared are every ``.csv`` and ``.parquet`` under ``results/`` and the
text reports (``theorem1.md``, ``theorem1.tex``, ``summary.md``). The one legitimately
volatile quantity in them is wall time (the ``wall_time_s`` column of the run tables and
whatever the aggregates derive from it): tables with such a column are compared after
dropping it, all others byte for byte as written. Provenance sidecars hold timestamps and
are compared separately, on their stable fields.
"""

from __future__ import annotations

import io
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[1]
WORKFLOW_FILES = ["Snakefile", "config", "workflow", "profiles"]
QUICK = "config/test/quick.yaml"
#: Fields of a provenance sidecar that differ between two writes of the same result.
VOLATILE_SIDECAR_FIELDS = ("created_utc", "host", "argv")


def copy_workflow(dest: Path) -> Path:
    """The repository's workflow files (not its results) copied into ``dest``."""
    dest.mkdir(parents=True, exist_ok=True)
    for name in WORKFLOW_FILES:
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, dest / name, ignore=shutil.ignore_patterns(".snakemake", "__pycache__"))
        else:
            shutil.copy2(src, dest / name)
    return dest


def snakemake(workdir: Path, *args: str, timeout: float = 1200, env=None) -> subprocess.CompletedProcess:
    """``python -m snakemake ARGS`` in ``workdir`` with this interpreter.

    ``timeout`` only guards against a hung run: a quick run with one job per seed takes
    about 270 s on a loaded 2-core machine, so a tight limit fails correct runs."""
    return subprocess.run(
        [sys.executable, "-m", "snakemake", *args],
        cwd=workdir,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def start_quick_workflow(workdir: Path) -> subprocess.Popen:
    """``snakemake --cores 2 --configfile config/test/quick.yaml`` started in ``workdir`` in its
    own session (so the test can kill the whole process group), output discarded."""
    return subprocess.Popen(
        [sys.executable, "-m", "snakemake", "--cores", "2", "--configfile", QUICK],
        cwd=workdir,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def _is_table(path: Path) -> bool:
    return path.suffix in (".csv", ".parquet") or path.name in ("theorem1.md", "theorem1.tex", "summary.md")


def result_tables(workdir: Path) -> dict[str, bytes]:
    """``{path relative to workdir: comparable bytes}`` for every result table.

    The ``run`` jobs' batch folders (``runs/<env>/m<m>/batch<k>/``) are Snakemake
    ``temp()`` intermediates, not results: ``gather_runs`` copies them byte for byte into
    the per-seed tables, and Snakemake deletes them after that job -- unless the scheduler
    itself is killed (SIGKILL) between the two, in which case they stay behind.
    """
    out = {}
    for path in sorted((workdir / "results").rglob("*")):
        if not path.is_file() or not _is_table(path) or path.name.startswith("."):
            continue
        if _in_batch_folder(path.relative_to(workdir)):
            continue
        rel = str(path.relative_to(workdir))
        if path.suffix == ".parquet":
            frame = pd.read_parquet(path)
        elif path.suffix == ".csv":
            frame = pd.read_csv(path)
        else:
            out[rel] = path.read_bytes()
            continue
        volatile = [c for c in frame.columns if "wall" in c]
        if path.suffix == ".csv" and not volatile:
            out[rel] = path.read_bytes()
            continue
        buf = io.StringIO()
        frame.drop(columns=volatile).to_csv(buf, index=False, float_format="%.17g")
        out[rel] = buf.getvalue().encode()
    return out


def stable_sidecars(workdir: Path) -> dict[str, dict]:
    """``{path: sidecar without its volatile fields}`` for every provenance sidecar."""
    out = {}
    for path in sorted(workdir.rglob("*.provenance.json")):
        rec = json.loads(path.read_text())
        out[str(path.relative_to(workdir))] = {
            k: v for k, v in rec.items() if k not in VOLATILE_SIDECAR_FIELDS
        }
    return out


def _in_batch_folder(rel: Path) -> bool:
    """Whether ``rel`` lies in a ``run`` job's ``batch<k>`` folder."""
    return any(part.startswith("batch") and part[5:].isdigit() for part in rel.parts)


def partial_files(workdir: Path) -> list[str]:
    """Temporary files of the atomic writers (``.<name>.<random><suffix>``) left anywhere
    outside Snakemake's own bookkeeping folder."""
    return sorted(
        str(p.relative_to(workdir))
        for p in workdir.rglob(".*")
        if p.is_file()
        and ".snakemake" not in p.relative_to(workdir).parts
        # Snakemake's own marker in a complete directory() output (a batch folder that a
        # SIGKILL of the scheduler kept from its temp() clean-up, see result_tables)
        and p.name != ".snakemake_timestamp"
    )


def assert_same_tables(got: dict[str, bytes], want: dict[str, bytes]) -> None:
    """Same set of tables, each byte-identical; the message names the differing files."""
    assert sorted(got) == sorted(want), sorted(set(got) ^ set(want))
    differing = [name for name in want if got[name] != want[name]]
    assert not differing, f"tables differ: {differing}"
