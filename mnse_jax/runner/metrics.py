"""Append-only JSON-lines metrics log that survives a killed run.

`metrics.jsonl` holds one JSON object per line. Every `MetricsWriter.write` flushes and `os.fsync`s, so a run
killed at any moment keeps every line it finished; a line cut short by the kill is dropped by `read_metrics`
and trimmed away by the next `MetricsWriter` that opens the file (so a resumed run never glues a new record
onto a fragment).

Rows are converted by `mnse_jax.core.jsonable.to_jsonable`: non-finite floats become JSON `null`, because NaN /
Infinity are not valid JSON and strict parsers (jq, JavaScript) reject them; readers therefore see a diverged value
as a missing one.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from mnse_jax.core.jsonable import to_jsonable

__all__ = ["MetricsWriter", "drop_records_after", "read_metrics"]


class MetricsWriter:
    """Appends one JSON line per `write` to `path` and fsyncs it, so finished lines survive a kill."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.is_dir():
            raise ValueError(f"metrics path {self.path} is a directory; expected a file such as metrics.jsonl")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        _trim_partial_last_line(self.path)
        self._file = open(self.path, "a", encoding="utf-8")  # noqa: SIM115 (closed in close())

    def write(self, record: Mapping[str, Any]) -> None:
        """Append `record` as one JSON line (see module docstring for conversions), then flush + fsync."""
        if not isinstance(record, Mapping):
            raise ValueError(f"record must be a dict, got {type(record).__name__}")
        if self._file.closed:
            raise ValueError(f"MetricsWriter for {self.path} is closed")
        line = json.dumps(to_jsonable(record), allow_nan=False, separators=(",", ":"))
        self._file.write(line + "\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Close the file (idempotent)."""
        if not self._file.closed:
            self._file.close()

    def __enter__(self) -> MetricsWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _trim_partial_last_line(path: Path) -> None:
    """Cut a trailing fragment (no final newline: killed mid-write) so appends start on a fresh line."""
    if not path.exists() or path.stat().st_size == 0:
        return
    with open(path, "rb+") as f:
        data = f.read()
        if data.endswith(b"\n"):
            return
        last_nl = data.rfind(b"\n")
        tail = data[last_nl + 1 :]
        try:  # a complete record that merely lacks its newline is kept
            complete = isinstance(json.loads(tail), dict)
        except ValueError:
            complete = False
        if complete:
            f.write(b"\n")
        else:
            f.truncate(last_nl + 1)
        f.flush()
        os.fsync(f.fileno())


def read_metrics(path: str | Path) -> list[dict[str, Any]]:
    """All records of a metrics.jsonl file, in order; a truncated (unparseable) last line is silently dropped.

    A corrupt line anywhere else raises ValueError naming the line number, since that is not a kill artefact.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"metrics file {path} does not exist or is not a file")
    lines = path.read_text(encoding="utf-8", errors="replace").split("\n")
    while lines and not lines[-1].strip():
        lines.pop()
    records: list[dict[str, Any]] = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except ValueError as e:
            if i == len(lines) - 1:
                break  # run killed mid-write
            raise ValueError(f"{path}:{i + 1}: corrupt JSON line ({e})") from e
        if not isinstance(rec, dict):
            raise ValueError(f"{path}:{i + 1}: expected a JSON object, got {type(rec).__name__}")
        records.append(rec)
    return records


def drop_records_after(path: str | Path, *, key: str = "env_steps", value: float) -> int:
    """Atomically rewrite `path` without records whose `key` exceeds `value`; returns how many were dropped.

    Use when resuming from a checkpoint at `value`: records logged after that checkpoint would otherwise be
    duplicated by the resumed run. Records lacking `key` (or with a null value) are kept; a missing file is a
    no-op (returns 0).
    """
    path = Path(path)
    if not path.exists():
        return 0
    records = read_metrics(path)

    def _after(rec: dict[str, Any]) -> bool:
        v = rec.get(key)
        if v is None:
            return False
        return float(np.max(np.asarray(v, dtype=np.float64))) > value

    kept = [r for r in records if not _after(r)]
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        for r in kept:
            f.write(json.dumps(r, allow_nan=False, separators=(",", ":")) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return len(records) - len(kept)
