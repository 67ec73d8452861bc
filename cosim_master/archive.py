"""Reading members of a zip archive (an SSP or an FMU) without trusting it.

This module's one job is the zip layer shared by the SSP loader and the FMU loader: a
member name must stay inside the archive (no absolute path, drive letter or ``..``), a
member may not be larger than :data:`MAX_MEMBER_BYTES` (nor the members extracted
together larger than :data:`MAX_TOTAL_BYTES`), and a member whose data fails its CRC
check is reported as damaged. Every problem is one :class:`~cosim_master.errors.ScenarioError`
naming the archive and the member; nothing is written outside the target folder.
"""

from __future__ import annotations

import re
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path, PurePosixPath

from .errors import ScenarioError

__all__ = ["MAX_MEMBER_BYTES", "MAX_TOTAL_BYTES", "extract_members", "member_problem",
           "open_archive", "read_member"]

# Our largest member is a pythonfmu FMU of a few MB; a user's height map may be large,
# but nothing a scan needs comes near a GiB. The caps stop a zip bomb filling the disk.
MAX_MEMBER_BYTES = 1 << 30
MAX_TOTAL_BYTES = 4 << 30

_DRIVE = re.compile(r"^[A-Za-z]:")
_CHUNK = 1 << 20


def member_problem(name: str) -> str | None:
    """Why the member name ``name`` would land outside the archive's folder, or None."""
    if not name or "\x00" in name:
        return "has an empty or invalid name"
    posix = name.replace("\\", "/")
    if posix.startswith("/") or _DRIVE.match(posix):
        return "has an absolute path"
    if ".." in PurePosixPath(posix).parts:
        return "climbs out of the archive ('..')"
    return None


def open_archive(path: Path, label: str) -> zipfile.ZipFile:
    """``path`` opened as a zip archive; a damaged one is refused naming ``label``."""
    try:
        return zipfile.ZipFile(path)
    except (zipfile.BadZipFile, zlib.error, EOFError, ValueError) as exc:
        raise ScenarioError(f"{label}: not a readable zip archive ({exc})") from None


def read_member(zf: zipfile.ZipFile, name: str, label: str,
                max_bytes: int | None = None) -> bytes:
    """The data of member ``name``, its size capped and its CRC checked."""
    info = _info(zf, name, label)
    cap = MAX_MEMBER_BYTES if max_bytes is None else max_bytes
    _check_size(info, label, cap)
    try:
        with zf.open(info) as src:
            data = src.read(cap + 1)
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as exc:
        raise ScenarioError(_damaged(label, name, exc)) from None
    if len(data) > cap:
        raise ScenarioError(_too_large(label, name, len(data), cap))
    return data


def extract_members(zf: zipfile.ZipFile, names: Iterable[str], target: Path,
                    label: str) -> list[Path]:
    """Extract the members ``names`` under ``target``; returns the files written.

    Raises
    ------
    ScenarioError
        A name that leaves the archive, a member above the size caps, a member missing
        from the archive or damaged (CRC check failed). Files written before the problem
        are left for the caller, who owns ``target``, to remove.
    """
    target = Path(target)
    written: list[Path] = []
    total = 0
    for name in names:
        info = _info(zf, name, label)
        problem = member_problem(info.filename)
        if problem is not None:
            raise ScenarioError(f"{label}: member {info.filename!r} {problem}; refused")
        _check_size(info, label, MAX_MEMBER_BYTES)
        total += info.file_size
        if total > MAX_TOTAL_BYTES:
            raise ScenarioError(f"{label}: the members to extract exceed "
                                f"{_size(MAX_TOTAL_BYTES)} in total; refused")
        dest = target.joinpath(*PurePosixPath(info.filename.replace("\\", "/")).parts)
        if info.is_dir():
            dest.mkdir(parents=True, exist_ok=True)
            continue
        dest.parent.mkdir(parents=True, exist_ok=True)
        copied = 0
        try:
            with zf.open(info) as src, dest.open("wb") as dst:
                # A header may under-state the size: count what really comes out.
                while chunk := src.read(_CHUNK):
                    copied += len(chunk)
                    if copied > MAX_MEMBER_BYTES:
                        raise ScenarioError(_too_large(label, info.filename, copied,
                                                       MAX_MEMBER_BYTES))
                    dst.write(chunk)
        except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError) as exc:
            raise ScenarioError(_damaged(label, info.filename, exc)) from None
        written.append(dest)
    return written


def _info(zf: zipfile.ZipFile, name: str, label: str) -> zipfile.ZipInfo:
    try:
        return zf.getinfo(name)
    except KeyError:
        raise ScenarioError(f"{label}: the archive has no member {name!r}") from None


def _check_size(info: zipfile.ZipInfo, label: str, cap: int) -> None:
    if info.file_size > cap:
        raise ScenarioError(_too_large(label, info.filename, info.file_size, cap))


def _too_large(label: str, name: str, size: int, cap: int) -> str:
    return (f"{label}: member {name!r} is {size} bytes, above the limit of {_size(cap)} "
            "a member may have; refused")


def _size(n: int) -> str:
    return f"{n >> 20} MiB" if n >= 1 << 20 else f"{n} bytes"


def _damaged(label: str, name: str, exc: BaseException) -> str:
    return (f"{label}: member {name!r} is damaged ({exc}); rebuild or download the file "
            "again")
