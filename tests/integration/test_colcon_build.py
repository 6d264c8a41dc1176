"""The colcon workspace built and run for real: the apt path's `make setup` (scripts/colcon_build.sh, the one
colcon invocation of the project) against the venv's ROS 2 Jazzy wheels, build/install/log outside the
source tree.

Fast (make test): the two ament_python packages in a copy of the workspace -- ament index, share folders,
every console script of setup.py in lib/<package>/ answering --help, the packages imported from the install
space (not from the venv's editable install); and the failure path (the failing package and its log are
named, no install space is left behind).
Slow (make test-slow): the whole workspace with bearing_as_msgs, the nodes started from the install space
the way `ros2 run`, docker/compose.yaml and the launch file start them, and a 5 s lockstep run of those
nodes that equals the venv's bringup to 1e-9.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "colcon_build.sh"
SRC = ROOT / "ros_ws" / "src"
PY_PACKAGES = ("bearing_as_agent", "bearing_as_sim")
PACKAGES = ("bearing_as_msgs",) + PY_PACKAGES
NODES = ("sim_node", "agent_node")  # take ROS arguments: started, not asked for --help
SIM_SHARE_DIRS = ("launch", "rviz", "config")
TOL = 1e-9
FINALS = ("lambda4_final", "estimation_error_final", "formation_error_final", "peak_speed")


# ------------------------------------------------------------------------------------------ helpers
def require_colcon() -> str:
    colcon = shutil.which("colcon")
    if colcon is None:
        msg = "colcon not found (pip install -c requirements/constraints.txt colcon-common-extensions)"
        if os.environ.get("BEARING_AS_REQUIRE_ROS") == "1":
            pytest.fail(f"{msg} (BEARING_AS_REQUIRE_ROS=1)", pytrace=False)
        pytest.skip(msg)
    return colcon


def console_scripts(package: str) -> list[str]:
    """The console-script names of a package's setup.py entry_points ("name = module:function")."""
    text = (SRC / package / "setup.py").read_text()
    block = re.search(r'"console_scripts"\s*:\s*\[(.*?)\]', text, flags=re.S).group(1)
    return re.findall(r'"([\w-]+)\s*=\s*[\w.]+:\w+"', block)


def base_env(env: dict | None = None) -> dict:
    """The environment of an apt user with ROS sourced: the ROS underlay (here the venv's prefix) on
    AMENT_PREFIX_PATH/CMAKE_PREFIX_PATH, and no PYTHONPATH pointing into a source tree (so that only the
    overlay, once sourced, can provide the workspace's packages -- besides the venv's editable install)."""
    env = dict(os.environ if env is None else env)
    env.pop("PYTHONPATH", None)
    env.update(AMENT_PREFIX_PATH=sys.prefix, CMAKE_PREFIX_PATH=sys.prefix,
               PATH=f"{Path(sys.executable).parent}:{env.get('PATH', '')}")
    return env


def colcon_build(script: Path, base: Path, *cmake_args, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(script), "--base", str(base), *map(str, cmake_args)],
                          capture_output=True, text=True, timeout=timeout, env=base_env())


def in_overlay(install: Path, command: str, env: dict | None = None, timeout: float = 60):
    """Run `command` in bash after sourcing the install space's local_setup.bash."""
    return subprocess.run(["bash", "-c", f'source "{install}/local_setup.bash" && {command}'],
                          capture_output=True, text=True, timeout=timeout, env=base_env(env))


def ros2_run(install: Path, package: str, exe: str, *args) -> list:
    """`ros2 run PACKAGE EXE ARGS...` as ros2run resolves it -- the executable lib/PACKAGE/EXE under the
    package's prefix in the ament index -- in a shell that sourced the overlay, exec'd (docker/compose.yaml:
    `. install/setup.bash && exec ros2 run ...`)."""
    script = ('source "$1/local_setup.bash" && prefix=$(python3 -c "import sys; from ament_index_python.packages '
              'import get_package_prefix; print(get_package_prefix(sys.argv[1]))" "$2") && '
              'exec "$prefix/lib/$2/$3" "${@:4}"')
    return ["bash", "-c", script, "ros2_run", str(install), package, exe, *map(str, args)]


def copy_workspace(dest: Path, packages) -> Path:
    """A project skeleton in dest: scripts/colcon_build.sh and ros_ws/src/<packages> (no build state)."""
    (dest / "scripts").mkdir(parents=True)
    shutil.copy(SCRIPT, dest / "scripts" / SCRIPT.name)
    for p in packages:
        shutil.copytree(SRC / p, dest / "ros_ws" / "src" / p,
                        ignore=shutil.ignore_patterns("__pycache__", "*.egg-info", "build", "install", "log"))
    return dest / "scripts" / SCRIPT.name


def check_install_space(base: Path, packages, src_root: Path) -> None:
    """Index, share folders, console scripts answering --help, imports from the install space."""
    install = base / "install"
    assert (install / ".bearing_as_build_ok").is_file()
    names = ",".join(packages)
    r = in_overlay(install, "python3 -c 'import json, sys; from ament_index_python.packages import "
                            "get_packages_with_prefixes, get_package_share_directory as share; "
                            f"print(json.dumps({{p: [v, share(p)] for p, v in get_packages_with_prefixes().items() "
                            f"if p in \"{names}\".split(\",\")}}))'")
    assert r.returncode == 0, r.stderr
    found = json.loads(r.stdout)
    assert sorted(found) == sorted(packages), found
    for p, (prefix, share) in found.items():
        assert Path(prefix) == install / p and Path(share) == install / p / "share" / p, (p, prefix, share)
        assert (Path(share) / "package.xml").read_text() == (src_root / p / "package.xml").read_text(), p
    if "bearing_as_sim" in packages:
        share = install / "bearing_as_sim" / "share" / "bearing_as_sim"
        for d in SIM_SHARE_DIRS:
            want = sorted(f.name for f in (src_root / "bearing_as_sim" / d).iterdir()
                          if f.is_file() and f.name != ".gitkeep")
            assert want and sorted(f.name for f in (share / d).iterdir()) == want, d
    # every console script of setup.py sits in lib/<package>/ (where ros2 run looks) and answers --help
    for p in (p for p in packages if p in PY_PACKAGES):
        for exe in console_scripts(p):
            path = install / p / "lib" / p / exe
            assert path.is_file() and os.access(path, os.X_OK), path
            if exe in NODES:
                continue
            h = in_overlay(install, f'"{path}" --help', timeout=120)
            assert h.returncode == 0 and "usage:" in h.stdout, (exe, h.stdout[-500:], h.stderr[-2000:])
    # the packages import from the install space (the build space's symlinks into the sources, for
    # --symlink-install), not from the venv's editable install of the checkout
    mods = [p for p in packages if p in PY_PACKAGES] + (["bearing_as_msgs.msg"] if "bearing_as_msgs" in packages
                                                         else [])
    r = in_overlay(install, "python3 -c 'import importlib, json, sys; print(json.dumps("
                            "{m: importlib.import_module(m).__file__ for m in sys.argv[1:]}))' " + " ".join(mods))
    assert r.returncode == 0, r.stderr
    for mod, file in json.loads(r.stdout).items():
        assert file.startswith(str(base) + os.sep), (mod, file)


def wait_for_log(proc, text: str, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if text in proc.stdout_text() + proc.stderr_text():
            return True
        if proc.poll() is not None:
            return text in proc.stdout_text() + proc.stderr_text()
        time.sleep(0.1)
    return False


def stop(proc, timeout: float = 20.0) -> int:
    """SIGINT (what ros2 run / launch / docker send first) and the exit code."""
    os.killpg(proc.pid, signal.SIGINT)
    return proc.wait(timeout=timeout)


# ------------------------------------------------------------------------------------ fast (make test)
@pytest.fixture(scope="module")
def py_build(tmp_path_factory):
    """The two ament_python packages in a copy of the workspace, built once: (project script, --base, stdout
    of the build). Built once for the two tests below: the build is their expensive part."""
    require_colcon()
    tmp = tmp_path_factory.mktemp("colcon_py")
    script = copy_workspace(tmp / "proj", PY_PACKAGES)
    base = tmp / "out"
    r = colcon_build(script, base)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return script, base, r.stdout


@pytest.mark.timeout(240)
def test_python_packages_build_into_an_install_space_that_wins(py_build):
    script, base, stdout = py_build
    proj = script.parents[1]
    assert "Summary: 2 packages finished" in stdout, stdout[-2000:]
    # nothing written into the source tree: build, install and log live under --base
    assert sorted(p.name for p in (proj / "ros_ws").iterdir()) == ["src"]
    assert {p.name for p in base.iterdir()} >= {"build", "install", "log"}
    check_install_space(base, PY_PACKAGES, proj / "ros_ws" / "src")


@pytest.mark.timeout(240)
def test_failed_build_names_the_package_and_leaves_no_install_space(py_build):
    """Breaks the shared build of py_build, then builds it whole again (so the order of the two tests does not
    matter when they pass)."""
    script, base, _ = py_build
    install = base / "install"
    assert (install / "setup.bash").is_file() and (install / ".bearing_as_build_ok").is_file()
    setup_py = script.parents[1] / "ros_ws" / "src" / "bearing_as_sim" / "setup.py"
    setup_py.write_text(setup_py.read_text() + '\nraise SystemExit("broken on purpose")\n')
    r = colcon_build(script, base)
    assert r.returncode == 1, r.stdout[-2000:] + r.stderr[-2000:]
    last = r.stderr.strip().splitlines()[-1]
    log = base / "log" / "latest_build" / "bearing_as_sim" / "stdout_stderr.log"
    assert "failed in package(s) bearing_as_sim " in last and str(log) in last, last
    assert "broken on purpose" in log.read_text()
    # the previously complete overlay is gone too: env.sh / a shell cannot source a half-updated one
    assert not install.exists()
    # a build killed before it finished leaves an install space without the marker: removed next time
    setup_py.write_text(setup_py.read_text().replace('raise SystemExit("broken on purpose")', ""))
    (install / "bearing_as_agent").mkdir(parents=True)
    (install / "setup.bash").write_text("# half-written by a killed build\n")
    r = colcon_build(script, base)
    assert r.returncode == 0 and f"removing {install}" in r.stdout, r.stdout[-2000:] + r.stderr[-2000:]
    assert (install / ".bearing_as_build_ok").is_file() and "half-written" not in (install / "setup.bash").read_text()


def test_bad_base_is_one_line(tmp_path):
    r = subprocess.run(["bash", str(SCRIPT), "--base"], capture_output=True, text=True, timeout=30, env=base_env())
    assert r.returncode == 2 and r.stderr.strip() == "colcon_build: --base needs a directory", r.stderr


# ------------------------------------------------------------------------------- slow (make test-slow)
@pytest.fixture(scope="module")
def full_build(tmp_path_factory):
    """ros_ws as it is, built once with the project's colcon invocation into a tmp base."""
    require_colcon()
    base = tmp_path_factory.mktemp("colcon")
    t0 = time.monotonic()
    r = colcon_build(SCRIPT, base, f"-DPython3_EXECUTABLE={sys.executable}")
    took = time.monotonic() - t0
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "Summary: 3 packages finished" in r.stdout, r.stdout[-2000:]
    sys.stderr.write(f"\ncolcon build of ros_ws: {took:.1f} s\n")
    return base


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(900)
def test_workspace_install_space(full_build):
    check_install_space(full_build, PACKAGES, SRC)
    msgs = full_build / "install" / "bearing_as_msgs"
    assert (msgs / "share" / "bearing_as_msgs" / "msg" / "StepDone.msg").is_file()


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(300)
def test_nodes_start_from_the_install_space_and_stop_cleanly(full_build, ros_env, spawn, tmp_path):
    install = full_build / "install"
    agent = spawn(ros2_run(install, "bearing_as_agent", "agent_node", "--ros-args", "-r", "__ns:=/drone_0",
                           "-p", "id:=0", "-p", "n:=4", "-p", "graph:=cycle", "-p", "mode:=lockstep"),
                  env=base_env(ros_env), name="agent_node")
    sim = spawn(ros2_run(install, "bearing_as_sim", "sim_node", "--ros-args", "-p", "n:=4", "-p", "graph:=cycle",
                         "-p", "mode:=lockstep", "-p", f"out_dir:={tmp_path / 'sim'}"),
                env=base_env(ros_env), name="sim_node")
    assert wait_for_log(agent, "drone 0: neighbours [1, 3]", 60), agent.stderr_text()[-2000:]
    assert wait_for_log(sim, "sim: n=4 graph=cycle", 60), sim.stderr_text()[-2000:]
    # both wait (the simulator for three more agents): still running, then an orderly stop
    assert agent.poll() is None and sim.poll() is None
    assert stop(agent) == 0, agent.stderr_text()[-2000:]
    assert stop(sim) == 0, sim.stderr_text()[-2000:]


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.timeout(400)
def test_lockstep_of_install_space_nodes_equals_the_venv_bringup(full_build, ros_env, ros_env_factory, spawn,
                                                                tmp_path):
    install = full_build / "install"
    n, duration, seed = 4, 5.0, 0
    # A generous step timeout on both sides: the machine is shared, and it does not change the results.
    shared = ["-p", f"n:={n}", "-p", "graph:=cycle", "-p", "mode:=lockstep", "-p", f"duration:={duration}",
              "-p", f"seed:={seed}"]
    venv_env = ros_env_factory()
    venv = spawn([sys.executable, "-m", "bearing_as_sim.bringup", "--n", n, "--graph", "cycle", "--mode", "lockstep",
                  "--duration", duration, "--seed", seed, "--record-every", 1, "--step-timeout", 20, "--quiet",
                  "--out", tmp_path / "venv"], env=venv_env, name="venv_bringup")
    out = tmp_path / "overlay"
    env = base_env(ros_env)
    # as docker/compose.yaml and the launch file start them: namespace /drone_<i>, node name from the node,
    # id and the shared values as ROS parameters; the simulator with its out_dir
    agents = [spawn(ros2_run(install, "bearing_as_agent", "agent_node", "--ros-args", "-r", f"__ns:=/drone_{i}",
                             "-p", f"id:={i}", *shared), env=env, name=f"drone_{i}") for i in range(n)]
    sim = spawn(ros2_run(install, "bearing_as_sim", "sim_node", "--ros-args", *shared, "-p", f"out_dir:={out}",
                         "-p", "step_timeout:=20.0"), env=env, name="sim")
    assert sim.wait(timeout=300) == 0, sim.stderr_text()[-3000:]
    for a in agents:  # the agents wait for more steps until stopped (compose: --abort-on-container-exit)
        assert a.poll() is None, (a.name, a.returncode, a.stderr_text()[-2000:])
        assert stop(a) == 0, a.stderr_text()[-2000:]
    assert venv.wait(timeout=300) == 0, venv.stderr_text()[-3000:]

    got = json.loads((out / "sim_result.json").read_text())
    ref = json.loads((tmp_path / "venv" / "summary.json").read_text())
    steps = int(round(duration * 100))
    assert got["status"] == ref["status"] == "completed" and got["steps"] == ref["steps"] == steps
    for key in FINALS:
        assert abs(got[key] - ref[key]) <= TOL * max(1.0, abs(ref[key])), (key, got[key], ref[key])
    for key in ("p_final", "p_hat_final"):
        np.testing.assert_allclose(got[key], ref[key], rtol=0, atol=TOL, err_msg=key)
    assert got["rejected_messages"] == ref["rejected_messages"] == 0
    with np.load(out / "series.npz") as a, np.load(tmp_path / "venv" / "series.npz") as b:
        assert sorted(a.files) == sorted(b.files) and "lambda4" in a.files, (a.files, b.files)
        for key in a.files:
            assert a[key].shape == b[key].shape and a[key].shape[0] == steps + 1, (key, a[key].shape, b[key].shape)
            np.testing.assert_allclose(a[key], b[key], rtol=0, atol=TOL, err_msg=key)
        # not a trivial run: the estimate improved
        assert a["estimation_error"][-1] < a["estimation_error"][0]
