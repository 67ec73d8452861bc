"""What a pythonfmu FMU needs on the machine that runs it, checked rather than assumed.

- In a Python process with only the third-party packages importable (no project on
  ``sys.path``), every FMU runs from the sources bundled under its ``resources/``. All
  pythonfmu FMUs of one process share ``sys.modules``: the first FMU that imports a
  package serves it to the others, so its extracted folder must outlive them (fmpy's
  ``simulate_fmu`` deletes its extraction of an ``.fmu`` afterwards; here they are
  extracted first).
- A non-Python host (``fmi2_c_host.c``, compiled here) cannot even load the binary: it
  references the Python C API without linking ``libpython``. With the interpreter's
  ``libpython3.x.so`` in ``LD_PRELOAD`` (and numpy/scipy importable by that
  interpreter) it runs the plant and gets the same numbers as plant_models.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import textwrap
import warnings
import zipfile
from pathlib import Path

import fmpy
import pytest

from plant_models.actuators import x_actuator
from plant_models.lti import DiscreteStateSpace

pytestmark = pytest.mark.fmu

_HERE = Path(__file__).resolve().parent
_SITE = sysconfig.get_paths()["purelib"]

_BUNDLED_RUN = textwrap.dedent("""
    import sys
    sys.path.append(sys.argv[1])  # third-party packages only: no .pth, so no project
    import fmpy
    for path in sys.argv[2:]:
        result = fmpy.simulate_fmu(path, stop_time=0.01, step_size=1e-4)
        print(path.rstrip("/").rsplit("/", 1)[-1], len(result))
    for name in ("plant_models", "fmus.component_base", "es_controller_fmu"):
        module = sys.modules.get(name)
        print(name, "->", getattr(module, "__file__", None))
    # pythonfmu 0.7's exit-time finalizePythonInterpreter reads its interpreter state after
    # a static destructor freed it (valgrind shows it for any set of these FMUs); with
    # some heap layouts glibc then aborts. The checks are done: skip the exit handlers.
    sys.stdout.flush()
    import os
    os._exit(0)
""")


def test_every_fmu_runs_from_its_bundled_sources(fmu_paths: dict[str, Path],
                                                 tmp_path: Path) -> None:
    paths = []
    for name, path in sorted(fmu_paths.items()):
        with zipfile.ZipFile(path) as zf:
            zf.extractall(tmp_path / name)
        paths.append(str(tmp_path / name))
    done = subprocess.run([sys.executable, "-I", "-S", "-c", _BUNDLED_RUN, _SITE, *paths],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path,
                          check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    rows = dict(line.split() for line in done.stdout.splitlines() if "->" not in line)
    assert set(rows) == set(fmu_paths) and all(int(n) > 100 for n in rows.values()), rows
    root = str(Path(__file__).resolve().parents[2])
    for line in done.stdout.splitlines():
        if "->" in line:
            name, _, where = line.partition(" -> ")
            assert where != "None" and not where.startswith(root), line
            assert "/resources/" in where, line


def _libpython() -> Path | None:
    libdir = sysconfig.get_config_var("LIBDIR")
    name = sysconfig.get_config_var("LDLIBRARY")
    if not libdir or not name or not sysconfig.get_config_var("Py_ENABLE_SHARED"):
        return None
    path = Path(libdir) / name
    return path if path.exists() else None


@pytest.fixture(scope="module")
def c_host(tmp_path_factory: pytest.TempPathFactory) -> Path:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None or sys.platform != "linux":
        pytest.skip("needs a C compiler on Linux")
    out = tmp_path_factory.mktemp("c_host") / "fmi2_c_host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([cc, "-Wall", "-Werror", f"-I{headers}", str(_HERE / "fmi2_c_host.c"),
                    "-ldl", "-o", str(out)], check=True, capture_output=True, timeout=120)
    return out


def _extracted_plant(fmu_paths: dict[str, Path], where: Path) -> tuple[Path, str, dict]:
    target = where / "AfmPlantFmu"
    with zipfile.ZipFile(fmu_paths["AfmPlantFmu"]) as zf:
        zf.extractall(target)
    md = fmpy.read_model_description(str(target / "modelDescription.xml"))
    return target, md.guid, {v.name: v.valueReference for v in md.modelVariables}


def _run_host(host: Path, fmu_dir: Path, guid: str, vrs: dict[str, int],
              env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    args = [str(host), str(fmu_dir), "AfmPlantFmu", guid, str(vrs["p_x"]), "100",
            f"{vrs['u_x']}=1.0"]
    return subprocess.run(args, capture_output=True, text=True, timeout=300, env=env,
                          check=False)


def _clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items()
            if k not in ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")}


def test_a_non_python_host_cannot_load_the_binary_without_libpython(
        c_host: Path, fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    fmu_dir, guid, vrs = _extracted_plant(fmu_paths, tmp_path)
    done = _run_host(c_host, fmu_dir, guid, vrs, _clean_env())
    assert done.returncode == 2, done.stdout + done.stderr
    assert "DLOPEN FAILED" in done.stdout and "undefined symbol: _Py" in done.stdout


def test_a_non_python_host_runs_the_plant_with_libpython_preloaded(
        c_host: Path, fmu_paths: dict[str, Path], tmp_path: Path) -> None:
    libpython = _libpython()
    if libpython is None:
        pytest.skip("this interpreter has no shared libpython")
    fmu_dir, guid, vrs = _extracted_plant(fmu_paths, tmp_path)
    env = {**_clean_env(), "LD_PRELOAD": str(libpython), "PYTHONPATH": _SITE}
    done = _run_host(c_host, fmu_dir, guid, vrs, env)
    # pythonfmu 0.7 may crash the host at process exit, after fmi2FreeInstance; the run
    # itself is complete by then ("FREED").
    assert "FREED" in done.stdout, done.stdout + done.stderr
    value = float(done.stdout.split("VALUE ")[1].split()[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        truth = DiscreteStateSpace(x_actuator(), 1e-4)
    for _ in range(100):
        truth.step(1.0)
    assert value == pytest.approx(truth.output(), rel=1e-12)
    assert "G_zo is unstable" in done.stdout  # the FMI logger reaches the C host
