"""A damaged FMU cannot crash the master: it is refused in one line, exit 2, nothing left behind.

Before these checks a ``.so`` truncated inside its FMU killed ``cosim run`` with "Bus error"
(exit 135) inside ``dlopen``; a garbage or empty ``.so``, a missing ``binaries/linux64``,
an absolute member path or a CRC failure gave a 25-line traceback (exit 1).
"""

from __future__ import annotations

import io
import os
import struct
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from cosim_master.cli import main
from cosim_master.errors import ScenarioError
from cosim_master.fmu_binary import check_fmu_binary, elf_problem
from cosim_master.fmu_component import FmuComponent
from tests.cosim_master.damaged_archives import rewrite_fmu_in_ssp

pytestmark = pytest.mark.fmu

NATIVE_SSP = "scenario1_native.ssp"
FMU = "resources/XyControllerNative.fmu"
SO = "binaries/linux64/XyControllerNative.so"


def _so_bytes(build_dir: Path) -> bytes:
    with zipfile.ZipFile(build_dir / "XyControllerNative.fmu") as zf:
        return zf.read(SO)


def _replace_so(content: bytes):
    def mutate(name: str, data: bytes):
        return (name, content) if name == SO else (name, data)
    return mutate


DAMAGE = {
    # kind: (mutation of the FMU's members, extra rewrite options, phrase of the message)
    "truncated": (lambda n, d: (n, d[: len(d) // 2]) if n == SO else (n, d), {},
                  f"{SO} is truncated: segment"),
    "empty": (_replace_so(b""), {}, f"{SO} is empty"),
    "garbage": (_replace_so(b"not a library\n" * 40), {}, "is not an ELF shared library"),
    "no_linux64": (lambda n, d: None if n.startswith("binaries/") else (n, d), {},
                   "no binaries/linux64/ folder (it has no binaries"),
    "wrong_identifier": (lambda n, d: (n.replace("XyControllerNative.so", "Other.so"), d),
                         {}, "no binaries/linux64/XyControllerNative.so, the binary its "
                         "model identifier"),
    "absolute_member": (lambda n, d: ("/tmp/escaped.h", d) if n == "sources/native.h"
                        else (n, d), {}, "member '/tmp/escaped.h' has an absolute path"),
    "climbing_member": (lambda n, d: ("../escaped.h", d) if n == "sources/native.h"
                        else (n, d), {}, "member '../escaped.h' climbs out of the archive"),
    "crc": (None, {"stored": frozenset({SO}), "corrupt": SO},
            f"member '{SO}' is damaged (Bad CRC-32"),
}


def _damaged_ssp(build_dir: Path, tmp_path: Path, kind: str) -> tuple[Path, str]:
    mutate, options, phrase = DAMAGE[kind]
    ssp = rewrite_fmu_in_ssp(build_dir / NATIVE_SSP, tmp_path / f"{kind}.ssp", FMU,
                             mutate or (lambda n, d: (n, d)), **options)
    return ssp, phrase


@pytest.mark.parametrize("kind", sorted(DAMAGE))
@pytest.mark.parametrize("command", ["run", "info"])
def test_a_damaged_fmu_is_refused_in_one_line_naming_the_component(
        build_dir: Path, tmp_path: Path, capsys, kind: str, command: str) -> None:
    ssp, phrase = _damaged_ssp(build_dir, tmp_path, kind)
    out = tmp_path / "out"
    args = [command, str(ssp)] + (["--stop-time", "0.01", "--quiet", "--no-images",
                                   "--output-dir", str(out)] if command == "run" else [])
    rc = main(args)
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1, err
    assert err.startswith(f"cosim {command}: error: {ssp.name}: component 'xy_controller': "
                          "XyControllerNative.fmu: ")
    assert phrase in err
    assert not out.exists()  # refused before the first step: nothing written


@pytest.mark.parametrize("kind", ["truncated", "crc"])
def test_the_process_survives_and_leaves_no_temporary_folder(
        build_dir: Path, tmp_path: Path, kind: str) -> None:
    """In a process of its own, as a user runs it: no SIGBUS, exit 2, TMPDIR left empty."""
    ssp, phrase = _damaged_ssp(build_dir, tmp_path, kind)
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = {**os.environ, "TMPDIR": str(tmp)}
    proc = subprocess.run([sys.executable, "-m", "cosim_master.cli", "run", str(ssp),
                           "--stop-time", "0.01", "--quiet", "--output-dir",
                           str(tmp_path / "out")], capture_output=True, text=True, env=env,
                          timeout=120, cwd=Path(__file__).parents[2])
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and phrase in proc.stderr
    assert list(tmp.iterdir()) == []


def test_the_run_time_check_guards_an_fmu_loaded_without_the_ssp_loader(
        build_dir: Path, tmp_path: Path) -> None:
    """An extracted FMU folder handed to FmuComponent directly (as HIL's plant is)."""
    folder = tmp_path / "fmu"
    with zipfile.ZipFile(build_dir / "XyControllerNative.fmu") as zf:
        zf.extractall(folder)
    so = folder / SO
    so.write_bytes(so.read_bytes()[:20000])
    component = FmuComponent("xy", folder)
    with pytest.raises(ScenarioError, match=r"component 'xy': fmu: binaries/linux64/"
                       r"XyControllerNative.so is truncated"):
        component.setup(0.0, None)


# -- the ELF check itself, against the headers of a real library ---------------------------
def test_a_sound_library_passes(build_dir: Path) -> None:
    data = _so_bytes(build_dir)
    assert elf_problem(io.BytesIO(data), len(data)) is None
    assert elf_problem(open(sys.executable, "rb"), os.path.getsize(sys.executable)) is None


def _patched(data: bytes, offset: int, fmt: str, value: int) -> bytes:
    out = bytearray(data)
    struct.pack_into(fmt, out, offset, value)
    return bytes(out)


@pytest.mark.parametrize(("offset", "fmt", "value", "phrase"), [
    (18, "<H", 183, "is built for AArch64; this machine is x86-64"),
    (4, "<B", 1, "is a 32-bit little-endian binary; this machine runs 64-bit little-endian"),
    (5, "<B", 2, "is a 64-bit big-endian binary"),
    (16, "<H", 2, "is not a shared library (ELF type 2"),
    (32, "<Q", 1 << 40, "its program headers end at byte"),
], ids=["machine", "class", "byte_order", "executable", "program_headers"])
def test_a_foreign_or_damaged_header_is_named(build_dir: Path, offset: int, fmt: str,
                                              value: int, phrase: str) -> None:
    if os.uname().machine != "x86_64":
        pytest.skip("the messages name x86-64 as this machine")
    data = _patched(_so_bytes(build_dir), offset, fmt, value)
    assert phrase in elf_problem(io.BytesIO(data), len(data))


def test_cutting_only_the_section_headers_is_still_truncation(build_dir: Path) -> None:
    data = _so_bytes(build_dir)
    shoff = struct.unpack_from("<Q", data, 40)[0]
    cut = data[: shoff + 10]
    assert "its section headers end at byte" in elf_problem(io.BytesIO(cut), len(cut))


def test_a_missing_binary_lists_what_the_fmu_has(tmp_path: Path) -> None:
    folder = tmp_path / "fmu"
    (folder / "binaries" / "win64").mkdir(parents=True)
    (folder / "binaries" / "win64" / "M.dll").write_bytes(b"MZ")
    with pytest.raises(ScenarioError, match=r"no binaries/linux64/ folder \(it has binaries "
                       r"for win64 only\)"):
        check_fmu_binary(folder, "M", "c", folder / "M.fmu")
