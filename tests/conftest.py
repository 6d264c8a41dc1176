"""Fixtures every ROS test uses (infra).

- `ros_env`: a copy of os.environ for child processes with a ROS_DOMAIN_ID of its own (held by an flock in
  /tmp, so no other test -- in this session, another xdist worker or another pytest on the machine -- gets
  it while the test runs), ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (never traffic off loopback),
  ROS_LOG_DIR in the test's tmp dir and unbuffered Python output.
- `ros_env_factory`: `ros_env_factory()` gives one more such env with yet another domain (isolation tests).
- `rclpy_context`: an initialised rclpy Context on the test's domain, for in-process nodes.
- `spawn`: `spawn([...], env=ros_env, name="sim")` starts a process in its own process group with stdout and
  stderr in files (`proc.stdout_text()`, `proc.stderr_text()`); at teardown every group still alive gets
  SIGINT, then SIGKILL after a grace period, even when the test failed or timed out. Output tails of the
  processes are printed when the test failed.
- marker `ros`: skipped with the import error as reason when rclpy cannot be imported -- unless
  BEARING_AS_REQUIRE_ROS=1 (set by `make test`), where that is a failure, so a broken set-up cannot pass CI
  by skipping every ROS test.
- Fast DDS shared memory: `fastdds shm clean` before the first ROS test and at the end of the session
  (SIGKILLed processes leave /dev/shm entries; the command leaves live ones alone).
"""
from __future__ import annotations

import fcntl
import itertools
import os
import signal
import shutil
import subprocess
import sys
import time
import zlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOMAIN_LOCK_DIR = Path("/tmp/bearing_as_ros_domains")
# 61..101 first: lower ids are left to runs started by hand (--domain-id); 0 is everyone's default.
DOMAIN_ORDER = list(range(61, 102)) + list(range(1, 61))
SPAWN_GRACE_S = 5.0


# ------------------------------------------------------------------------------------------- config
def pytest_addoption(parser, pluginmanager):
    # pytest.ini sets `timeout`; without pytest-timeout (e.g. apt's pytest) accept the key silently.
    if not pluginmanager.has_plugin("timeout"):
        parser.addini("timeout", "per-test timeout in seconds (used by pytest-timeout when installed)")


def pytest_configure(config):
    # In-process ROS code in tests must never use the default discovery range either.
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if not config.pluginmanager.has_plugin("timeout"):
        config.addinivalue_line("markers", "timeout(seconds): per-test timeout (needs pytest-timeout)")


_rclpy_error: list = []  # [None] or [reason], computed once


def rclpy_import_error() -> str | None:
    """Why rclpy (with bearing_as_msgs) cannot be used here, or None."""
    if not _rclpy_error:
        try:
            import rclpy  # noqa: F401
            import bearing_as_msgs.msg  # noqa: F401
            _rclpy_error.append(None)
        except Exception as exc:  # ImportError, or a missing shared library (OSError) of the wheels
            _rclpy_error.append(f"rclpy/bearing_as_msgs not importable: {type(exc).__name__}: {exc}")
    return _rclpy_error[0]


def pytest_runtest_setup(item):
    if item.get_closest_marker("ros") is None:
        return
    err = rclpy_import_error()
    if err is None:
        return
    if os.environ.get("BEARING_AS_REQUIRE_ROS") == "1":
        pytest.fail(f"{err} (BEARING_AS_REQUIRE_ROS=1: run 'make setup')", pytrace=False)
    pytest.skip(err)


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item, call):
    # Keep each phase's report on the item so that `spawn` can tell at teardown whether the test failed.
    # (Old-style hookwrapper: also works with the pytest 7 of Ubuntu 24.04's apt.)
    outcome = yield
    rep = outcome.get_result()
    setattr(item, "rep_" + rep.when, rep)


# ------------------------------------------------------------------------------------- Fast DDS shm
def fastdds_shm_clean() -> None:
    """Run `fastdds shm clean` (the venv's copy, else the one on PATH); silently nothing if absent."""
    tool = Path(sys.prefix) / "tools" / "fastdds" / "fastdds.py"
    if tool.is_file():
        cmd = [sys.executable, str(tool), "shm", "clean"]
    elif shutil.which("fastdds"):
        cmd = [shutil.which("fastdds"), "shm", "clean"]
    else:
        return
    try:
        subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=30, check=False)
    except (OSError, subprocess.TimeoutExpired):
        pass


def _fastdds_shm_entries() -> set:
    shm = Path("/dev/shm")
    return {p.name for p in shm.iterdir() if "fastrtps" in p.name} if shm.is_dir() else set()


def _clean_shm_since(before: set) -> None:
    fastdds_shm_clean()
    # `fastdds shm clean` misses some entries of SIGKILLed participants: remove what this session created
    # and no process holds any more (entries of other live sessions are held, so they stay).
    try:
        from bearing_as_sim.ros.processes import remove_unheld_shm
    except ImportError:
        return
    remove_unheld_shm(_fastdds_shm_entries() - before)


def _xdist_worker() -> bool:
    return "PYTEST_XDIST_WORKER" in os.environ


def _xdist_controller(config) -> bool:
    return getattr(config, "workerinput", None) is None and config.getoption("dist", default="no") != "no"


# With pytest-xdist the clean-up runs once, in the controller, before the workers start and after they have all
# ended: a worker that finished early and cleaned then removed the port-queue mutexes of a test still running
# in the other worker, whose processes could then not unlink their queues (seen as stale entries of its domain).
_controller_shm_before: list = []


def pytest_sessionstart(session):
    if _xdist_controller(session.config):
        fastdds_shm_clean()
        _controller_shm_before.append(_fastdds_shm_entries())


def pytest_sessionfinish(session, exitstatus):
    if _xdist_controller(session.config) and _controller_shm_before:
        _clean_shm_since(_controller_shm_before[0])


@pytest.fixture(scope="session")
def _dds_session():
    if _xdist_worker():   # the controller cleans (pytest_sessionstart / pytest_sessionfinish)
        yield
        return
    fastdds_shm_clean()
    before = _fastdds_shm_entries()
    yield
    _clean_shm_since(before)


# ------------------------------------------------------------------------------------- domain ids
_counter = itertools.count()


def _acquire_domain() -> tuple[int, object]:
    """Lock a free ROS_DOMAIN_ID; returns (id, open lock file). Start point spread by xdist worker."""
    DOMAIN_LOCK_DIR.mkdir(exist_ok=True)
    try:
        DOMAIN_LOCK_DIR.chmod(0o1777)  # shared by every user's tests on the machine
    except PermissionError:
        pass
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    start = (zlib.crc32(worker.encode()) + 7 * next(_counter)) % len(DOMAIN_ORDER)
    deadline = time.monotonic() + 60.0
    while True:
        for k in range(len(DOMAIN_ORDER)):
            dom = DOMAIN_ORDER[(start + k) % len(DOMAIN_ORDER)]
            path = DOMAIN_LOCK_DIR / f"{dom}.lock"
            try:
                fh = open(path, "a+")
            except PermissionError:
                fh = open(path)  # another user's lock file: flock works on a read-only descriptor too
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return dom, fh
            except OSError:
                fh.close()
        if time.monotonic() > deadline:
            raise RuntimeError("no free ROS_DOMAIN_ID in 1..101 for 60 s")
        time.sleep(0.2)


@pytest.fixture
def ros_env_factory(tmp_path, _dds_session):
    held = []

    def make() -> dict:
        dom, fh = _acquire_domain()
        held.append(fh)
        env = dict(os.environ)
        env.pop("ROS_STATIC_PEERS", None)
        log_dir = tmp_path / f"ros_log_{dom}"
        log_dir.mkdir(exist_ok=True)
        env.update(ROS_DOMAIN_ID=str(dom), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                   ROS_LOG_DIR=str(log_dir), PYTHONUNBUFFERED="1",
                   MPLCONFIGDIR=env.get("MPLCONFIGDIR") or str(tmp_path / "mpl"))
        return env

    yield make
    for fh in held:
        fh.close()  # releases the flock


@pytest.fixture
def ros_env(ros_env_factory) -> dict:
    return ros_env_factory()


@pytest.fixture
def rclpy_context(ros_env, monkeypatch):
    err = rclpy_import_error()
    if err:
        pytest.skip(err)
    import rclpy

    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOG_DIR"):
        monkeypatch.setenv(key, ros_env[key])
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    yield ctx
    ctx.try_shutdown()


# ------------------------------------------------------------------------------------------- spawn
class SpawnedProcess(subprocess.Popen):
    """A Popen whose output goes to files; see `spawn`."""

    name: str
    stdout_path: Path
    stderr_path: Path

    def stdout_text(self) -> str:
        return self.stdout_path.read_text(errors="replace")

    def stderr_text(self) -> str:
        return self.stderr_path.read_text(errors="replace")


def _kill_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)  # the whole group: also the children the process started
    except (ProcessLookupError, PermissionError):
        pass


@pytest.fixture
def spawn(request, tmp_path):
    procs: list[SpawnedProcess] = []

    def start(args, *, env=None, name=None, cwd=None) -> SpawnedProcess:
        name = name or f"p{len(procs)}"
        out = open(tmp_path / f"{name}.stdout", "wb")
        err = open(tmp_path / f"{name}.stderr", "wb")
        try:
            proc = SpawnedProcess([str(a) for a in args], env=env, cwd=cwd or ROOT, stdin=subprocess.DEVNULL,
                                  stdout=out, stderr=err, start_new_session=True)
        finally:
            out.close()
            err.close()
        proc.name, proc.stdout_path, proc.stderr_path = name, tmp_path / f"{name}.stdout", tmp_path / f"{name}.stderr"
        procs.append(proc)
        return proc

    yield start

    # Teardown: SIGINT (rclpy shuts down cleanly and frees its shared memory), then SIGKILL the stragglers.
    for proc in procs:
        _kill_group(proc, signal.SIGINT)
    deadline = time.monotonic() + SPAWN_GRACE_S
    for proc in procs:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    for proc in procs:
        _kill_group(proc, signal.SIGKILL)  # also reaps group members whose leader already exited
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass
    failed = any(getattr(getattr(request.node, "rep_" + w, None), "failed", False) for w in ("setup", "call"))
    if failed:
        for proc in procs:
            for label, path in (("stdout", proc.stdout_path), ("stderr", proc.stderr_path)):
                text = path.read_text(errors="replace") if path.exists() else ""
                if text.strip():
                    tail = "\n".join(text.splitlines()[-25:])
                    sys.stderr.write(f"\n----- {proc.name} {label} (rc={proc.returncode}) -----\n{tail}\n")
