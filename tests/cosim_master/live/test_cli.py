"""``--live`` on ``cosim run`` and ``cosim hil``: refusals in one line, the URL, no process left."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

from cosim_master.cli import main

pytestmark = pytest.mark.fmu
pytest.importorskip("plotly", reason="the live view needs plotly ([live] extra)")

URL = re.compile(r"^live view: http://127\.0\.0\.1:(\d+)/\?token=([\w-]{20,})$", re.M)


def _children() -> list[str]:
    """Command lines of this process's live children."""
    pids: list[str] = []
    for task in Path("/proc/self/task").iterdir():
        pids += (task / "children").read_text().split()
    lines = []
    for pid in pids:
        try:
            lines.append(Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode())
        except FileNotFoundError:
            pass
    return [line for line in lines if "cosim_master.live.server" in line]


def test_a_run_with_the_live_view_prints_its_url_and_ends_it(
        build_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", str(build_dir / "scenario1.ssp"), "--stop-time", "0.3", "--quiet",
               "--no-images", "--output-dir", str(tmp_path), "--live"])
    assert rc == 0
    err = capsys.readouterr().err
    assert URL.search(err), err
    assert json.loads((tmp_path / "summary.json").read_text())["reason"] == "stop time reached"
    assert not _children()


def test_hil_takes_the_option_too(build_dir: Path, tmp_path: Path,
                                  capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["hil", str(build_dir / "scenario1.ssp"), "--stop-time", "0.2", "--quiet",
               "--no-images", "--deadline", "inf", "--output-dir", str(tmp_path),
               "--rate-check", "0", "--max-late-fraction", "1", "--live=0"])
    assert rc == 0 and URL.search(capsys.readouterr().err)
    assert not _children()


def test_a_run_refused_before_its_first_step_ends_the_view(
        build_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", str(build_dir / "scenario1.ssp"), "-p", "adapter.eps_max=0.5",
               "--output-dir", str(tmp_path / "out"), "--live"])
    assert rc == 2 and "stability limit" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and not _children()


@pytest.mark.parametrize("value", ["abc", "99999", "8.8.8.8:80"],
                         ids=["not-a-port", "port-too-large", "not-this-machine"])
def test_bad_addresses_are_refused_in_one_line(build_dir: Path, tmp_path: Path, value: str,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", str(build_dir / "scenario1.ssp"), "--output-dir", str(tmp_path / "o"),
               "--live", value])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and err.startswith("cosim run: error: --live")
    assert not (tmp_path / "o").exists()


def test_without_plotly_it_says_what_to_install(build_dir: Path, tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "plotly" else real(name, *a))
    for command in ("run", "hil"):
        rc = main([command, str(build_dir / "scenario1.ssp"), "--output-dir",
                   str(tmp_path / command), "--live"])
        err = capsys.readouterr().err
        assert rc == 2 and "pip install 'afm-es-cosim[live]'" in err, err
        assert not (tmp_path / command).exists()
