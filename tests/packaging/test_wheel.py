"""The wheel, installed alone into a new, empty virtual environment, gives a working package:
`import insfusion` with its compiled core, the `insfusion` command, and the C++ package inside it
(`python -m insfusion --cmake-dir`). tools/install.sh builds the wheel into build/dist
(INSFUSION_WHEEL names another); its dependencies come from the package index (or pip's cache)."""
import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _wheel() -> Path:
    if os.environ.get("INSFUSION_WHEEL"):
        return Path(os.environ["INSFUSION_WHEEL"])
    wheels = sorted((REPO / "build" / "dist").glob("insfusion-*.whl"))
    if len(wheels) != 1:
        raise FileNotFoundError(f"expected one wheel in {REPO / 'build' / 'dist'} (bash tools/install.sh builds "
                                f"it), found {len(wheels)}")
    return wheels[0]


@pytest.fixture(scope="module")
def fresh_env(tmp_path_factory) -> Path:
    env_dir = tmp_path_factory.mktemp("wheel-env") / "venv"
    venv.EnvBuilder(with_pip=True).create(env_dir)   # no system site-packages: empty but for pip
    python = env_dir / "bin" / "python"
    subprocess.run([python, "-m", "pip", "--disable-pip-version-check", "-q", "install", str(_wheel())],
                   check=True, cwd=env_dir)
    return env_dir


def _run(args, cwd):
    return subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=600)


def test_import_and_core_from_the_wheel_alone(fresh_env):
    python = fresh_env / "bin" / "python"
    code = ("import insfusion, insfusion._core as c, pathlib; "
            "print(pathlib.Path(insfusion.__file__).parent); print(c.__name__)")
    r = _run([python, "-c", code], cwd=fresh_env)   # not the repository: nothing imported from the source tree
    assert r.returncode == 0, r.stderr
    package_dir, core = r.stdout.split()
    assert Path(package_dir).is_relative_to(fresh_env)
    assert core == "insfusion._core"


def test_command_line_help(fresh_env):
    r = _run([fresh_env / "bin" / "insfusion", "--help"], cwd=fresh_env)
    assert r.returncode == 0, r.stderr
    for command in ("simulate", "run", "reproduce", "evaluate"):
        assert command in r.stdout


def test_cmake_dir_holds_the_cpp_package(fresh_env):
    r = _run([fresh_env / "bin" / "python", "-m", "insfusion", "--cmake-dir"], cwd=fresh_env)
    assert r.returncode == 0, r.stderr
    cmake_dir = Path(r.stdout.strip())
    assert cmake_dir.is_relative_to(fresh_env)
    for name in ("insfusionConfig.cmake", "insfusionConfigVersion.cmake", "insfusionTargets.cmake"):
        assert (cmake_dir / name).is_file()
    package = cmake_dir.parents[2]
    assert (package / "lib" / "libinsfusion.a").is_file()
    assert (package / "include" / "insfusion" / "navigator.hpp").is_file()


def test_cmake_dir_without_a_package_is_a_clear_error(tmp_path):
    # an install without the C++ package (a source tree on PYTHONPATH): the message says where it looked
    code = ("import sys, insfusion.cpp_package as p; p.PACKAGE_DIR = p.Path(sys.argv[1]); "
            "from insfusion.cli import main; sys.exit(main(['--cmake-dir']))")
    r = _run([sys.executable, "-c", code, str(tmp_path)], cwd=tmp_path)
    assert r.returncode == 2
    assert str(tmp_path) in r.stderr and "insfusionConfig.cmake" in r.stderr
    assert "Traceback" not in r.stderr
