"""The test fixtures of tests/conftest.py do what every ROS test relies on (run in inner pytest sessions).

- `spawn` kills a process and its children at teardown even when the test failed;
- `ros_env` gives distinct domain ids in 1..101 with localhost-only discovery and its own log dir;
- marker `ros` skips with a reason when rclpy cannot be imported, and fails instead under
  BEARING_AS_REQUIRE_ROS=1 (a setup error; so CI cannot pass by skipping every ROS test).
"""
import os
import time
from pathlib import Path

import pytest

pytest_plugins = ["pytester"]

CONFTEST = Path(__file__).resolve().parents[1] / "conftest.py"
INI = """
[pytest]
markers =
    slow: slow
    ros: ros
"""


@pytest.fixture
def inner(pytester):
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makeini(INI)
    return pytester


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie still answers kill(0); it is dead for our purpose.
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False


def test_spawn_kills_process_group_when_the_test_fails(inner, tmp_path):
    pidfile = tmp_path / "pids"
    inner.makepyfile(test_inner=f"""
import os, time
def test_fails(spawn):
    # A shell whose child ignores SIGINT: only the group SIGKILL after the grace period ends it.
    spawn(["bash", "-c", "trap '' INT; sleep 300 & echo $$ $! > {pidfile}; wait"], name="stubborn")
    for _ in range(100):
        if os.path.exists("{pidfile}") and open("{pidfile}").read().strip():
            break
        time.sleep(0.05)
    assert False, "deliberate failure"
""")
    t0 = time.monotonic()
    result = inner.runpytest_subprocess("-p", "no:cacheprovider")
    result.assert_outcomes(failed=1)
    pids = [int(x) for x in pidfile.read_text().split()]
    assert len(pids) == 2
    deadline = time.monotonic() + 5
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(alive(p) for p in pids), f"still alive: {[p for p in pids if alive(p)]}"
    assert time.monotonic() - t0 < 60


def test_ros_env_gives_distinct_local_domains(inner):
    inner.makepyfile(test_inner="""
def test_envs(ros_env_factory, tmp_path):
    envs = [ros_env_factory() for _ in range(3)]
    ids = [int(e["ROS_DOMAIN_ID"]) for e in envs]
    assert len(set(ids)) == 3 and all(1 <= i <= 101 for i in ids), ids
    assert all(e["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" for e in envs)
    assert all(e["ROS_LOG_DIR"].startswith(str(tmp_path)) for e in envs)
""")
    inner.runpytest_subprocess("-p", "no:cacheprovider").assert_outcomes(passed=1)


@pytest.mark.parametrize("required, outcome", [("0", "skipped"), ("1", "errors")])
def test_ros_marker_without_rclpy(inner, monkeypatch, required, outcome):
    # A stand-in `rclpy` earlier on sys.path that cannot be imported.
    fake = inner.mkpydir("fake_site")
    (fake / "rclpy.py").write_text("raise ImportError('no rclpy in this test')\n")
    (fake / "__init__.py").unlink()
    monkeypatch.setenv("PYTHONPATH", str(fake) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    monkeypatch.setenv("BEARING_AS_REQUIRE_ROS", required)
    inner.makepyfile(test_inner="""
import pytest
@pytest.mark.ros
def test_needs_ros():
    pass
""")
    result = inner.runpytest_subprocess("-p", "no:cacheprovider", "-rs")
    result.assert_outcomes(**{outcome: 1})
    result.stdout.fnmatch_lines(["*no rclpy in this test*"])
