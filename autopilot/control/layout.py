"""Named layouts of the flat float64 vectors the compiled kernel reads and writes.

numba's compiled functions take plain arrays, not objects; each array's layout
is declared here once, as named fields with their lengths.  The kernel
indexes with the offsets (module-level integers, constants to numba), and the
Python side fills the arrays by name with :meth:`Layout.pack` — so the
builders and the kernel cannot disagree on where a value sits.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray


class Layout:
    """Fields (name, length) laid end to end in a 1-D float64 vector."""

    def __init__(self, name: str, fields: Iterable[tuple[str, int]]) -> None:
        self.name = name
        self.offset: dict[str, int] = {}
        self.length: dict[str, int] = {}
        off = 0
        for field, n in fields:
            if field in self.offset:
                raise ValueError(f"{name}: field {field!r} declared twice")
            if n < 1:
                raise ValueError(f"{name}.{field}: length must be ≥ 1, got {n}")
            self.offset[field], self.length[field] = off, n
            off += n
        #: Length of the whole vector.
        self.size = off

    def __getitem__(self, field: str) -> int:
        """The offset of ``field``."""
        return self.offset[field]

    def span(self, field: str) -> slice:
        """The slice of ``field`` in the vector."""
        o = self.offset[field]
        return slice(o, o + self.length[field])

    def pack(self, **values: ArrayLike) -> NDArray[np.float64]:
        """A vector with every field given by name (each exactly once, of its length)."""
        missing = [f for f in self.offset if f not in values]
        extra = [f for f in values if f not in self.offset]
        if missing or extra:
            raise ValueError(f"{self.name}: missing fields {missing}, unknown fields {extra}")
        v = np.empty(self.size)
        for field, value in values.items():
            arr = np.atleast_1d(np.asarray(value, dtype=np.float64))
            if arr.shape != (self.length[field],):
                raise ValueError(f"{self.name}.{field}: need {self.length[field]} value(s), "
                                 f"got shape {arr.shape}")
            v[self.span(field)] = arr
        return v
