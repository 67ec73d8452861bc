"""Make damaged copies of SSP and FMU archives, as a hostile or unlucky user would have them.

Every helper writes a new archive and leaves its source untouched. The damage is done at
the zip level (a member replaced, dropped, renamed, or its stored bytes flipped so that
its CRC no longer matches), which is what a truncated download or a bad disk produces.
"""

from __future__ import annotations

import io
import zipfile
from collections.abc import Callable
from pathlib import Path

__all__ = ["corrupt_member", "rewrite_fmu_in_ssp", "rewrite_zip"]

# (name, data) -> (new name, new data), or None to drop the member.
Mutation = Callable[[str, bytes], "tuple[str, bytes] | None"]


def rewrite_zip(data: bytes, mutate: Mutation | None = None,
                add: dict[str, bytes] | None = None, stored: frozenset[str] = frozenset()
                ) -> bytes:
    """A copy of the zip ``data`` with every member passed through ``mutate``.

    ``add`` appends members; names in ``stored`` are written uncompressed (so that
    :func:`corrupt_member` can flip their bytes in place).
    """
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(data)) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            result = (info.filename, src.read(info))
            if mutate is not None:
                result = mutate(*result)
            if result is None:
                continue
            name, content = result
            method = zipfile.ZIP_STORED if name in stored else zipfile.ZIP_DEFLATED
            dst.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), content,
                         compress_type=method)
        for name, content in (add or {}).items():
            method = zipfile.ZIP_STORED if name in stored else zipfile.ZIP_DEFLATED
            dst.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), content,
                         compress_type=method)
    return out.getvalue()


def corrupt_member(data: bytes, name: str) -> bytes:
    """``data`` (a zip) with one byte in the middle of member ``name`` flipped.

    The member must be stored uncompressed: its CRC then fails on reading, while the
    archive's directory stays intact (as after a bit flip on disk).
    """
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        info = zf.getinfo(name)
        assert info.compress_type == zipfile.ZIP_STORED and info.file_size > 0, name
    header = info.header_offset
    name_len = int.from_bytes(data[header + 26:header + 28], "little")
    extra_len = int.from_bytes(data[header + 28:header + 30], "little")
    start = header + 30 + name_len + extra_len
    middle = start + info.file_size // 2
    damaged = bytearray(data)
    damaged[middle] ^= 0xFF
    return bytes(damaged)


def rewrite_fmu_in_ssp(ssp: Path, target: Path, fmu_member: str, mutate: Mutation,
                       stored: frozenset[str] = frozenset(),
                       corrupt: str | None = None) -> Path:
    """A copy of ``ssp`` at ``target`` whose FMU ``fmu_member`` went through ``mutate``.

    ``corrupt`` names a member of that FMU whose bytes are then flipped (give it in
    ``stored`` too).
    """
    def change(name: str, content: bytes) -> tuple[str, bytes]:
        if name != fmu_member:
            return name, content
        fmu = rewrite_zip(content, mutate, stored=stored)
        return name, corrupt_member(fmu, corrupt) if corrupt else fmu

    target.write_bytes(rewrite_zip(Path(ssp).read_bytes(), change))
    return target
