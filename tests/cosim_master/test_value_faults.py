"""Values that used to run wrongly: Integers past int32, shared scan settings that disagree.

Before: ``-p n_lines=4294967396`` ran with ``n_lines = 100`` (the value wrapped inside the
FMU) and exited 0; ``-p scan_generator.n_lines=50`` ran to "scan complete" with the XY
controller still at ``n_lines = 100``.
"""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import pytest

from cosim_master import overrides
from cosim_master.cli import main
from cosim_master.component import VariableInfo
from cosim_master.errors import ScenarioError
from cosim_master.overrides import apply_overrides
from cosim_master.scenario import ComponentSpec, ExperimentSpec, ParameterValue, Scenario
from cosim_master.ssp_loader import load, parse_value
from tests.cosim_master.damaged_archives import rewrite_zip

SSP = "scenario1_native.ssp"


@pytest.mark.parametrize(("text", "ok"), [
    ("2147483647", True), ("-2147483648", True), ("2147483648", False),
    ("-2147483649", False), ("4294967396", False), ("+12", True)])
def test_an_integer_must_fit_32_bits(text: str, ok: bool) -> None:
    if ok:
        assert parse_value("Integer", text, "here") == int(text)
    else:
        with pytest.raises(ScenarioError, match=re.escape(
                f"here: {text!r} is outside the range of an FMI 2 Integer "
                "(-2147483648 to 2147483647)")):
            parse_value("Integer", text, "here")


@pytest.mark.fmu
def test_a_wrapping_override_is_refused_before_anything_runs(build_dir: Path,
                                                             tmp_path: Path,
                                                             capsys) -> None:
    out = tmp_path / "out"
    rc = main(["run", str(build_dir / SSP), "-p", "n_lines=4294967396", "--stop-time",
               "0.01", "--quiet", "--output-dir", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err == ("cosim run: error: -p n_lines=4294967396: '4294967396' is outside the "
                   "range of an FMI 2 Integer (-2147483648 to 2147483647)\n")
    assert not out.exists()


def _with_member_text(build_dir: Path, target: Path, member: str, old: str,
                      new: str) -> Path:
    def mutate(name: str, data: bytes):
        if name != member:
            return name, data
        text = data.decode()
        assert old in text, text
        return name, text.replace(old, new).encode()
    target.write_bytes(rewrite_zip((build_dir / SSP).read_bytes(), mutate))
    return target


def _ssv_value(build_dir: Path, member: str, name: str) -> str:
    with zipfile.ZipFile(build_dir / SSP) as zf:
        text = zf.read(member).decode()
    match = re.search(rf'<ssv:Parameter name="{name}">\s*<ssv:Integer value="(\d+)"', text)
    assert match, text
    return match.group(0)


@pytest.mark.fmu
def test_a_wrapping_value_in_an_ssv_file_is_refused_naming_the_file(build_dir: Path,
                                                                   tmp_path: Path) -> None:
    """The SSV schema's xs:int already refused it (this held before too); -p was the hole."""
    member = "resources/xy_controller.ssv"
    old = _ssv_value(build_dir, member, "n_lines")
    ssp = _with_member_text(build_dir, tmp_path / "wrap.ssp", member, old,
                            re.sub(r'value="\d+"', 'value="4294967396"', old))
    with pytest.raises(ScenarioError, match=re.escape(
            "wrap.ssp: resources/xy_controller.ssv: parameter 'n_lines': ") +
            ".*'4294967396' is not a valid value of the atomic type 'xs:int'"):
        load(ssp)


@pytest.mark.fmu
def test_one_component_set_alone_is_refused_naming_both(build_dir: Path, tmp_path: Path,
                                                        capsys) -> None:
    out = tmp_path / "out"
    rc = main(["run", str(build_dir / SSP), "-p", "scan_generator.n_lines=50",
               "--stop-time", "0.01", "--quiet", "--output-dir", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert "the shared scan setting 'n_lines' disagrees: scan_generator.n_lines = 50 " \
        "(command line) but xy_controller.n_lines = 100 (" in err
    assert err.endswith("set them together with -p n_lines=50\n")
    assert not out.exists()


@pytest.mark.fmu
def test_setting_them_together_is_accepted_everywhere(build_dir: Path) -> None:
    scenario = apply_overrides(load(build_dir / SSP), ["n_lines=50", "line_period=0.02"])
    for comp in ("scan_generator", "xy_controller"):
        assert scenario.component(comp).parameters["n_lines"].value == 50
    for comp in ("scan_generator", "xy_controller", "adapter"):
        assert scenario.component(comp).parameters["line_period"].value == 0.02


@pytest.mark.fmu
def test_files_that_disagree_are_refused_too(build_dir: Path, tmp_path: Path) -> None:
    member = "resources/xy_controller.ssv"
    old = _ssv_value(build_dir, member, "n_lines")
    ssp = _with_member_text(build_dir, tmp_path / "disagree.ssp", member, old,
                            re.sub(r'value="\d+"', 'value="60"', old))
    scenario = load(ssp)  # loading reads the files as they are
    with pytest.raises(ScenarioError, match=re.escape(
            "disagree.ssp: the shared scan setting 'n_lines' disagrees: scan_generator.n_lines "
            "= 100 (disagree.ssp: resources/scan_generator.ssv of 'scan_generator') but "
            "xy_controller.n_lines = 60 (disagree.ssp: resources/xy_controller.ssv of "
            "'xy_controller'); every component must use the same n_lines: set them together "
            "with -p n_lines=100")):
        apply_overrides(scenario, [])
    # and the command line mends it
    fixed = apply_overrides(scenario, ["n_lines=60"])
    assert fixed.component("scan_generator").parameters["n_lines"].value == 60


def _toy(monkeypatch, gen_pattern: str | None, ctl_start: str) -> Scenario:
    tables = {
        "gen": {"pattern": VariableInfo("pattern", 0, "String", "parameter", "fixed")},
        "ctl": {"pattern": VariableInfo("pattern", 0, "String", "parameter", "fixed",
                                        start=ctl_start)},
        "plant": {"pattern": VariableInfo("pattern", 0, "String", "output", "fixed")},
    }
    monkeypatch.setattr(overrides, "component_variables", lambda fmu: tables[Path(fmu).name])
    params = {} if gen_pattern is None else {
        "pattern": ParameterValue("String", gen_pattern, "gen.ssv")}
    return Scenario("s", Path("s.ssp"), (ComponentSpec("gen", Path("gen"), params),
                                         ComponentSpec("ctl", Path("ctl")),
                                         ComponentSpec("plant", Path("plant"))), (),
                    ExperimentSpec(), {})


def test_a_pattern_alias_agrees_and_an_fmu_default_counts(monkeypatch) -> None:
    apply_overrides(_toy(monkeypatch, "sinusoidal_raster", "raster"), [])  # same pattern
    apply_overrides(_toy(monkeypatch, None, "spiral"), [])  # gen has no value at all
    with pytest.raises(ScenarioError, match=re.escape(
            "gen.pattern = spiral (gen.ssv) but ctl.pattern = raster (the start value of "
            "ctl)")):
        apply_overrides(_toy(monkeypatch, "spiral", "raster"), [])
