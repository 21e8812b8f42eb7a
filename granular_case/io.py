"""Writing the pipeline's files: one JSON cleaner, one atomic write (every stage uses these).

* :func:`jsonable`: a mapping of numpy scalars, tuples and floats made plain JSON values (numpy
  scalars -> Python numbers, tuples -> lists); non-finite floats -> ``null`` (strict JSON) unless
  ``nonfinite="keep"`` (Python's ``json`` writes them as ``NaN``/``Infinity`` and reads them back).
* :func:`atomic_write`: a file written whole or not at all: written under ``<name>.partial`` in the
  same directory, then renamed over ``path`` (``os.replace``, atomic on POSIX); on an error the
  partial file is removed. Readers skip ``*.partial`` files (docs/contracts.md), so a killed writer
  never leaves a half-written file under the final name.
* :func:`write_json`: both, with ``indent=2`` and a final newline.
* :func:`write_table_csv`: a table of columns as CSV, byte for byte what pandas'
  ``DataFrame.to_csv(index=False, float_format=...)`` writes, without importing pandas (the field
  tables of :mod:`coarsegrain`, the profiles of :mod:`continuum`).
"""

from __future__ import annotations

import csv
import gzip
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

PARTIAL_SUFFIX = ".partial"


def jsonable(x: Any, *, nonfinite: str = "null") -> Any:
    """``x`` with numpy scalars as Python numbers and tuples as lists, recursively; non-finite
    floats become None (``nonfinite="null"``) or stay (``"keep"``)."""
    if nonfinite not in ("null", "keep"):
        raise ValueError(f"jsonable: nonfinite = {nonfinite!r}: must be 'null' or 'keep'")
    return _jsonable(x, nonfinite == "null")


def _jsonable(x: Any, drop: bool) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v, drop) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v, drop) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if drop and isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def partial_path(path: str | Path) -> Path:
    """The name a file is written under before it is complete (``<name>.partial``)."""
    path = Path(path)
    return path.with_name(path.name + PARTIAL_SUFFIX)


def atomic_write(path: str | Path, write: Callable[[IO], Any], *, binary: bool = False,
                 gzip_level: int | None = None) -> Path:
    """Write ``path`` whole or not at all: ``write(file)`` fills ``<name>.partial`` (opened in text
    mode, or binary; gzip-compressed at ``gzip_level`` if given), which is then renamed over
    ``path``; the directory is created if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = partial_path(path)
    mode = "wb" if binary else "w"
    try:
        if gzip_level is None:
            fh = open(tmp, mode)
        else:
            fh = gzip.open(tmp, mode if binary else "wt", compresslevel=gzip_level)
        with fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text(path: str | Path, text: str) -> Path:
    """:func:`atomic_write` of a string."""
    return atomic_write(path, lambda fh: fh.write(text))


def write_json(path: str | Path, data: Any, *, nonfinite: str = "null") -> Path:
    """``data`` (made :func:`jsonable`) as indented JSON with a final newline, atomically."""
    return write_text(path, json.dumps(jsonable(data, nonfinite=nonfinite), indent=2) + "\n")


def write_table_csv(f: IO, columns, float_format: str) -> None:
    """Write ``columns`` (name -> 1D array, or a DataFrame) to the text file ``f`` as CSV: a
    header line, then one line per row; floats as ``float_format % x`` (e.g. ``"%.10g"``), NaN as
    an empty field, other values as ``str`` (byte for byte what ``DataFrame.to_csv(f,
    index=False, float_format=float_format)`` writes: tests/test_coarsegrain.py,
    tests/test_continuum_steady.py)."""
    names = list(columns)
    text = []
    for name in names:
        col = np.asarray(columns[name])
        if col.dtype.kind == "f":
            text.append(["" if x != x else float_format % x for x in col.tolist()])
        else:
            text.append([str(x) for x in col.tolist()])
    writer = csv.writer(f, lineterminator="\n")
    writer.writerow(names)
    writer.writerows(zip(*text, strict=True))
