"""Damaged checkpoints: where one is moved aside, and how its cause reads in the one-line warning.

A checkpoint that does not restore is moved to `<checkpoints>.damaged/<step>`; if that name is taken (the same step
was damaged before, then written again), to `<step>.1`, `<step>.2`, ...: every damaged copy is kept for inspection
and none blocks a later resume. The cause shown is the first line of the error without the libraries' internals
(TensorStore's object reprs, orbax's attribute errors on a missing metadata file).
"""

from __future__ import annotations

import re
from pathlib import Path

_REPR = re.compile(r"<[^<>]* at 0x[0-9a-f]+>|<bound method [^>]*>?")
_DETAILS = re.compile(r"\.?\s*See full TensorStore details.*$")


def aside_path(directory: Path, step: int) -> Path:
    """A free name for damaged checkpoint `step` of the checkpoint folder `directory`."""
    base = directory.with_name(directory.name + ".damaged")
    aside, n = base / str(step), 0
    while aside.exists():
        n += 1
        aside = base / f"{step}.{n}"
    return aside


def describe(cause: BaseException) -> str:
    """The cause of a failed restore in a few words for the warning line."""
    if isinstance(cause, AttributeError | KeyError | TypeError | IndexError):  # orbax meeting a missing file
        return "its metadata is missing or incomplete"
    text = str(cause).strip()
    first = text.splitlines()[0] if text else type(cause).__name__
    first = _REPR.sub("", _DETAILS.sub("", first)).strip(" .;:")
    return (first or type(cause).__name__)[:200]
