"""Parquet reading and writing with units and frames in the Arrow field metadata.

Files are written to a temporary name in the same folder and then renamed, so a
killed process leaves either the old file or the new one, never half of one.
See ``docs/FORMATS.md`` for the columns.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np

META_KEY = b"posttraj"


def _atomic_write_table(table, path: Path) -> None:
    import pyarrow.parquet as pq

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        float_cols = [f.name for f in table.schema if str(f.type) in ("double", "float")]
        pq.write_table(
            table,
            tmp,
            compression="zstd",
            use_dictionary=False,
            column_encoding={c: "BYTE_STREAM_SPLIT" for c in float_cols} or None,
        )
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_table(
    path,
    columns: dict[str, np.ndarray],
    units: dict[str, dict[str, str]] | None = None,
    meta: dict | None = None,
) -> None:
    """Write ``columns`` (name -> 1-D array, equal lengths) to ``path`` atomically.

    ``units`` maps a column name to its field metadata, e.g.
    ``{"unit": "m", "frame": "N", "description": "..."}``; ``meta`` is stored as
    JSON under the file metadata key ``posttraj``.
    """
    import pyarrow as pa

    units = units or {}
    fields, arrays = [], []
    for name, values in columns.items():
        arr = pa.array(values)
        md = {k.encode(): str(v).encode() for k, v in units.get(name, {}).items()}
        fields.append(pa.field(name, arr.type, metadata=md or None))
        arrays.append(arr)
    schema = pa.schema(fields, metadata={META_KEY: json.dumps(meta or {}).encode()})
    table = pa.Table.from_arrays(arrays, schema=schema)
    _atomic_write_table(table, Path(path))


def read_meta(path) -> dict:
    """File-level ``posttraj`` metadata of a parquet file written by :func:`write_table`."""
    import pyarrow.parquet as pq

    md = pq.read_schema(path).metadata or {}
    return json.loads(md.get(META_KEY, b"{}"))


def read_units(path) -> dict[str, dict[str, str]]:
    """Field metadata (unit, frame, description) of every column."""
    import pyarrow.parquet as pq

    out = {}
    for f in pq.read_schema(path):
        out[f.name] = {k.decode(): v.decode() for k, v in (f.metadata or {}).items()}
    return out


def read_trajectory(path):
    """Return ``(DataFrame, meta)`` for a ``trajectory.parquet`` file."""
    import pandas as pd

    return pd.read_parquet(path), read_meta(path)
