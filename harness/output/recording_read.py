"""Read a recording written by `unimoto.harness.output.recording` back, with Rerun's own reader.

`rerun.chunk.RrdReader` (rerun-sdk 0.41) streams the chunks of a file; each
chunk converts to a pyarrow RecordBatch. That needs no extra beyond rerun-sdk
itself (pyarrow is one of its dependencies). Metrics are never computed from
here: this is for `unimoto inspect` and for tests of the recording.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from unimoto.harness.output.recording import TIMELINE
from unimoto.harness.output.rerun_sdk import Chunk, RrdReader
from unimoto.models.errors import ScenarioError


@dataclass(frozen=True)
class RrdSummary:
    """What a recording holds.

    application_id: the recording's application id.
    rows: entity path -> number of temporal rows (0 for an entity with static data only).
    static: entity paths that hold static data (geometry, styles, documents).
    time_range: (first, last) sim_time [s], or None when nothing is on the timeline.
    has_blueprint: True when the file stores a (default) blueprint.
    """

    application_id: str
    rows: dict[str, int]
    static: frozenset[str]
    time_range: tuple[float, float] | None
    has_blueprint: bool


def _open(path: Path) -> RrdReader:
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"{path}: no such file")
    try:
        with warnings.catch_warnings():
            # A file without footer (a crashed writer) is read by a whole-file scan, with a
            # RerunWarning; a damaged one then fails below with a readable message.
            warnings.simplefilter("ignore")
            reader = RrdReader(path)
        if not reader.recordings():
            raise ScenarioError(f"{path}: no recording in the file")
    except ScenarioError:
        raise
    except Exception as exc:  # the reader raises plain errors on a damaged file
        raise ScenarioError(f"{path}: not a readable .rrd ({exc})") from exc
    return reader


def _chunks(reader: RrdReader, entity: str | None = None) -> list[Chunk]:
    stream = reader.stream()
    if entity is not None:
        stream = stream.filter(content=entity)
    try:
        return stream.to_chunks()
    except Exception as exc:
        raise ScenarioError(f"{reader.path}: not a readable .rrd ({exc})") from exc


def _seconds(col: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """A sim_time column (duration[ns]) as float64 seconds."""
    ns = np.asarray(col.cast(pa.int64()).to_numpy(zero_copy_only=False), dtype=np.int64)
    return ns.astype(np.float64) * 1e-9


def summarize(path: Path) -> RrdSummary:
    """Entities with their row counts, the sim_time range, and whether a blueprint is stored."""
    reader = _open(path)
    rows: dict[str, int] = {}
    static: set[str] = set()
    lo, hi = np.inf, -np.inf
    for c in _chunks(reader):
        rows.setdefault(c.entity_path, 0)
        if c.is_static:
            static.add(c.entity_path)
        else:
            rows[c.entity_path] += c.num_rows
        if not c.is_static and TIMELINE in c.timeline_names and c.num_rows:
            s = _seconds(c.to_record_batch().column(TIMELINE))
            lo, hi = min(lo, float(s.min())), max(hi, float(s.max()))
    return RrdSummary(
        application_id=reader.recordings()[0].application_id,
        rows=dict(sorted(rows.items())),
        static=frozenset(static),
        time_range=(lo, hi) if lo <= hi else None,
        has_blueprint=bool(reader.blueprints()),
    )


def read_column(path: Path, entity: str, component: str) -> tuple[np.ndarray, np.ndarray]:
    """One component of one entity over sim_time, sorted by time.

    component: Rerun's identifier, e.g. "Points2D:positions" or "Scalars:scalars".
    Returns (t (R,) [s], values (R x ...)) for the R temporal rows with one instance each:
    Scalars give (R,), Points2D positions (R x 2) (float32 as stored), Transform3D
    translations (R x 3). Static rows are not returned (use `read_static`).
    """
    reader = _open(path)
    times: list[np.ndarray] = []
    values: list[np.ndarray] = []
    for c in _chunks(reader, entity):
        if c.entity_path != entity or c.is_static or TIMELINE not in c.timeline_names:
            continue
        rb = c.to_record_batch()
        if component not in rb.schema.names:
            continue
        times.append(_seconds(rb.column(TIMELINE)))
        values.append(_rows(rb.column(component), c.num_rows))
    if not values:
        raise ScenarioError(f"{Path(path)}: no column {component!r} at {entity!r}")
    t = np.concatenate(times)
    v = np.concatenate(values)
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _static_cell(path: Path, entity: str, component: str) -> pa.Array:
    """The instances of a static component (the last static row written)."""
    reader = _open(path)
    for c in _chunks(reader, entity):
        if c.entity_path != entity or not c.is_static:
            continue
        rb = c.to_record_batch()
        if component in rb.schema.names:
            cell: pa.Array = rb.column(component)[rb.num_rows - 1].values
            return cell
    raise ScenarioError(f"{Path(path)}: no static {component!r} at {entity!r}")


def read_static(path: Path, entity: str, component: str) -> np.ndarray:
    """A static numeric component of one entity as numpy (K x d) for its K instances."""
    return _flatten(_static_cell(path, entity, component))


def read_text(path: Path, entity: str) -> str:
    """The text of a TextDocument entity (e.g. /docs/metrics)."""
    cell = _static_cell(path, entity, "TextDocument:text")
    return str(cell[0].as_py())


def _flatten(arr: pa.Array) -> np.ndarray:
    """Nested fixed-size lists (K x d) of numbers to numpy (K x d), or (K,) for plain numbers."""
    shape: list[int] = [len(arr)]
    while pa.types.is_fixed_size_list(arr.type):
        shape.append(arr.type.list_size)
        arr = arr.flatten()
    return np.asarray(arr.to_numpy(zero_copy_only=False)).reshape(shape)


def _rows(col: pa.Array, num_rows: int) -> np.ndarray:
    """A list<...> component column with one instance per row to (R, ...)."""
    inner = col.flatten()  # list<T> -> T, one per row when each row has one instance
    if len(inner) != num_rows:
        raise ScenarioError(f"expected one instance per row, got {len(inner)} for {num_rows} rows")
    return _flatten(inner)
