"""File output: atomic writes, and policy tables as tidy csv.

A reader (or an interrupted workflow) never sees a partial file.

Everything the package writes goes through :func:`atomic_path`: the content is written
to a temporary file in the destination folder and moved into place with
:func:`os.replace`, which is atomic on POSIX file systems.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it onto ``path``.

    On any exception the temporary file is removed and ``path`` is left untouched.
    ``suffix`` defaults to the destination's suffix so that libraries which infer the
    format from the file name (matplotlib, pandas) keep working.
    """
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(
        prefix=f".{dest.name}.", suffix=suffix if suffix is not None else dest.suffix, dir=dest.parent
    )
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates 0600 files; give the result the permissions a plain open() would.
        if tmp_path.exists():
            os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_csv(frame, path: str | os.PathLike) -> None:
    """Write a pandas DataFrame to ``path`` as csv atomically, floats round-trippable."""
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, index=False, float_format="%.17g")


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
