"""A run directory's files for the failure tests: a copy to damage, and a snapshot to show nothing changed
(imported by test modules as `from run_files import copy, snapshot`)."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path


def copy(source: Path, tmp_path: Path, name: str = "run") -> Path:
    """`source` copied to `tmp_path/name`, modification times kept."""
    return Path(shutil.copytree(source, tmp_path / name, copy_function=shutil.copy2))


def snapshot(root: Path) -> dict[str, tuple[str, int]]:
    """Every file under `root` by relative path: (sha256, mtime in ns; 0 for the lock file, which every start locks)."""
    out = {}
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
        out[str(path.relative_to(root))] = (digest, 0 if path.name == "run.lock" else path.stat().st_mtime_ns)
    return out
