"""Array helpers shared by the models and the controllers: sizes read off array
attributes (the ``n_*`` properties; sizes are never stored twice) and the first entry a
validation check rejects (errors name one index)."""

from __future__ import annotations

import numpy as np


def first_index(mask: np.ndarray) -> tuple[int, ...] | None:
    """The first index (C order) where ``mask`` is true, as Python ints; None if nowhere."""
    hits = np.argwhere(mask)
    return tuple(int(i) for i in hits[0]) if hits.size else None


def reject_first(mask: np.ndarray, error) -> None:
    """Raise ``error(index)`` for the first index where ``mask`` is true (if any)."""
    idx = first_index(mask)
    if idx is not None:
        raise error(idx)


def axis_length(array: str, axis: int, doc: str) -> property:
    """A read-only ``int`` property: ``getattr(self, array).shape[axis]``.

    Parameters
    ----------
    array : str
        Name of the attribute holding the array.
    axis : int
        The axis whose length is returned.
    doc : str
        The property's docstring.
    """

    def length(self) -> int:
        return getattr(self, array).shape[axis]

    return property(length, doc=doc)
