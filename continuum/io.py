"""Profile tables: CSV (one row per node, the field-table columns) and a JSON of the same stem.

The CSV is written without pandas (:func:`granular_case.io.write_table_csv`, byte for byte
pandas' ``to_csv(index=False, float_format=FLOAT_FORMAT)``), whole or not at all (``atomic_write``).

The JSON is ``{"case": ..., "model": {...}, "solver": {...}, "units": "..."}`` (docs/contracts.md,
"Field table"). Non-finite values (xi = inf at mu = mu_s, I = inf at a free surface that still
flows) are written as ``inf`` and read back as such by pandas; in the JSON as ``Infinity``
(:func:`granular_case.io.write_json` with ``nonfinite="keep"``), which Python's json reads back.
"""

from __future__ import annotations

import json
from pathlib import Path

from continuum.steady import Profile
from granular_case.io import atomic_write, write_json, write_table_csv

FLOAT_FORMAT = "%.12g"  # a profile's numbers: 12 significant digits


def metadata_path(path: str | Path) -> Path:
    """The JSON beside a CSV table: same stem, suffix .json."""
    return Path(path).with_suffix(".json")


def write_profile(profile: Profile, path: str | Path) -> None:
    """Write ``profile.columns`` to ``path`` (CSV) and ``profile.meta`` beside it (JSON)."""
    path = Path(path)
    atomic_write(path, lambda f: write_table_csv(f, profile.columns, FLOAT_FORMAT))
    write_json(metadata_path(path), profile.meta, nonfinite="keep")


def read_profile(path: str | Path) -> Profile:
    """Read a profile written by :func:`write_profile`."""
    import pandas as pd

    path = Path(path)
    table = pd.read_csv(path)
    return Profile(columns={name: table[name].to_numpy() for name in table.columns},
                   meta=json.loads(metadata_path(path).read_text()))
