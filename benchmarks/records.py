"""A benchmark's result file: its provenance and fields, written as one indented JSON file."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mnse_jax.runner.provenance import provenance


def write_record(out: Path, filename: str, module: str, argv: list[str] | None, **fields: Any) -> dict[str, Any]:
    """`{"provenance": ..., **fields}` written to `out/filename` (the folder made if missing), and returned.

    `argv`: the arguments `main(argv)` was called with (the command is then `python -m module *argv`); None: this
    process's own command line."""
    record = {"provenance": provenance(None if argv is None else ["python", "-m", module, *argv]), **fields}
    out.mkdir(parents=True, exist_ok=True)
    (out / filename).write_text(json.dumps(record, indent=2) + "\n")
    return record
