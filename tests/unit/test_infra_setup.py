"""make setup / env.sh: bad input and idempotency, and the wheel CMake path fix (infra).

The full set-up is exercised by `make test` itself (it runs first); here: the one-line failures, the hint
of env.sh before set-up, that after a set-up nothing would be redone (`setup.sh --check`), and
fix_wheel_cmake.py on a synthetic exported CMake file.
"""
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def skeleton(tmp_path):
    """A copy of the project's set-up files only (never touch the real .venv/.setup from a test)."""
    proj = tmp_path / "proj"
    (proj / "scripts").mkdir(parents=True)
    for name in ("setup.sh", "fix_wheel_cmake.py"):
        shutil.copy(ROOT / "scripts" / name, proj / "scripts" / name)
    shutil.copy(ROOT / "env.sh", proj / "env.sh")
    shutil.copytree(ROOT / "requirements", proj / "requirements")
    return proj


def clean_env(**extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith(("BEARING_AS_", "VIRTUAL_ENV"))}
    # Force the venv path even if the test runs under an apt ROS environment.
    env.update(BEARING_AS_MODE="venv", **extra)
    return env


def test_unusable_python_is_one_line_and_fails(skeleton):
    r = subprocess.run(["bash", "scripts/setup.sh"], cwd=skeleton, capture_output=True, text=True, timeout=60,
                       env=clean_env(BEARING_AS_PYTHON=str(skeleton / "no-such-python")))
    assert r.returncode != 0
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "is not a CPython 3.11-3.13" in lines[0], r.stderr
    assert not (skeleton / ".venv").exists()
    assert not list((skeleton / ".setup").glob("*.stamp"))


def test_env_sh_before_setup_hints_and_keeps_the_shell(skeleton):
    r = subprocess.run(["bash", "-c", "source ./env.sh; echo rc=$?; echo alive"], cwd=skeleton,
                       capture_output=True, text=True, timeout=30, env=clean_env())
    out = r.stdout.splitlines()
    assert r.returncode == 0
    assert len(out) == 3 and "run 'make setup'" in out[0], r.stdout
    assert out[1:] == ["rc=1", "alive"]


@pytest.mark.skipif(not (ROOT / ".setup" / "venv.env").exists() or os.environ.get("BEARING_AS_MODE") == "apt",
                    reason="venv path not set up in this checkout")
def test_second_setup_does_nothing():
    # After `make setup` (make test runs it first), the stamps match the inputs: nothing would be redone.
    # --check only compares hashes, so this test never modifies the venv.
    r = subprocess.run(["bash", "scripts/setup.sh", "--check"], cwd=ROOT, capture_output=True, text=True,
                       timeout=60, env=clean_env())
    assert r.returncode == 0 and "up to date" in r.stdout, r.stdout + r.stderr


def test_check_reports_a_changed_input(skeleton):
    pytest.importorskip("ensurepip", reason="this interpreter cannot make venvs (e.g. apt's without python3-venv)")
    # A project whose stamps do not match (here: none at all, no venv) is reported, not rebuilt.
    r = subprocess.run(["bash", "scripts/setup.sh", "--check"], cwd=skeleton, capture_output=True, text=True,
                       timeout=60, env=clean_env(BEARING_AS_PYTHON=sys.executable))
    assert r.returncode == 1 and "not up to date: venv pip msgs develop" in r.stderr, r.stderr
    assert not (skeleton / ".venv").exists()


def test_fix_wheel_cmake_rewrites_build_machine_paths(tmp_path):
    numpy = pytest.importorskip("numpy")
    cmake_dir = tmp_path / "share" / "std_msgs" / "cmake"
    cmake_dir.mkdir(parents=True)
    f = cmake_dir / "export_std_msgs__rosidl_generator_pyExport.cmake"
    f.write_text('INTERFACE_INCLUDE_DIRECTORIES "/opt/python/cp312-cp312/include/python3.12;'
                 '/opt/python/cp312-cp312/lib/python3.12/site-packages/numpy/_core/include"\n')
    untouched = cmake_dir / "other.cmake"
    untouched.write_text("set(X 1)\n")
    tool = ROOT / "scripts" / "fix_wheel_cmake.py"
    r = subprocess.run([sys.executable, tool, tmp_path], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    want = f'"{sysconfig.get_paths()["include"]};{numpy.get_include()}"'
    assert want in f.read_text()
    assert "/opt/python" not in f.read_text() and untouched.read_text() == "set(X 1)\n"
    again = subprocess.run([sys.executable, tool, tmp_path], capture_output=True, text=True, timeout=60)
    assert again.returncode == 0 and "rewrote 0 file(s)" in again.stdout
    f.write_text('"/opt/python/somewhere/else"\n')  # an unknown build path is reported, not ignored
    bad = subprocess.run([sys.executable, tool, tmp_path], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and "unknown /opt/python paths" in bad.stderr


def test_apt_setup_builds_with_the_one_colcon_script():
    # The apt path of make setup and tests/integration/test_colcon_build.py share scripts/colcon_build.sh,
    # so the colcon command the tests run for real is the one make setup runs (no second copy to drift).
    setup = (ROOT / "scripts" / "setup.sh").read_text()
    code = [line.split("#", 1)[0] for line in setup.splitlines()]
    assert any("run_step colcon-build bash scripts/colcon_build.sh" in line for line in code)
    assert not any(re.search(r"\bcolcon\s+(--\S+\s+\S+\s+)*build\b", line) for line in code), \
        "setup.sh calls colcon build itself: use scripts/colcon_build.sh"
    script = (ROOT / "scripts" / "colcon_build.sh").read_text()
    cmd = re.search(r"^cmd=\((colcon .*)\)$", script, flags=re.M).group(1)
    assert " build --symlink-install " in cmd and "--build-base" in cmd and "--install-base" in cmd
    test = (ROOT / "tests" / "integration" / "test_colcon_build.py").read_text()
    assert 'ROOT / "scripts" / "colcon_build.sh"' in test
