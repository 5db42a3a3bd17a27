"""Streamed records: a run's signals written to Parquet in chunks while it runs, read back in chunks.

A streamed run folder holds ``record.parquet`` (the signals of :data:`~aeromanip.experiment.records.SIGNALS`,
one row per sample, one row group per chunk the runner flushed) and ``meta.json`` (the
:class:`~aeromanip.experiment.records.RunMeta`). A scalar signal is a column of its type (``float64``,
``bool``, or a dictionary-encoded string for the loop statuses); a signal of width w a
``fixed_size_list<float64>[w]`` column. Values round-trip bit for bit (NaN included).

Writing: :class:`ParquetSink` appends one row group per :meth:`~ParquetSink.write`; the runner keeps one
chunk of buffers, so its memory does not grow with the run's length. :func:`encode_record` gives a whole
in-memory record as the bytes of one such file (one row group), for a process that ships records
elsewhere (a campaign worker). Reading: :class:`RecordFile` gives
the chunks one at a time (:meth:`~RecordFile.chunks`), one column (:meth:`~RecordFile.column`) or the
whole :class:`~aeromanip.experiment.records.Record` (:meth:`~RecordFile.load`).
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from aeromanip.experiment.records import Record, RunMeta
from aeromanip.experiment.status import ExitStatus

__all__ = [
    "RECORD_FILE",
    "META_FILE",
    "COMPRESSION",
    "COMPRESSION_LEVEL",
    "ParquetSink",
    "RecordFile",
    "encode_record",
    "is_streamed",
]

#: File names inside a run folder.
RECORD_FILE, META_FILE = "record.parquet", "meta.json"
#: Parquet compression codec of the signal columns and its level (see docs/decisions/0025-streamed-records.md
#: and 0028-campaign-overhead.md: zstd level 1 is as small as the default level 3 and faster).
COMPRESSION, COMPRESSION_LEVEL = "zstd", 1
#: Codecs that take a level.
_LEVELLED = frozenset({"zstd", "gzip", "brotli"})
_FORMAT_KEY, _FORMAT_VERSION = b"aeromanip.record", b"1"
_STATUS_DTYPE = "<U32"


def _arrow_type(a: np.ndarray) -> pa.DataType:
    """The column type of buffer ``a`` (time first): see the module docstring."""
    if a.dtype.kind == "U":
        value = pa.dictionary(pa.int32(), pa.string())
    elif a.dtype.kind == "b":
        value = pa.bool_()
    else:
        value = pa.float64()
    if a.ndim == 1:
        return value
    if a.ndim != 2:
        raise ValueError(f"a signal has one axis after time at most, got shape {a.shape}")
    return pa.list_(value, a.shape[1])


def _column(a: np.ndarray, kind: pa.DataType) -> pa.Array:
    if pa.types.is_fixed_size_list(kind):
        return pa.FixedSizeListArray.from_arrays(pa.array(a.reshape(-1)), a.shape[1])
    if pa.types.is_dictionary(kind):
        return pa.array(a, pa.string()).dictionary_encode()
    return pa.array(a)


def _schema(template: Mapping[str, np.ndarray]) -> pa.Schema:
    fields = [pa.field(k, _arrow_type(a), nullable=False) for k, a in template.items()]
    return pa.schema(fields, metadata={_FORMAT_KEY: _FORMAT_VERSION})


def _writer_options(schema: pa.Schema, compression: str) -> dict:
    """Keyword arguments of :class:`pyarrow.parquet.ParquetWriter` for ``schema`` with ``compression``."""
    return {
        "compression": compression,
        "compression_level": COMPRESSION_LEVEL if compression in _LEVELLED else None,
        # Dictionary encoding for the status strings only: on float columns it costs 5x the write time.
        "use_dictionary": [f.name for f in schema if pa.types.is_dictionary(f.type)],
        # Nothing reads the min / max statistics (no predicate push-down on records); they cost 15 %
        # of a record's write time.
        "write_statistics": False,
    }


def _table(buffers: Mapping[str, np.ndarray], schema: pa.Schema, rows: int) -> pa.Table:
    cols = [_column(buffers[f.name][:rows], f.type) for f in schema]
    return pa.Table.from_arrays(cols, schema=schema)


class ParquetSink:
    """Append chunks of samples to ``path`` as Parquet row groups.

    Parameters
    ----------
    path : the file to write (created; a caller wanting atomicity writes it inside
        :func:`~aeromanip.experiment.output.atomic_dir`).
    template : name -> (rows, ...) buffer whose dtype and width fix each column (rows do not matter).
    compression : Parquet codec (default :data:`COMPRESSION`).
    """

    def __init__(self, path: str | Path, template: Mapping[str, np.ndarray], compression: str = COMPRESSION):
        self.path = Path(path)
        self.names = list(template)
        self.schema = _schema(template)
        self._writer: pq.ParquetWriter | None = pq.ParquetWriter(
            str(self.path), self.schema, **_writer_options(self.schema, compression)
        )
        self.rows = 0

    def write(self, buffers: Mapping[str, np.ndarray], rows: int) -> None:
        """Append one row group.

        Parameters
        ----------
        buffers : name -> (≥ rows, ...) array, every column of the schema.
        rows : how many samples (the first rows of each buffer) to append.
        """
        if self._writer is None:
            raise ValueError(f"{self.path}: the sink is closed")
        if rows <= 0:
            return
        self._writer.write_table(_table(buffers, self.schema, rows), row_group_size=rows)
        self.rows += rows

    def close(self) -> None:
        """Finish the file (footer); idempotent."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None


def encode_record(signals: Mapping[str, np.ndarray], compression: str = COMPRESSION) -> bytes:
    """A whole record as the bytes of a ``record.parquet`` (one row group), as :class:`ParquetSink` writes.

    Written next to the run's ``meta.json``, the bytes read back with
    :func:`~aeromanip.experiment.records.load_record` bit for bit.

    Parameters
    ----------
    signals : name -> (K, ...) array, every signal of the record (time first, K samples each).
    compression : Parquet codec (default :data:`COMPRESSION`).

    Returns
    -------
    bytes
        The Parquet file.

    Raises
    ------
    ValueError : the signals do not all have the same number of samples, or one has more than one axis
        after time.
    """
    rows = {len(a) for a in signals.values()}
    if len(rows) > 1:
        raise ValueError(f"every signal needs the same number of samples, got {sorted(rows)}")
    schema = _schema(signals)
    sink = pa.BufferOutputStream()
    with pq.ParquetWriter(sink, schema, **_writer_options(schema, compression)) as writer:
        n = rows.pop() if rows else 0
        writer.write_table(_table(signals, schema, n), row_group_size=max(n, 1))
    return sink.getvalue().to_pybytes()


def is_streamed(out_dir: str | Path) -> bool:
    """Whether a run folder holds a streamed record (``record.parquet``).

    Parameters
    ----------
    out_dir : the run folder.
    """
    return (Path(out_dir) / RECORD_FILE).is_file()


def _to_numpy(col: pa.ChunkedArray | pa.Array) -> np.ndarray:
    """A column as the (rows, ...) array the runner recorded (dtype and shape restored)."""
    if isinstance(col, pa.ChunkedArray):
        col = col.combine_chunks() if col.num_chunks != 1 else col.chunk(0)
    kind = col.type
    if pa.types.is_fixed_size_list(kind):
        width = kind.list_size
        values = col.flatten().to_numpy(zero_copy_only=False)
        return np.array(values, dtype=np.float64).reshape(len(col), width)
    if pa.types.is_dictionary(kind):
        return np.asarray(col.cast(pa.string()).to_pylist(), dtype=_STATUS_DTYPE).reshape(len(col))
    if pa.types.is_string(kind):
        return np.asarray(col.to_pylist(), dtype=_STATUS_DTYPE).reshape(len(col))
    if pa.types.is_boolean(kind):
        return np.asarray(col.to_numpy(zero_copy_only=False), dtype=bool)
    return np.array(col.to_numpy(zero_copy_only=False), dtype=np.float64)


def _table_signals(table: pa.Table) -> dict[str, np.ndarray]:
    return {name: _to_numpy(table.column(name)) for name in table.column_names}


@dataclass(frozen=True)
class RecordFile:
    """A streamed record on disk, read lazily.

    Attributes
    ----------
    path : the run folder (``record.parquet`` and ``meta.json``).
    meta : the run's metadata.
    """

    path: Path
    meta: RunMeta

    @classmethod
    def open(cls, out_dir: str | Path) -> RecordFile:
        """The streamed record in a run folder.

        Parameters
        ----------
        out_dir : the folder holding ``record.parquet`` and ``meta.json``.
        """
        out = Path(out_dir)
        meta = RunMeta.from_json(json.loads((out / META_FILE).read_text()))
        return cls(path=out, meta=meta)

    @property
    def status(self) -> ExitStatus:
        return ExitStatus(self.meta.status)

    def _file(self) -> pq.ParquetFile:
        return pq.ParquetFile(str(self.path / RECORD_FILE))

    @property
    def names(self) -> list[str]:
        """The recorded signals, sorted."""
        return sorted(self._file().schema_arrow.names)

    @property
    def samples(self) -> int:
        """Samples recorded."""
        return int(self._file().metadata.num_rows)

    def chunks(self, names: Sequence[str] | None = None) -> Iterator[Record]:
        """The record one row group (one runner chunk) at a time, each as a :class:`Record` of its rows.

        Parameters
        ----------
        names : the signals to read (default: all).
        """
        pf = self._file()
        for i in range(pf.num_row_groups):
            table = pf.read_row_group(i, columns=None if names is None else list(names), use_threads=False)
            yield Record(signals=_table_signals(table), meta=self.meta)

    def column(self, name: str) -> np.ndarray:
        """One signal over the whole run, (K, ...) array.

        Parameters
        ----------
        name : the signal (see :data:`~aeromanip.experiment.records.SIGNALS`).

        Raises
        ------
        KeyError : no such signal.
        """
        pf = self._file()
        if name not in pf.schema_arrow.names:
            raise KeyError(f"no signal {name!r}; signals: {', '.join(sorted(pf.schema_arrow.names))}")
        return _to_numpy(pf.read(columns=[name], use_threads=False).column(name))

    def load(self) -> Record:
        """The whole record in memory."""
        return Record(signals=_table_signals(self._file().read(use_threads=False)), meta=self.meta)
