"""The temporary folders of a process (unpacked SSPs and FMUs), and their removal.

This module's one job is knowing them: the loader and the FMU component register each
folder they make here, it is removed when the process ends normally (``atexit``), and
:func:`remove_temporary_folders` removes them all at once for a process that must leave
without its exit handlers (a component that hangs in a call: ``--step-timeout``).
"""

from __future__ import annotations

import atexit
import shutil
import tempfile
from pathlib import Path

__all__ = ["make_temporary_folder", "remove_temporary_folders"]

_FOLDERS: list[Path] = []


def make_temporary_folder(prefix: str) -> Path:
    """A new temporary folder, removed when the process ends."""
    folder = Path(tempfile.mkdtemp(prefix=prefix))
    _FOLDERS.append(folder)
    atexit.register(shutil.rmtree, folder, True)
    return folder


def remove_temporary_folders() -> None:
    """Remove every temporary folder made so far (idempotent)."""
    while _FOLDERS:
        shutil.rmtree(_FOLDERS.pop(), ignore_errors=True)
