"""Reading NPZ files so that the file is closed whatever happens: :func:`open_npz`.

``numpy.load(path)`` opens the file itself and, when the file is not a readable zip (truncated, not an NPZ),
raises without closing it; the open file then surfaces later as a ``ResourceWarning`` ("unclosed file") in
whatever runs next. Opening the file first and handing numpy the file object closes it on every path.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np


@contextlib.contextmanager
def open_npz(path: str | Path) -> Iterator[Any]:
    """``with open_npz(path) as z:`` — ``np.load(path, allow_pickle=False)`` whose file is always closed."""
    with open(path, "rb") as fh, np.load(fh, allow_pickle=False) as z:
        yield z
