"""File output: atomic writes, and policy tables as tidy csv.

A reader (or an interrupted workflow) never sees a partial file.

Everything the package writes goes through :func:`atomic_path`: the content is written
to a temporary file in the destination folder and moved into place with
:func:`os.replace`, which is atomic on POSIX file systems.

Provenance comes for free: inside ``with provenance(record):`` every file written through
:func:`atomic_path` (and so through every writer here) gets a sidecar
``<file>.provenance.json`` holding ``record`` plus the time of the write
(:mod:`saem_repro.provenance`). The sidecar is moved into place *before* its file, so a
results file never exists without it; the file itself is unchanged.
"""

from __future__ import annotations

import contextlib
import contextvars
import glob
import json
import os
import socket
import tempfile
from collections.abc import Iterator
from pathlib import Path

#: The provenance record attached to files written in the current context (or None).
_PROVENANCE: contextvars.ContextVar[dict | None] = contextvars.ContextVar("saem_provenance", default=None)


@contextlib.contextmanager
def provenance(record: dict | None) -> Iterator[None]:
    """Attach ``record`` (see :func:`saem_repro.provenance.record`) to every file written
    through this module inside the ``with`` block, as a ``<file>.provenance.json`` sidecar.
    ``None`` switches sidecars off inside the block."""
    token = _PROVENANCE.set(record)
    try:
        yield
    finally:
        _PROVENANCE.reset(token)


def write_provenance(path: str | os.PathLike, record: dict) -> Path:
    """Write the sidecar of ``path`` now (atomically): ``record`` plus the volatile fields."""
    from saem_repro.provenance import sidecar, sidecar_path

    dest = sidecar_path(path)
    text = json.dumps(sidecar(record), indent=2, sort_keys=False, allow_nan=True) + "\n"
    with atomic_path(dest, _sidecar=False) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return dest


@contextlib.contextmanager
def atomic_path(
    path: str | os.PathLike, suffix: str | None = None, *, _sidecar: bool = True
) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it onto ``path``.

    On any exception the temporary file is removed and ``path`` is left untouched.
    ``suffix`` defaults to the destination's suffix so that libraries which infer the
    format from the file name (matplotlib, pandas) keep working. Inside
    :func:`provenance`, the sidecar is written just before the move.

    The temporary name ``.<name>.<host>.<pid>.<random><suffix>`` says who wrote it: a
    process killed with SIGKILL cannot clean up, so the next write of the same destination
    removes the temporaries of writers on this host that no longer run.
    """
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    _remove_orphans(dest)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{dest.name}.{_HOST}.{os.getpid()}.",
        suffix=suffix if suffix is not None else dest.suffix,
        dir=dest.parent,
    )
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600 files; give the result the permissions a plain open() would.
        if tmp_path.exists():
            os.chmod(tmp_path, 0o666 & ~_umask())
        record = _PROVENANCE.get() if _sidecar else None
        if record is not None:
            write_provenance(dest, record)
        os.replace(tmp_path, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


_HOST = socket.gethostname().replace(".", "_")


def _remove_orphans(dest: Path) -> None:
    """Delete temporaries of ``dest`` left by dead writers on this host (see atomic_path)."""
    prefix = f".{dest.name}.{_HOST}."
    for stale in dest.parent.glob(glob.escape(prefix) + "*"):
        pid_text = stale.name[len(prefix) :].split(".", 1)[0]
        if not pid_text.isdigit() or int(pid_text) == os.getpid() or _alive(int(pid_text)):
            continue
        with contextlib.suppress(FileNotFoundError):
            stale.unlink()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_csv(frame, path: str | os.PathLike) -> None:
    """Write a pandas DataFrame to ``path`` as csv atomically, floats round-trippable
    (``%.17g``). A wide frame (more than :data:`WIDE_COLUMNS` columns: ``alpha.csv`` of a
    large model) whose columns are int64, float64 without NaN, or strings only is formatted
    row by row, the same bytes as pandas' ``to_csv`` in a fraction of its time."""
    with atomic_path(path) as tmp:
        if frame.shape[1] > WIDE_COLUMNS and _plain_columns(frame):
            _write_wide_csv(frame, tmp)
        else:
            frame.to_csv(tmp, index=False, float_format="%.17g")


#: Columns beyond which :func:`write_csv` formats rows itself: pandas' writer handles a
#: frame of 10^5 columns one row per chunk, about 8 us a value.
WIDE_COLUMNS = 1024


def _plain_columns(frame) -> bool:
    """Whether every column is int64, float64 without NaN, or holds strings only."""
    import numpy as np

    dtypes = frame.dtypes.to_numpy()
    floats = np.array([d == np.float64 for d in dtypes], dtype=bool)
    if np.isnan(frame.iloc[:, np.flatnonzero(floats)].to_numpy()).any():
        return False
    for j in np.flatnonzero(~floats):
        col = frame.iloc[:, j]
        if col.dtype != np.int64 and not all(isinstance(v, str) for v in col):
            return False
    return True


def _write_wide_csv(frame, tmp: Path) -> None:
    """Rows of ``frame`` (plain columns, :func:`_plain_columns`) as pandas writes them:
    the csv module's minimal quoting, ``\\n`` line ends, floats as ``%.17g`` (never
    quoted), integers and strings as themselves."""
    import numpy as np

    floats = [d == np.float64 for d in frame.dtypes]
    cells = np.empty(frame.shape, dtype=object)
    at = np.flatnonzero(floats)
    values = frame.iloc[:, at].to_numpy()
    text = np.array(list(map("%.17g".__mod__, values.ravel().tolist())), dtype=object)
    cells[:, at] = text.reshape(values.shape)
    for j in np.flatnonzero(np.logical_not(floats)):
        cells[:, j] = [_csv_field(str(v)) for v in frame.iloc[:, j]]
    lines = [",".join(_csv_field(str(c)) for c in frame.columns)]
    lines.extend(",".join(row) for row in cells.tolist())
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")


def _csv_field(text: str) -> str:
    """``text`` as a field of a csv row, quoted as the csv module quotes it in a row of
    several fields (minimal quoting, ``\\n`` line ends: pandas' ``to_csv`` writer)."""
    import csv
    import io

    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n", quoting=csv.QUOTE_MINIMAL).writerow([text, ""])
    return buf.getvalue()[:-2]


def write_table(frame, path: str | os.PathLike) -> None:
    """Write a result table atomically as parquet or csv, chosen by the suffix of ``path``.

    The one writer of learning-curve tables (``saem-repro run --out``, the workflow's
    ``run_seeds.py``). A ``.csv`` gets pandas' own float format, the shortest text that
    reads back to the same double (:func:`write_csv` instead writes 17 significant digits).

    Parameters
    ----------
    frame : pandas.DataFrame
        Written without its index.
    path : path-like
        Ending in ``.parquet`` or ``.csv``.

    Raises
    ------
    ValueError
        For any other suffix (nothing is written).
    """
    suffix = Path(path).suffix
    if suffix not in (".parquet", ".csv"):
        raise ValueError(f"{path}: expected a .parquet or .csv file")
    with atomic_path(path) as tmp:
        if suffix == ".parquet":
            frame.to_parquet(tmp, index=False)
        else:
            frame.to_csv(tmp, index=False)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def write_policy_csv(model, policy, path) -> None:
    """A policy table as tidy csv: input (state or observation name), action, probability.

    Parameters
    ----------
    model : TabularModel
        Supplies the input and action names.
    policy : numpy.ndarray, shape (model.n_policy_inputs, model.n_actions)
    path : path-like
        Written atomically, floats with 17 significant digits (exact round trip).
    """
    import pandas as pd

    inputs = model.observation_names if model.is_pomdp else model.state_names
    frame = pd.DataFrame(
        [(x, u, float(policy[i, j])) for i, x in enumerate(inputs) for j, u in enumerate(model.action_names)],
        columns=["input", "action", "probability"],
    )
    write_csv(frame, path)


def read_policy_csv(model, path):
    """Inverse of :func:`write_policy_csv` for the same model (validates names and numbers).

    Returns the policy table, shape ``(model.n_policy_inputs, model.n_actions)``. Raises
    :class:`~saem_repro.errors.PolicyError` naming the file (and line) for a table that does
    not fit the model; the caller checks the rows (:func:`saem_repro.policies.tabular.check_policy`).
    """
    import numpy as np
    import pandas as pd

    from saem_repro.errors import PolicyError

    try:
        frame = pd.read_csv(path, dtype={"input": str, "action": str})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise PolicyError(f"{path}: not a policy csv ({' '.join(str(exc).split())})") from None
    missing = [c for c in ("input", "action", "probability") if c not in frame.columns]
    if missing:
        raise PolicyError(
            f"{path}: missing column(s) {', '.join(missing)} (expected input, action, probability)"
        )
    inputs = list(model.observation_names if model.is_pomdp else model.state_names)
    actions = list(model.action_names)
    probability = pd.to_numeric(frame["probability"], errors="coerce").to_numpy(dtype=np.float64)
    policy = np.full((len(inputs), len(actions)), np.nan)
    for line, (x, u, prob) in enumerate(zip(frame["input"], frame["action"], probability), start=2):
        if x not in inputs or u not in actions:
            raise PolicyError(f"{path}:{line}: unknown input/action {x!r}/{u!r} for model {model.name}")
        if not np.isfinite(prob):
            raise PolicyError(
                f"{path}:{line}: probability {frame['probability'].iloc[line - 2]!r} is not a finite number"
            )
        policy[inputs.index(x), actions.index(u)] = prob
    if np.isnan(policy).any():
        i, j = (int(k) for k in np.argwhere(np.isnan(policy))[0])
        raise PolicyError(
            f"{path}: policy table is incomplete for model {model.name} (no row for {inputs[i]!r}/{actions[j]!r})"
        )
    return policy
