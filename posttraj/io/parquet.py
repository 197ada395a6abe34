"""Parquet reading and writing with units and frames in the Arrow field metadata.

Files are written to a temporary name in the same folder and then renamed, so a
killed process leaves either the old file or the new one, never half of one.
See ``docs/FORMATS.md`` for the columns.
"""

from __future__ import annotations

import json

from posttraj.io.atomic import write_bytes

META_KEY = b"posttraj"


def build_table(columns: dict, units: dict | None = None, meta: dict | None = None):
    """Arrow table of ``columns`` (name -> 1-D array, equal lengths) with ``units`` in the
    field metadata (``{"unit": "m", "frame": "N", ...}``) and ``meta`` as JSON under the
    file metadata key ``posttraj``."""
    import pyarrow as pa

    units = units or {}
    fields, arrays = [], []
    for name, values in columns.items():
        arr = values if isinstance(values, pa.Array | pa.ChunkedArray) else pa.array(values)
        md = {k.encode(): str(v).encode() for k, v in units.get(name, {}).items()}
        fields.append(pa.field(name, arr.type, metadata=md or None))
        arrays.append(arr)
    schema = pa.schema(fields, metadata={META_KEY: json.dumps(meta or {}, sort_keys=True).encode()})
    return pa.Table.from_arrays(arrays, schema=schema)


def encode_table(
    columns: dict,
    units: dict | None = None,
    meta: dict | None = None,
    compression_level: int | None = None,
) -> bytes:
    """Parquet file bytes: zstd, no dictionary, byte-stream-split floats (LIBRARIES.md:
    3x the write speed of the defaults and 0.64x the raw size).  ``compression_level``:
    zstd's level (None: Arrow's default, 1; the campaign's coarse trajectories use 3,
    1.8 % smaller for ~18 % more encoding time)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = build_table(columns, units, meta)
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, **write_options(table.schema, compression_level))
    return sink.getvalue().to_pybytes()


def write_options(schema, compression_level: int | None = None) -> dict:
    """The ``pyarrow.parquet`` writer options of :func:`encode_table` for ``schema``
    (also for a ``ParquetWriter`` writing a file one row group at a time)."""
    import pyarrow as pa

    floats = [f.name for f in schema if pa.types.is_floating(f.type)]
    return {
        "compression": "zstd",
        "compression_level": compression_level,
        "use_dictionary": False,
        "column_encoding": {c: "BYTE_STREAM_SPLIT" for c in floats} or None,
    }


def write_table(path, columns: dict, units: dict | None = None, meta: dict | None = None) -> None:
    """Write ``columns`` to a parquet file at ``path`` atomically (see :func:`build_table`)."""
    write_bytes(path, encode_table(columns, units, meta))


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
