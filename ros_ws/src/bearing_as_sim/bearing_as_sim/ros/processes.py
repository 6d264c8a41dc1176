"""Child processes of the bringup: one process group for all of them, a parent-death signal, ordered stop,
CPU accounting from /proc, and the Fast DDS shared-memory clean-up."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time

from bearing_as_agent.node_lifetime import set_parent_death_signal
from bearing_as_agent.process_layout import format_ids


def ros_env(domain_id: int | None, log_dir: str | None = None) -> dict:
    """Environment of every ROS child: localhost-only discovery unless the user chose otherwise, the domain,
    the log folder, unbuffered output and the parent's pid (for the parent-death check)."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    if log_dir:
        env["ROS_LOG_DIR"] = log_dir
    env.setdefault("HOME", "/tmp")  # rclpy.init needs HOME or ROS_LOG_DIR
    env["PYTHONUNBUFFERED"] = "1"
    # one BLAS thread per process: every ROS process is one of many on few cores, and OpenBLAS's threads
    # spin-wait for each other there (measured: the simulator's 84 x 84 eigh at N = 28 took 53 ms of CPU
    # with its default threads on a loaded 2-core machine, 0.7 ms with one)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    env["BEARING_AS_PARENT_PID"] = str(os.getpid())
    return env


def sim_command(python: str, params_file: str) -> list[str]:
    """The command of the simulator process."""
    return [python, "-m", "bearing_as_sim.sim_node", "--ros-args", "--params-file", params_file]


def agent_command(python: str, ids, params_file: str) -> list[str]:
    """The command of an agent process: agent_node for one drone (in namespace /drone_<i> by remapping),
    agent_group for several (each node gets its namespace in the process)."""
    ids = list(ids)
    if len(ids) == 1:
        return [python, "-m", "bearing_as_agent.agent_node", "--ros-args", "-r", f"__ns:=/drone_{ids[0]}",
                "--params-file", params_file]
    return [python, "-m", "bearing_as_agent.agent_group", "--ids", format_ids(ids), "--ros-args",
            "--params-file", params_file]


class Group:
    """Processes started into one process group (the first one leads it), each with PR_SET_PDEATHSIG so
    that they die with the bringup even if it is SIGKILLed (the group alone would not: nobody signals it)."""

    def __init__(self):
        self.pgid: int | None = None
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, str] = {}

    def spawn(self, name: str, cmd: list[str], env: dict, log_path: str) -> subprocess.Popen:
        pgid = self.pgid

        def child_setup():  # runs in the child between fork and exec (the bringup is single-threaded)
            os.setpgid(0, pgid or 0)
            set_parent_death_signal(signal.SIGTERM, check_parent=False)

        log = open(log_path, "ab", buffering=0)
        try:
            proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                    preexec_fn=child_setup, close_fds=True)
        finally:
            log.close()
        if self.pgid is None:
            self.pgid = proc.pid
        self.procs[name] = proc
        self.logs[name] = log_path
        return proc

    def alive(self) -> list[str]:
        return [k for k, p in self.procs.items() if p.poll() is None]

    def send(self, names, sig) -> None:
        for k in names:
            p = self.procs[k]
            if p.poll() is None:
                try:
                    p.send_signal(sig)
                except ProcessLookupError:
                    pass

    def wait(self, names, timeout: float) -> list[str]:
        """Wait until `names` have exited or `timeout` passed; returns those still alive."""
        end = time.monotonic() + timeout
        left = [k for k in names if self.procs[k].poll() is None]
        while left and time.monotonic() < end:
            time.sleep(0.05)
            left = [k for k in left if self.procs[k].poll() is None]
        return left

    def stop(self, names, sig=signal.SIGTERM, grace: float = 5.0) -> list[str]:
        """Signal `names`, wait `grace` s, SIGKILL whatever is left; returns the names that were killed."""
        self.send(names, sig)
        left = self.wait(names, grace)
        self.send(left, signal.SIGKILL)
        self.wait(left, 2.0)
        return left

    def stop_all(self, grace: float = 5.0) -> list[str]:
        killed = self.stop(list(self.procs), signal.SIGTERM, grace)
        if self.pgid is not None:  # anything else that joined the group (none expected)
            try:
                os.killpg(self.pgid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        return killed


def cpu_seconds(pid: int) -> float | None:
    """utime + stime of a process from /proc/<pid>/stat, in seconds (None once it is gone)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            data = fh.read().decode()
    except OSError:
        return None
    fields = data.rsplit(")", 1)[1].split()  # the command name may contain spaces: split after ')'
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _held_shm_names() -> set:
    """Basenames of /dev/shm entries any process has open or mapped."""
    held = set()
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            for fd in os.listdir(f"/proc/{d}/fd"):
                try:
                    target = os.readlink(f"/proc/{d}/fd/{fd}")
                except OSError:
                    continue
                if target.startswith("/dev/shm/"):
                    held.add(os.path.basename(target))
            with open(f"/proc/{d}/maps", encoding="utf-8", errors="replace") as fh:
                for line in fh:
                    if "/dev/shm/" in line:
                        held.add(os.path.basename(line.split("/dev/shm/", 1)[1].split(" (deleted)")[0].strip()))
        except OSError:
            continue
    return held


def remove_unheld_shm(names) -> list:
    """Unlink the Fast DDS /dev/shm entries among `names` that no process has open or mapped.

    Why: besides a domain's RTPS ports, a SIGKILLed participant can leave port queues outside the domain's
    range (measured: one fastrtps_port70xx + its mutex per fault test), which `fastdds shm clean` does not
    treat as zombies either. Whoever knows which entries it created (a test session) removes them here."""
    held = _held_shm_names()
    removed = []
    for name in sorted(names):
        if "fastrtps" not in name or name in held:
            continue
        try:
            os.unlink(os.path.join("/dev/shm", name))
            removed.append(name)
        except OSError:
            pass
    return removed


def remove_stale_domain_ports(domain: int) -> list:
    """Remove the Fast DDS port queues of `domain` (fastrtps_port<P>, its _el lock and sem mutex, with P an
    RTPS port of that domain: 7400 + 250 * domain + 0..249) that no process holds.

    Why: when one participant is SIGKILLed, the survivors that had opened its peers' ports do not unlink
    them at their own clean exit (the dead one still counts as a user), and `fastdds shm clean` ignores a
    port whose _el lock file is gone -- measured: 3 ports + mutexes left per killed agent."""
    lo = 7400 + 250 * int(domain)
    try:
        names = [n for n in os.listdir("/dev/shm") if "fastrtps_port" in n]
    except OSError:
        return []

    def in_domain(name: str) -> bool:
        digits = name.replace("sem.", "").replace("_mutex", "").replace("_el", "")[len("fastrtps_port"):]
        return digits.isdigit() and lo <= int(digits) < lo + 250

    return remove_unheld_shm(n for n in names if in_domain(n))


def fastdds_shm_clean() -> None:
    """Remove stale Fast DDS shared-memory files (left by a SIGKILLed process); live ones stay."""
    exe = shutil.which("fastdds") or os.path.join(os.path.dirname(sys.executable), "fastdds")
    if os.path.exists(exe):
        try:
            subprocess.run([exe, "shm", "clean"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           timeout=20, check=False)
        except (OSError, subprocess.SubprocessError):
            pass
