"""Read a `.rrd` back into per-entity columns (for tests and quick inspection).

data = read_rrd("run.rrd")
data["plots/lateral_offset"].columns["Scalars:scalars"]   # one list of values per row
data["plots/lateral_offset"].times("sim_time")            # (rows,) seconds
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import pyarrow as pa
from rerun.chunk import RrdReader

ROW_ID = "rerun.controls.RowId"


@dataclass
class EntityData:
    """One entity's rows: static components (last value) and temporal columns, the temporal
    rows concatenated over chunks in logging order."""

    static: dict[str, list] = field(default_factory=dict)
    columns: dict[str, list] = field(default_factory=dict)
    timelines: set[str] = field(default_factory=set)

    @property
    def rows(self) -> int:
        return len(next(iter(self.columns.values()), []))

    def times(self, timeline: str) -> np.ndarray:
        """A timeline's values per row: seconds for durations, integers for sequences."""
        return np.asarray(self.columns[timeline])


def read_rrd(path: str | os.PathLike) -> dict[str, EntityData]:
    """Every entity of the recording in `path` (entity paths without the leading '/')."""
    temporal: dict[str, list[tuple[bytes, dict]]] = {}
    out: dict[str, EntityData] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        entity = chunk.entity_path.lstrip("/")
        data = out.setdefault(entity, EntityData())
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if chunk.is_static:
            for name in names:
                if name != ROW_ID:
                    data.static[name] = batch.column(name).to_pylist()
            continue
        data.timelines.update(chunk.timeline_names)
        cols = {name: _values(batch.column(name)) for name in names if name != ROW_ID}
        row_ids = [bytes(r) for r in batch.column(ROW_ID).to_pylist()]
        temporal.setdefault(entity, []).extend(
            (rid, {name: values[i] for name, values in cols.items()})
            for i, rid in enumerate(row_ids)
        )
    for entity, rows in temporal.items():
        rows.sort(key=lambda r: r[0])
        names = sorted({name for _, row in rows for name in row})
        out[entity].columns = {name: [row.get(name) for _, row in rows] for name in names}
    return out


def _values(column: pa.Array) -> list:
    if pa.types.is_duration(column.type):
        scale = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}[column.type.unit]
        return (column.cast(pa.int64()).to_numpy(zero_copy_only=False) * scale).tolist()
    return column.to_pylist()
