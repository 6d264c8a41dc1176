"""`python -m bearing_as_sim.bench stress --cycles 200`: short bringups stopped at random moments; every process
of each one must exit in time and none may be left behind.

Each cycle starts `python -m bearing_as_sim.bringup` (N = 3..4, lockstep or realtime, one agent per process or
K > 1 per process) on a ROS_DOMAIN_ID of its own (LOCALHOST discovery) and stops it at a random moment --
during discovery, while it runs, or during the final drain (the simulator has ended and the bringup is
stopping the agents) -- in one of four ways:
  sigint        SIGINT to the bringup (Ctrl-C)
  sigterm       SIGTERM to the bringup
  kill          SIGKILL of the bringup: its children must stop on their own (parent-death signal, orphan check)
  group-sigint  SIGINT to the bringup and to every child at once (a terminal's Ctrl-C to one process group;
                a test's teardown)
Every process of the cycle is found in /proc by an environment marker, so nothing escapes the count. This
process is their child subreaper: an orphan's exit status is known too. A process still alive --dump-after
seconds after the stop has its Python stacks saved (py-spy dump) while it is still stuck (before the
bringup's own SIGKILL after its grace period); one alive after --deadline seconds is left behind: its stacks
are saved and it is killed. Fast DDS shared memory of killed processes is removed after each cycle.

Ends with the report (cycles per way, phase, mode and K; slowest exit; processes killed by the bringup;
processes left behind; stacks saved) and one JSON line. Needs py-spy for the stacks (`pip install
py-spy==0.4.3`); without it the stress runs and says so.
"""
from __future__ import annotations

import argparse
import ctypes
import fcntl
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field

KINDS = ("sigint", "sigterm", "kill", "group-sigint")
PHASES = ("discovery", "running", "drain")
MARKER = "BEARING_AS_STRESS_RUN"
PR_SET_CHILD_SUBREAPER = 36
DOMAIN_LOCK_DIR = "/tmp/bearing_as_ros_domains"  # the lock files the test fixtures take (tests/conftest.py)
POLL_S = 0.02


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m bearing_as_sim.bench stress", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cycles", type=int, default=200, help="number of bringups (default 200)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random choices (default 0)")
    p.add_argument("--kinds", default=",".join(KINDS), help=f"ways to stop, comma-separated (default: all of "
                                                            f"{','.join(KINDS)})")
    p.add_argument("--deadline", type=float, default=15.0,
                   help="a process alive this long after the stop is left behind [s] (default 15)")
    p.add_argument("--dump-after", dest="dump_after", type=float, default=4.0,
                   help="save the stacks of every process still alive this long after the stop [s] (default 4; "
                        "the bringup kills what ignores it after 5 s)")
    p.add_argument("--duration", type=float, default=1.0, help="simulated seconds per bringup (default 1)")
    p.add_argument("--out", default=None, help="folder for the cycles' runs, stacks and report.json (default: a "
                                               "new folder in /tmp)")
    p.add_argument("--keep-runs", dest="keep_runs", action="store_true",
                   help="keep every cycle's run folder (default: only those of cycles with a problem)")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="no progress bar")
    return p


# ------------------------------------------------------------------------------------------ /proc
def marked_pids(token: str) -> dict[int, str]:
    """pid -> command line of every live (non-zombie) process whose environment holds MARKER=token."""
    needle = f"{MARKER}={token}\0".encode()
    out = {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/environ", "rb") as fh:
                if needle not in fh.read() + b"\0":
                    continue
            with open(f"/proc/{d}/stat", "rb") as fh:
                if fh.read().rsplit(b")", 1)[1].split()[0] == b"Z":
                    continue
            with open(f"/proc/{d}/cmdline", "rb") as fh:
                out[int(d)] = fh.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except (OSError, IndexError):
            continue
    return out


NODES = ("sim", "agent", "agent_group", "recorder")  # the ROS processes; the bringup and its helpers aside


def role(cmdline: str) -> str:
    """sim, agent, agent_group, recorder, bringup, or helper (git, a figure's subprocess...)."""
    for key, name in (("bearing_as_sim.bringup", "bringup"), ("bearing_as_sim.sim_node", "sim"),
                      ("agent_group", "agent_group"), ("agent_node", "agent"), ("recorder_node", "recorder")):
        if key in cmdline:
            return name
    return "helper"


def reap_orphans(statuses: dict[int, int]) -> None:
    """Reap the orphans re-parented to us (we are their subreaper); keep their exit status. The bringup is
    reaped by its Popen (waitpid on a pid we do not know would steal its status)."""
    for pid in list(statuses):
        if statuses[pid] is not None:
            continue
        try:
            got, status = os.waitpid(pid, os.WNOHANG)
        except ChildProcessError:
            continue  # not our child (still the bringup's)
        if got == pid:
            statuses[pid] = os.waitstatus_to_exitcode(status)


# ------------------------------------------------------------------------------------------ stacks
def py_spy() -> str | None:
    exe = shutil.which("py-spy") or os.path.join(os.path.dirname(sys.executable), "py-spy")
    return exe if os.path.exists(exe) else None


def dump_stacks(pid: int, cmdline: str, path: str) -> bool:
    """Python stacks (and the native ones, where py-spy can) of `pid` into `path`; False without py-spy."""
    exe = py_spy()
    lines = [f"pid {pid}: {cmdline}", f"dumped at {time.strftime('%H:%M:%S')}"]
    try:
        with open(f"/proc/{pid}/stat", encoding="utf-8") as fh:
            lines.append("stat: " + fh.read().strip())
    except OSError:
        pass
    if exe is None:
        lines.append("py-spy missing: pip install py-spy==0.4.3")
    else:
        for extra in ([], ["--native"]):
            try:
                r = subprocess.run([exe, "dump", "--pid", str(pid), *extra], capture_output=True, text=True,
                                   timeout=30)
                lines += [f"--- py-spy dump {' '.join(extra)}".rstrip(), r.stdout, r.stderr]
            except (OSError, subprocess.SubprocessError) as exc:
                lines.append(f"py-spy dump failed: {exc}")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    return exe is not None


# ------------------------------------------------------------------------------------------ domains
def lock_domain(rng: random.Random):
    """A free ROS_DOMAIN_ID (1..101, the range the test fixtures share by flock) and its open lock file."""
    os.makedirs(DOMAIN_LOCK_DIR, exist_ok=True)
    order = list(range(1, 102))
    rng.shuffle(order)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        for dom in order:
            fh = open(os.path.join(DOMAIN_LOCK_DIR, f"{dom}.lock"), "a+")
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                return dom, fh
            except OSError:
                fh.close()
        time.sleep(0.2)
    raise RuntimeError("no free ROS_DOMAIN_ID in 1..101 for 60 s")


# ------------------------------------------------------------------------------------------ a cycle
@dataclass
class Cycle:
    index: int
    kind: str
    phase_aimed: str
    mode: str
    k: int
    n: int
    domain: int = -1
    phase: str = ""                 # where the stop actually landed (discovery / running / drain / after)
    delay_s: float = 0.0            # from the bringup's start to the stop
    exits: dict = field(default_factory=dict)   # "role pid" -> seconds from the stop to its exit
    codes: dict = field(default_factory=dict)   # "role pid" -> exit code where known
    slowest_s: float = 0.0
    stuck: list = field(default_factory=list)   # "role pid" alive after dump_after
    left: list = field(default_factory=list)    # "role pid" alive after the deadline (killed by us)
    killed_by_bringup: list = field(default_factory=list)
    bringup_code: int | None = None
    tracebacks: list = field(default_factory=list)  # logs of the cycle with a Python traceback
    stacks: list = field(default_factory=list)
    error: str = ""


def plan(rng: random.Random, index: int, kinds) -> Cycle:
    mode = rng.choice(("lockstep", "realtime"))
    k = rng.choice((1, 1, 2, 4))  # K = 4 with N = 4: every agent in one process
    n = 4 if k == 4 else rng.choice((3, 4))
    return Cycle(index=index, kind=rng.choice(kinds), phase_aimed=rng.choice(PHASES), mode=mode, k=k, n=n)


def run_cycle(c: Cycle, args, root: str, token_base: str, rng: random.Random, est: dict) -> Cycle:
    run_dir = os.path.join(root, f"cycle-{c.index:04d}")
    os.makedirs(run_dir)
    c.domain, lock = lock_domain(rng)
    token = f"{token_base}-{c.index}"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.pop("ROS_STATIC_PEERS", None)
    env[MARKER] = token
    cmd = [sys.executable, "-m", "bearing_as_sim.bringup", "--n", str(c.n), "--graph", "complete",
           "--mode", c.mode, "--duration", f"{args.duration:g}", "--agents-per-process", str(c.k),
           "--domain-id", str(c.domain), "--discovery-timeout", "30", "--out", os.path.join(run_dir, "run")]
    log = open(os.path.join(run_dir, "bringup.log"), "wb")
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    log.close()
    try:
        _stop_at_random(c, proc, token, run_dir, t0, rng, est)
        _watch_exits(c, proc, token, run_dir, args)
    finally:
        if proc.poll() is None:  # never leave it: our own clean-up
            proc.kill()
            proc.wait()
        c.bringup_code = proc.returncode
        _read_summary(c, run_dir)
        c.tracebacks = _logs_with_traceback(run_dir)
        if c.kind == "kill" or c.left or c.killed_by_bringup or any((v or 0) < 0 for v in c.codes.values()):
            from bearing_as_sim.ros import processes as rp

            rp.remove_stale_domain_ports(c.domain)
        lock.close()
        if not (args.keep_runs or c.stuck or c.left or c.error or c.killed_by_bringup or c.tracebacks):
            shutil.rmtree(run_dir, ignore_errors=True)
    return c


def _log_text(run_dir: str) -> str:
    try:
        with open(os.path.join(run_dir, "bringup.log"), encoding="utf-8", errors="replace") as fh:
            return fh.read()
    except OSError:
        return ""


def _sim_alive(run_dir: str) -> bool | None:
    try:
        with open(os.path.join(run_dir, "run", "processes.json"), encoding="utf-8") as fh:
            pid = int(json.load(fh)["sim"])
    except (OSError, ValueError, KeyError):
        return None
    try:
        with open(f"/proc/{pid}/stat", "rb") as fh:
            return fh.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except OSError:
        return False


def _stop_at_random(c: Cycle, proc, token: str, run_dir: str, t0: float, rng: random.Random, est: dict) -> None:
    """Wait for the aimed phase, then a random part of it, and stop the bringup the cycle's way."""
    if c.phase_aimed == "discovery":
        target = t0 + rng.uniform(0.0, est["discovery_s"])
        cond = lambda: time.monotonic() >= target  # noqa: E731
    elif c.phase_aimed == "running":
        state = {}

        def cond():
            if "t" not in state and "discovery done" in _log_text(run_dir):
                state["t"] = time.monotonic() + rng.uniform(0.0, est["running_s"])
            return "t" in state and time.monotonic() >= state["t"]
    else:
        state = {}

        def cond():  # the simulator has ended: the bringup is stopping the agents
            if "t" not in state and _sim_alive(run_dir) is False:
                state["t"] = time.monotonic() + rng.uniform(0.0, 0.3)
            return "t" in state and time.monotonic() >= state["t"]

    t_disc = None
    give_up = t0 + 90.0
    while proc.poll() is None and not cond() and time.monotonic() < give_up:
        if t_disc is None and "discovery done" in _log_text(run_dir):
            t_disc = time.monotonic()
        time.sleep(POLL_S)
    text = _log_text(run_dir)
    if t_disc is None and "discovery done" in text:
        t_disc = time.monotonic()
    if t_disc is not None:  # keep the estimates of this machine's phase lengths current
        est["discovery_s"] = 0.7 * est["discovery_s"] + 0.3 * (t_disc - t0)
    c.delay_s = time.monotonic() - t0
    if proc.poll() is not None:
        c.phase = "after"
        return
    c.phase = ("discovery" if "discovery done" not in text else
               "drain" if _sim_alive(run_dir) is False else "running")
    if c.kind == "kill":
        proc.kill()
    elif c.kind == "group-sigint":
        proc.send_signal(signal.SIGINT)
        for pid in marked_pids(token):
            if pid != proc.pid:
                try:
                    os.kill(pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
    else:
        proc.send_signal(signal.SIGINT if c.kind == "sigint" else signal.SIGTERM)


def _watch_exits(c: Cycle, proc, token: str, run_dir: str, args) -> None:
    """From the stop on: the time each process of the cycle takes to exit; stacks of the slow ones; kill
    what outlives the deadline."""
    t_stop = time.monotonic()
    seen: dict[int, str] = {}
    statuses: dict[int, int | None] = {}
    dumped = False
    while True:
        alive = marked_pids(token)
        now = time.monotonic()
        for pid, cmdline in alive.items():
            if pid not in seen or role(seen[pid]) == "bringup":  # a child seen between fork and exec
                seen[pid] = cmdline
                if pid != proc.pid:  # the bringup is reaped by its Popen
                    statuses.setdefault(pid, None)
        for pid in seen:
            name = f"{role(seen[pid])} {pid}"
            if pid not in alive and name not in c.exits:
                c.exits[name] = now - t_stop
        proc.poll()
        reap_orphans(statuses)
        if not alive:
            break
        if not dumped and now - t_stop >= args.dump_after:
            # a slow ROS node, caught before the bringup's SIGKILL ends it (the bringup itself may still be
            # writing its figure and summary: only the deadline applies to it)
            dumped = True
            for pid, cmdline in alive.items():
                if role(cmdline) not in NODES:
                    continue
                name = f"{role(cmdline)} {pid}"
                c.stuck.append(name)
                path = os.path.join(run_dir, f"stacks-{role(cmdline)}-{pid}-slow.txt")
                dump_stacks(pid, cmdline, path)
                c.stacks.append(os.path.relpath(path, os.path.dirname(run_dir)))
        if now - t_stop >= args.deadline:
            for pid, cmdline in alive.items():
                name = f"{role(cmdline)} {pid}"
                c.left.append(name)
                path = os.path.join(run_dir, f"stacks-{role(cmdline)}-{pid}-left.txt")
                dump_stacks(pid, cmdline, path)
                c.stacks.append(os.path.relpath(path, os.path.dirname(run_dir)))
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            deadline_kill = time.monotonic() + 5.0
            while marked_pids(token) and time.monotonic() < deadline_kill:
                time.sleep(POLL_S)
            for pid in seen:
                c.exits.setdefault(f"{role(seen[pid])} {pid}", time.monotonic() - t_stop)
            break
        time.sleep(POLL_S)
    proc.wait(timeout=10)
    end = time.monotonic() + 2.0
    while any(v is None for v in statuses.values()) and time.monotonic() < end:
        reap_orphans(statuses)
        time.sleep(POLL_S)
    for pid, code in statuses.items():
        c.codes[f"{role(seen[pid])} {pid}"] = code
    c.codes[f"bringup {proc.pid}"] = proc.returncode
    c.slowest_s = max(c.exits.values(), default=0.0)


def _logs_with_traceback(run_dir: str) -> list[str]:
    """The cycle's logs (bringup and every process) that hold a Python traceback: a stop must be clean."""
    found = []
    for folder, _, files in os.walk(run_dir):
        for name in files:
            if name.endswith(".log"):
                path = os.path.join(folder, name)
                with open(path, encoding="utf-8", errors="replace") as fh:
                    if "Traceback (most recent call last)" in fh.read():
                        found.append(os.path.relpath(path, run_dir))
    return sorted(found)


def _read_summary(c: Cycle, run_dir: str) -> None:
    try:
        with open(os.path.join(run_dir, "run", "summary.json"), encoding="utf-8") as fh:
            s = json.load(fh)
    except (OSError, ValueError):
        return
    c.killed_by_bringup = sorted({f"drone_{a['id']}" for a in s.get("agents", []) if a.get("killed")})
    if (s.get("sim") or {}).get("exit_code") == -signal.SIGKILL:  # only the bringup's stop kills it
        c.killed_by_bringup.append("sim")
    # the exit codes of the bringup's children, which it reaped (a killed bringup writes no summary)
    known = {a["pid"]: a.get("exit_code") for a in s.get("agents", [])}
    known[(s.get("sim") or {}).get("pid")] = (s.get("sim") or {}).get("exit_code")
    for name in c.codes:
        pid = int(name.split(" ")[1])
        if c.codes[name] is None and pid in known:
            c.codes[name] = known[pid]


# ------------------------------------------------------------------------------------------ report
def report(cycles: list[Cycle], root: str, wall: float, have_spy: bool) -> dict:
    for c in cycles:
        c.slowest_s = max(c.exits.values(), default=0.0)
    slow = max(cycles, key=lambda c: c.slowest_s, default=None)
    per_role: dict[str, float] = {}
    for c in cycles:
        for name, s in c.exits.items():
            r = name.split(" ")[0]
            per_role[r] = max(per_role.get(r, 0.0), s)
    out = {
        "cycles": len(cycles),
        "kinds": dict(Counter(c.kind for c in cycles)),
        "phases": dict(Counter(c.phase for c in cycles)),
        "modes": dict(Counter(c.mode for c in cycles)),
        "agents_per_process": dict(Counter(str(c.k) for c in cycles)),
        "processes": sum(len(c.exits) for c in cycles),
        "slowest_exit_s": round(slow.slowest_s, 3) if slow else None,
        "slowest_cycle": slow.index if slow else None,
        "slowest_exit_by_role_s": {k: round(v, 3) for k, v in sorted(per_role.items())},
        "slow_processes": sum(len(c.stuck) for c in cycles),
        "killed_by_bringup": sum(len(c.killed_by_bringup) for c in cycles),
        "left_behind": sum(len(c.left) for c in cycles),
        "exit_codes": dict(Counter(f"{n.split(' ')[0]}:{v}" for c in cycles for n, v in c.codes.items()
                                   if n.split(" ")[0] != "helper")),
        "errors": sum(bool(c.error) for c in cycles),
        "cycles_with_traceback": sum(bool(c.tracebacks) for c in cycles),
        "stacks_saved": sum(len(c.stacks) for c in cycles),
        "wall_s": round(wall, 1),
        "py_spy": have_spy,
        "out": root,
    }
    return out


def write_report(root: str, rep: dict, cycles: list[Cycle]) -> None:
    with open(os.path.join(root, "report.json"), "w", encoding="utf-8") as fh:
        json.dump({"summary": rep, "cycles": [c.__dict__ for c in cycles]}, fh, indent=1)


def print_report(rep: dict, cycles: list[Cycle]) -> None:
    print(f"\n{rep['cycles']} cycles in {rep['wall_s']:.0f} s, {rep['processes']} processes")
    for key in ("kinds", "phases", "modes", "agents_per_process"):
        print(f"  {key:20s} " + ", ".join(f"{k} {v}" for k, v in sorted(rep[key].items())))
    print(f"  slowest exit         {rep['slowest_exit_s']} s (cycle {rep['slowest_cycle']}); by role: "
          + ", ".join(f"{k} {v} s" for k, v in rep["slowest_exit_by_role_s"].items()))
    print(f"  exit codes           " + ", ".join(f"{k} x{v}" for k, v in sorted(rep["exit_codes"].items())))
    print(f"  slow (> dump-after)  {rep['slow_processes']}")
    print(f"  killed by bringup    {rep['killed_by_bringup']}")
    print(f"  left behind          {rep['left_behind']} (target: 0)")
    print(f"  with a traceback     {rep['cycles_with_traceback']} cycles")
    for c in cycles:
        if c.stuck or c.left or c.killed_by_bringup or c.error or c.tracebacks:
            print(f"  cycle {c.index}: {c.kind} in {c.phase} ({c.mode}, N={c.n}, K={c.k}, after {c.delay_s:.2f} s)"
                  f" slow {c.stuck} left {c.left} killed {c.killed_by_bringup} tracebacks {c.tracebacks} "
                  f"{c.error}".rstrip())
    for c in cycles:
        for s in c.stacks:
            print(f"  stacks: {os.path.join(rep['out'], s)}")
    if not rep["py_spy"]:
        print("  note: py-spy is missing, no stacks were taken: pip install py-spy==0.4.3")
    print(json.dumps({k: v for k, v in rep.items() if k != "out"}))


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    kinds = [k for k in args.kinds.split(",") if k]
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        print(f"error: --kinds must be among {','.join(KINDS)}, got {args.kinds!r}", file=sys.stderr)
        return 2
    if args.cycles < 1 or not (0 < args.dump_after < args.deadline) or not args.duration > 0:
        print("error: need --cycles >= 1, 0 < --dump-after < --deadline and --duration > 0", file=sys.stderr)
        return 2
    if args.out and os.path.isdir(args.out) and any(e.startswith("cycle-") for e in os.listdir(args.out)):
        # its cycle folders would collide with this run's (every cycle would fail on them)
        print(f"error: --out {args.out} already holds a stress run's cycles: give a new folder", file=sys.stderr)
        return 2
    # Started in the background by a non-interactive shell (`cmd &`), we inherit SIGINT ignored, and so would
    # every bringup until it installs its own handler: a SIGINT sent then would be lost, which is not what a
    # Ctrl-C in a terminal does. Act as a foreground process: our own Ctrl-C stops the stress too.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    have_spy = py_spy() is not None
    if not have_spy:
        print("warning: py-spy is missing: no stacks of a stuck process will be taken "
              "(pip install py-spy==0.4.3)", file=sys.stderr)
    root = args.out or tempfile.mkdtemp(prefix="bearing-as-stress-")
    os.makedirs(root, exist_ok=True)
    try:  # orphans of a killed bringup become our children: their exit status is known and no one else reaps
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)
    except (OSError, AttributeError):
        pass
    rng = random.Random(args.seed)
    token_base = f"{os.getpid()}-{int(time.time())}"
    est = {"discovery_s": 4.0, "running_s": 1.5}
    bar = None
    if args.progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=args.cycles, unit="cycle", dynamic_ncols=True, file=sys.stderr)
        except ImportError:
            bar = None
    cycles: list[Cycle] = []
    t0 = time.monotonic()
    interrupted = False
    try:
        for i in range(args.cycles):
            c = plan(rng, i, kinds)
            try:
                run_cycle(c, args, root, token_base, rng, est)
            except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
                c.error = f"{type(exc).__name__}: {exc}"
            cycles.append(c)
            write_report(root, report(cycles, root, time.monotonic() - t0, have_spy), cycles)  # so far
            if bar is not None:
                bar.set_postfix(slowest=f"{max(x.slowest_s for x in cycles):.1f}s",
                                left=sum(len(x.left) for x in cycles), slow=sum(len(x.stuck) for x in cycles))
                bar.update(1)
            elif args.progress:
                print(f"cycle {i + 1}/{args.cycles}: {c.kind} in {c.phase}, slowest {c.slowest_s:.2f} s",
                      file=sys.stderr)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        if bar is not None:
            bar.close()
        from bearing_as_sim.ros import processes as rp

        rp.fastdds_shm_clean()
    rep = report(cycles, root, time.monotonic() - t0, have_spy)
    rep["interrupted"] = interrupted
    write_report(root, rep, cycles)
    print_report(rep, cycles)
    return 130 if interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
