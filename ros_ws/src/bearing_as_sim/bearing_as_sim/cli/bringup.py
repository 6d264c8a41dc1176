"""Bring up N drones over ROS 2: `python -m bearing_as_sim.bringup --n 7 --graph cycle --method as
--mode lockstep --duration 60 --seed 0 --out DIR`.

Starts the agents (one process per drone, or K drones' nodes per process with --agents-per-process K) and
the simulator (one process group, parent-death signal), waits for
discovery, relays progress, stops after --duration simulated seconds, shuts every process down and writes
into --out: summary.json, series.npz, trajectory.npz, run.png, params.yaml (the ROS parameter file the
nodes were started with) and logs/ (one log per process). `--record [DIR]` also records the run's topics
into a rosbag2 bag (default OUT/bag; docs/recording.md). `--transport inproc` runs the same agents and world in this process,
without ROS (distributed_backend), for comparison.

Exit codes: 0 completed; 1 a fault (an agent died: the drone is named; discovery failed); 2 bad input
(before any process starts); 130 / 143 after SIGINT / SIGTERM (results so far are written).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import time
from dataclasses import fields

import numpy as np
import yaml

from bearing_as_agent import keystore
from bearing_as_agent.core.params import Params
from bearing_as_agent.distributed.config import DistParams
from bearing_as_agent.process_layout import available_cores, groups, parse_k, process_name
from bearing_as_sim.cli import common as cli_common
from bearing_as_sim.cli import run_summary
from bearing_as_sim.cli.backends import check_vehicle
from bearing_as_sim.cli.common import CliError
from bearing_as_sim.cli.inproc import run_inproc
from bearing_as_sim.cli.log_tail import LogTail
from bearing_as_sim.cli.presets import DEFAULT_PRESET, PRESETS, apply_preset, describe
from bearing_as_sim.cli.ros_params import ros_params_yaml
from bearing_as_sim.engines.distributed import simulate
from bearing_as_sim.ros import processes as rp
from bearing_as_sim.ros.results import keep_up_verdict
from bearing_as_sim.ros.recorder import DEFAULT_MIN_FREE_MB, RecordError, check_target, parse_topics, run_topics

DEFAULT_DURATION = 60.0  # simulated seconds when neither --duration nor the --params file gives one
# The control period when neither --rate nor --dt is given: Params' dt (100 Hz) in lockstep; in realtime a
# wall-clock step of 1/DEFAULT_REALTIME_RATE, which every agent answers in time on a loaded machine.
DEFAULT_REALTIME_RATE = 50.0
DIST_HELP = "distributed-estimator gain (bearing_as_agent.distributed.config)"


# --------------------------------------------------------------------------------------------- CLI
def build_parser():
    parser = cli_common.make_parser("python -m bearing_as_sim.bringup", __doc__.split("\n\n")[0],
                                    multi_graph=False, default_graphs="cycle")
    g = parser.add_argument_group("bringup")
    g.add_argument("--method", choices=("as", "clf"), default=None, help="controller (default: as)")
    g.add_argument("--preset", choices=tuple(PRESETS), default=None,
                   help="named Params values under the flags and the --params file: 'paper' (the paper's, the "
                        "default) or 'recommended' (smooth AS, yaw-free task, the study's vehicle profile; "
                        "bearing_as_sim.cli.presets)")
    g.add_argument("--mode", choices=("lockstep", "realtime"), default=None, help="default: lockstep")
    g.add_argument("--rate", type=float, default=None,
                   help="control rate [Hz]; dt = 1/rate (default: 1/dt = 100 lockstep, "
                        f"{DEFAULT_REALTIME_RATE:g} realtime)")
    g.add_argument("--transport", choices=("dds", "inproc"), default=None, help="default: dds")
    g.add_argument("--agents-per-process", dest="agents_per_process", default=None, metavar="K|auto",
                   help="run K drones' agent nodes in one process, on one executor (each keeps its node name "
                        "and /drone_<i> namespace; a dead process is reported as all of its drones; lockstep "
                        "results are the same for every K). 'auto': one agent process per core, "
                        "K = ceil(N / cores), and the bringup says which K it picked. Default 1: one process "
                        "per drone")
    g.add_argument("--domain-id", dest="domain_id", type=int, default=None,
                   help="ROS_DOMAIN_ID of the run (default: $ROS_DOMAIN_ID, else 0)")
    g.add_argument("--out", default=None, help="output folder (default: results/run-<date>-<mode>)")
    g.add_argument("--step-timeout", dest="step_timeout", type=float, default=None,
                   help="lockstep: an agent silent this long on a step is declared dead [s] (default 1.5)")
    g.add_argument("--discovery-timeout", dest="discovery_timeout", type=float, default=None,
                   help="give up if the processes have not discovered each other after this [s] (default 60)")
    g.add_argument("--record-every", dest="record_every", type=int, default=None,
                   help="record the time series every this many steps (default: 0.1 s of sim time)")
    g.add_argument("--quiet", action="store_const", const=True, default=None, help="no progress lines")
    g.add_argument("--no-figure", dest="no_figure", action="store_const", const=True, default=None,
                   help="skip run.png (matplotlib adds about 3 s of CPU to a run: batch runs and tests)")
    g.add_argument("--auth", action="store_const", const=True, default=None,
                   help="signed messages (docs/ros.md, \"Authenticated messages\"): every message a drone or "
                        "the simulator acts on is signed, and only what verifies is used; a fresh keystore in "
                        "OUT/keys unless --keystore")
    g.add_argument("--keystore", default=None, metavar="DIR",
                   help="with --auth: an existing keystore (python -m bearing_as_sim.keys create DIR --n N)")
    g = parser.add_argument_group("recording (docs/recording.md)")
    g.add_argument("--record", nargs="?", const="", default=None, metavar="DIR",
                   help="record the run's topics into a rosbag2 bag (MCAP) in DIR (default: OUT/bag); DIR must "
                        "be new or empty")
    g.add_argument("--record-topics", dest="record_topics", default=None, metavar="T1,T2,...",
                   help="record only these topics (default: every topic of the run)")
    g.add_argument("--record-min-free-mb", dest="record_min_free_mb", type=float, default=None,
                   help="stop recording (and close the bag cleanly) below this free space [MB] (default 64)")
    g = parser.add_argument_group("distributed estimators")
    for f in fields(DistParams):
        d = getattr(DistParams(), f.name)
        parser.add_argument("--" + f.name.replace("_", "-"), dest=f.name, default=None,
                            type=int if isinstance(d, int) else float, help=f"{DIST_HELP} (default: {d})")
    return parser


def parse_args(argv):
    """argv -> (Params, Graph, DistParams, opts). One-line errors (CliError/ParamError/GraphError)."""
    parser = build_parser()
    params, graphs, ex = cli_common.parse(argv, parser)
    graph = graphs[0]
    preset = ex.get("preset") or DEFAULT_PRESET
    params = apply_preset(params, preset, ex["given"])
    mode = ex.get("mode") or "lockstep"
    changes = {} if "duration" in ex["given"] else {"duration": DEFAULT_DURATION}  # a demo: 60 s, not 200 s
    dt = control_period(params.dt, ex.get("rate"), "dt" in ex["given"], mode)
    if dt != params.dt:
        changes["dt"] = dt
    if changes:
        params = params.replace(**changes)
    dist = DistParams(**{f.name: ex[f.name] for f in fields(DistParams) if ex.get(f.name) is not None})
    # both transports fly the World of the distributed backend: its vehicles, and RotorPy installed if asked
    check_vehicle("distributed", params)
    if ex.get("formation") is not None or ex.get("initial") is not None:
        raise CliError("--formation / --initial are not supported by the bringup yet (use the defaults)")
    for name in ("step_timeout", "discovery_timeout"):
        v = ex.get(name)
        if v is not None and not v > 0:
            raise CliError(f"--{name.replace('_', '-')} must be positive, got {v!r}")
    if ex.get("record_every") is not None and ex["record_every"] < 1:
        raise CliError(f"--record-every must be at least 1, got {ex['record_every']}")
    k = ex.get("agents_per_process")
    if k is not None:
        try:
            k, picked = parse_k(k, graph.n, available_cores())
        except ValueError as e:
            raise CliError(str(e)) from None
        if picked and not ex.get("quiet"):
            print(f"bringup: --agents-per-process auto: K = {k} ({graph.n} drones, {available_cores()} cores)",
                  flush=True)
    domain = ex.get("domain_id")
    if domain is None:
        env_domain = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
        if not env_domain.isdigit():
            raise CliError(f"ROS_DOMAIN_ID={env_domain!r} is not a number")
        domain = int(env_domain)
    if not 0 <= domain <= 232:
        raise CliError(f"--domain-id must be in 0..232, got {domain}")
    out = ex.get("out") or os.path.join("results", time.strftime("run-%Y%m%d-%H%M%S-") + mode)
    opts = dict(method=ex.get("method") or "as", mode=mode, transport=ex.get("transport") or "dds",
                domain_id=domain, out=out, step_timeout=ex.get("step_timeout") or 1.5,
                discovery_timeout=ex.get("discovery_timeout") or 60.0,
                record_every=ex.get("record_every") or max(1, int(round(0.1 / params.dt))),
                quiet=bool(ex.get("quiet")), config_file=ex.get("config_file"),
                agents_per_process=k or 1, preset=preset, figure=not ex.get("no_figure"))
    opts.update(record_opts(ex, out, graph.n, opts["transport"]))
    opts.update(auth_opts(ex, out, graph.n, opts["transport"]))
    cli_common.print_warnings(ex["warnings"])
    return params, graph, dist, opts


def control_period(dt: float, rate: float | None, dt_given: bool, mode: str) -> float:
    """The control period, which is the Euler step dt: 1/--rate if given (it must agree with a --dt given
    too), else the dt given, else Params' dt in lockstep and 1/DEFAULT_REALTIME_RATE in realtime."""
    if rate is None:
        return dt if (dt_given or mode == "lockstep") else 1.0 / DEFAULT_REALTIME_RATE
    if not (rate > 0 and np.isfinite(rate)):
        raise CliError(f"--rate must be a positive number, got {rate!r}")
    if dt_given and abs(1.0 / rate - dt) > 1e-12:
        raise CliError(f"--rate {rate:g} and --dt {dt:g} disagree (the control period is dt = 1/rate)")
    return 1.0 / rate


def auth_opts(ex: dict, out: str, n: int, transport: str) -> dict:
    """--auth, --keystore -> auth, keystore (a path; None: a fresh one in OUT/keys at the start), auth_run.
    A given keystore is loaded whole here (every key of the run), so that a bad one stops the run before any
    process starts."""
    auth, path = bool(ex.get("auth")), ex.get("keystore")
    if path is not None and not auth:
        raise CliError("--keystore needs --auth")
    if auth and transport != "dds":
        raise CliError("--auth signs the messages between processes: it needs --transport dds")
    if auth and path is not None:
        try:
            keystore.load(path, n, keystore.identities(n))
        except keystore.KeystoreError as exc:
            raise CliError(str(exc)) from None
    return {"auth": auth, "keystore": os.path.abspath(path) if path else None, "keystore_given": path is not None,
            "auth_run": os.urandom(16).hex() if auth else ""}


def fresh_keystore(opts: dict, n: int) -> None:
    """--auth without --keystore: a new keystore for this run in OUT/keys (an earlier run's is replaced)."""
    if not opts.get("auth") or opts["keystore_given"]:
        return
    path = os.path.join(opts["out"], "keys")
    if os.path.exists(os.path.join(path, keystore.PUBLIC)):
        shutil.rmtree(path)
    keystore.create(path, n)
    opts["keystore"] = os.path.abspath(path)


def record_opts(ex: dict, out: str, n: int, transport: str) -> dict:
    """--record [DIR], --record-topics, --record-min-free-mb -> record (bag directory or None),
    record_topics, record_min_free_mb. The bag directory must be new or empty (nothing is overwritten)."""
    record, topics, min_free = ex.get("record"), ex.get("record_topics"), ex.get("record_min_free_mb")
    if record is None:
        if topics is not None or min_free is not None:
            raise CliError("--record-topics / --record-min-free-mb need --record")
        return {"record": None, "record_topics": [], "record_min_free_mb": DEFAULT_MIN_FREE_MB}
    if transport != "dds":
        raise CliError("--record records ROS topics: it needs --transport dds")
    bag = record or os.path.join(out, "bag")
    if min_free is not None and not (min_free >= 0 and np.isfinite(min_free)):
        raise CliError(f"--record-min-free-mb must be a non-negative number, got {min_free!r}")
    try:
        check_target(bag)
        topics = parse_topics(topics) if topics is not None else run_topics(n)
    except RecordError as exc:
        raise CliError(str(exc)) from None
    return {"record": bag, "record_topics": topics,
            "record_min_free_mb": DEFAULT_MIN_FREE_MB if min_free is None else float(min_free)}


def launch_plan(argv, python: str) -> tuple[str, list[tuple[str, list[str]]]]:
    """What `ros2 launch bearing_as_sim bringup.launch.py` starts for the bringup flags `argv`: writes the
    run's params.yaml into --out and returns (its path, [(process name, command)]) for the simulator and the
    agent processes, the bringup's own processes (without --record)."""
    params, graph, dist, opts = parse_args(argv)
    if opts["record"]:
        raise CliError("--record is the bringup's: the launch file does not record")
    os.makedirs(opts["out"], exist_ok=True)
    fresh_keystore(opts, graph.n)
    yaml_path = os.path.abspath(os.path.join(opts["out"], "params.yaml"))
    with open(yaml_path, "w", encoding="utf-8") as fh:
        fh.write(ros_params_yaml(params, graph, dist, opts))
    commands = [("sim", rp.sim_command(python, yaml_path))]
    commands += [(process_name(ids), rp.agent_command(python, ids, yaml_path))
                 for ids in groups(graph.n, opts["agents_per_process"])]
    return yaml_path, commands


# ------------------------------------------------------------------------------------------- run
STALE = ("summary.json", "sim_result.json", "series.npz", "trajectory.npz", "run.png", "processes.json",
         "recorder.json")  # of an earlier run
BACKSTOP_S = 5.0  # an agent dead this long without the simulator naming it: stop the run ourselves


class Bringup:
    """One run over ROS 2: the simulator and the agent processes (one per drone, or one per block of K drones)
    in one process group, watched until the simulator exits (or a signal arrives), then stopped, and
    summary.json written."""

    def __init__(self, params, graph, dist, opts):
        self.params, self.graph, self.dist, self.opts = params, graph, dist, opts
        self.out = opts["out"]
        self.group = rp.Group()
        # agent processes by name (drone_<i>, or drones_<a>-<b> for a block) and the drones each one runs
        self.drones_of = {process_name(ids): ids for ids in groups(graph.n, opts.get("agents_per_process", 1))}
        self.agents = list(self.drones_of)
        self.signal = None
        self.cpu_start: dict[str, float] = {}
        self.cpu_end: dict[str, float] = {}
        self.t_run = None
        self.backstop_error = ""
        self.dead_at_sim_exit: list[str] = []   # agent processes already gone when the simulator stopped

    def on_signal(self, signum, _frame):
        self.signal = signum

    def run(self) -> int:
        t0, sim_log = self.start()
        tail = LogTail(sim_log)
        self.watch(tail)
        sig = self.signal  # the one that stopped the run (a second one during the shutdown changes nothing)
        killed = self.stop(tail, sig)
        return self.write_summary(time.monotonic() - t0, killed, sig)

    def start(self) -> tuple[float, str]:
        """params.yaml, the simulator and the agents, processes.json; returns (start time, simulator log)."""
        os.makedirs(os.path.join(self.out, "logs", "ros"), exist_ok=True)
        for stale in STALE:
            if os.path.exists(os.path.join(self.out, stale)):
                os.remove(os.path.join(self.out, stale))
        fresh_keystore(self.opts, self.graph.n)
        yaml_path = os.path.join(self.out, "params.yaml")
        with open(yaml_path, "w", encoding="utf-8") as fh:
            fh.write(self.params_yaml())
        env = rp.ros_env(self.opts["domain_id"], os.path.join(self.out, "logs", "ros"))
        py = sys.executable
        t0 = time.monotonic()
        sim_log = os.path.join(self.out, "logs", "sim.log")
        self.group.spawn("sim", rp.sim_command(py, yaml_path), env, sim_log)
        for name, ids in self.drones_of.items():
            self.group.spawn(name, rp.agent_command(py, ids, yaml_path), env,
                             os.path.join(self.out, "logs", f"{name}.log"))
        if self.opts["record"]:
            self.group.spawn("recorder", [py, "-m", "bearing_as_sim.ros.recorder_node", "--ros-args",
                                          "--params-file", yaml_path], env,
                             os.path.join(self.out, "logs", "recorder.log"))
        with open(os.path.join(self.out, "processes.json"), "w", encoding="utf-8") as fh:
            # every drone by name too (drone_<i>: the pid of the process that runs it)
            json.dump({"bringup": os.getpid(), "pgid": self.group.pgid,
                       **{k: p.pid for k, p in self.group.procs.items()},
                       **{f"drone_{i}": self.group.procs[k].pid for k, ids in self.drones_of.items() for i in ids}},
                      fh)
        say(f"started simulator and {self.graph.n} agents in {len(self.agents)} processes (domain "
            f"{self.opts['domain_id']}, logs in "
            f"{os.path.join(self.out, 'logs')}); waiting for discovery")
        return t0, sim_log

    def params_yaml(self) -> str:
        """params.yaml; with --record, the recorded topics for every node (each publisher waits for the
        recorder's reader on them) and the recorder's own section."""
        text = ros_params_yaml(self.params, self.graph, self.dist, self.opts)
        if not self.opts["record"]:
            return text
        doc = yaml.safe_load(text)
        doc["/**"]["ros__parameters"]["record_topics"] = ",".join(self.opts["record_topics"])
        doc["/recorder"] = {"ros__parameters": {
            "bag_dir": os.path.abspath(self.opts["record"]), "n": self.graph.n,
            "status_file": os.path.abspath(os.path.join(self.out, "recorder.json")),
            "record_min_free_mb": float(self.opts["record_min_free_mb"])}}
        return yaml.safe_dump(doc, sort_keys=False)

    def watch(self, tail: LogTail) -> None:
        """Relay the simulator's log until it exits or a signal arrives; if an agent died and the simulator
        has not named it after BACKSTOP_S, record the fault and stop the simulator."""
        agent_death_seen = None
        while True:
            for line in tail.lines():
                self.relay(line)
            if self.signal is not None or self.group.procs["sim"].poll() is not None:
                self.dead_at_sim_exit = [a for a in self.agents if self.group.procs[a].poll() is not None]
                return
            dead = [a for a in self.agents if self.group.procs[a].poll() is not None]
            if dead and agent_death_seen is None:
                agent_death_seen = time.monotonic()
            if agent_death_seen is not None and time.monotonic() - agent_death_seen > BACKSTOP_S:
                # backstop: the simulator should have named the drone by now (it watches the messages)
                self.backstop_error = (f"{', '.join(self.drone_names(dead))} exited (code "
                                       f"{', '.join(str(self.group.procs[a].returncode) for a in dead)}) and "
                                       f"the simulator did not notice within {BACKSTOP_S:g} s")
                say(f"error: {self.backstop_error}; stopping", err=True)
                self.group.stop(["sim"], signal.SIGINT)
                return
            time.sleep(0.05)

    def stop(self, tail: LogTail, sig) -> list[str]:
        """Stop every process (the simulator first, by SIGINT, after a signal), relay the log's last lines
        and clean up after a killed process; returns the names of those that had to be killed."""
        if sig is not None:
            say(f"received {signal.Signals(sig).name}: stopping every process", err=True)
            self.sample_cpu(self.cpu_end, self.agents)
            self.group.stop(["sim"], signal.SIGINT, grace=5.0)  # SIGINT: the sim flushes its results
        else:
            self.sample_cpu(self.cpu_end, self.agents)
        for line in tail.lines():
            self.relay(line)
        killed = []
        if "recorder" in self.group.procs:
            # the recorder last: it stores what the others sent until they are gone, then closes the bag
            killed += self.group.stop(["sim"] + self.agents, signal.SIGTERM, grace=5.0)
            self.sample_cpu(self.cpu_end, ["recorder"])
            killed += self.group.stop(["recorder"], signal.SIGINT, grace=20.0)
        killed += self.group.stop_all(grace=5.0)
        if killed or any((p.returncode or 0) < 0 for p in self.group.procs.values()):
            # a process that died by a signal other than our orderly SIGTERM/SIGINT (e.g. SIGKILL) leaves
            # its Fast DDS shared memory behind: remove the stale entries (live ones are left alone)
            rp.fastdds_shm_clean()
            rp.remove_stale_domain_ports(self.opts["domain_id"])
        return killed

    def sample_cpu(self, into: dict, names) -> None:
        now = time.monotonic()
        into["_t"] = now
        for k in names:
            v = rp.cpu_seconds(self.group.procs[k].pid)
            if v is not None:
                into[k] = v

    def relay(self, line: str) -> None:
        if line.startswith("progress "):
            if not self.opts["quiet"]:
                say(line[len("progress "):])
        elif line.startswith("error:"):
            say(line, err=True)
        elif "all agents ready" in line and self.t_run is None:
            self.t_run = time.monotonic()
            self.sample_cpu(self.cpu_start, [k for k in self.group.procs if k != "sim"])
            say("discovery done: running")

    def write_summary(self, wall: float, killed, sig) -> int:
        res = run_summary.read_sim_result(self.out)
        res = run_summary.with_dead_processes(res, [i for a in self.dead_at_sim_exit for i in self.drones_of[a]])
        sim = self.group.procs["sim"]
        status, error, code = run_summary.outcome(res, sim.returncode, sig, self.backstop_error)
        agents = self.agent_entries(res, killed)
        summary = run_summary.summary(self.params, self.graph, self.dist, self.opts, res, status, error, wall,
                                      agents, code)
        summary["sim"] = {"pid": sim.pid, "exit_code": sim.returncode, "log": "logs/sim.log"}
        by_drone, accepted = {}, {}
        for a in self.agents:
            by_drone.update(agent_counts(self.group.logs[a], "rejected"))
            accepted.update({f"drone_{i}": c for i, c in agent_counts(self.group.logs[a], "accepted").items()})
        for entry in summary["agents"]:
            entry["rejected_by_reason"] = by_drone.get(entry["id"])
        summary["rejected_by_reason"] = run_summary.rejected_by_reason(
            list(by_drone.values()) + [res.get("sim_rejected_by_reason") or {}])
        summary["auth"] = {"signed": self.opts["auth"], "keystore": self.opts["keystore"]}
        if self.opts["auth"]:
            # what each receiver accepted, by topic, and what each topic's owner published: a receiver can
            # never have accepted more than its owner sent (a forged message never verifies)
            published = dict(res.get("published") or {})
            for a in self.agents:
                published.update(agent_published(self.group.logs[a]))
            summary["auth"].update(accepted={"sim": res.get("sim_accepted"), **accepted}, published=published)
        if self.opts["record"]:
            summary["record"], summary["recording"] = self.record_summary(res)
            if summary["recording"]["error"]:
                say(f"error: {summary['recording']['error']}", err=True)
        finish(self.out, summary, self.opts["figure"])
        if code == 1 and error:
            say(f"error: {error}", err=True)
        return code


    def drone_names(self, procs) -> list[str]:
        """Agent process names -> the drones they run (a dead block is all of its drones)."""
        return [f"drone_{i}" for k in procs for i in self.drones_of[k]]

    def agent_entries(self, res: dict, killed) -> list[dict]:
        """summary.json's per-drone entries; a drone's CPU is its process's CPU divided by the drones it runs."""
        proc_of = {i: k for k, ids in self.drones_of.items() for i in ids}
        procs = {}
        start, end = ({"_t": d["_t"]} if "_t" in d else {} for d in (self.cpu_start, self.cpu_end))
        for i, k in proc_of.items():
            procs[f"drone_{i}"] = self.group.procs[k]
            for src, dst in ((self.cpu_start, start), (self.cpu_end, end)):
                if k in src:
                    dst[f"drone_{i}"] = src[k] / len(self.drones_of[k])
        agents = run_summary.agent_entries(self.graph, procs, self.drone_names(killed), res, start, end)
        for a in agents:
            k = proc_of[a["id"]]
            a["log"], a["process_drones"] = os.path.join("logs", f"{k}.log"), len(self.drones_of[k])
        return agents

    def record_summary(self, res: dict | None) -> tuple[dict, dict]:
        """{topic: {published, recorded}} and the recording's facts. Published counts come from the
        publishers: the simulator's sim_result.json and the agents' `published {...}` log line at exit;
        recorded counts from the recorder (what it stored in the bag)."""
        published = dict((res or {}).get("published") or {})
        for a in self.agents:
            published.update(agent_published(self.group.logs[a]))
        try:
            with open(os.path.join(self.out, "recorder.json"), encoding="utf-8") as fh:
                rec = json.load(fh)
        except (OSError, ValueError):
            rec = {"recorded": {}, "error": "the recorder wrote no status (see logs/recorder.log)"}
        recorded = rec.get("recorded") or {}
        table = {t: {"published": published.get(t), "recorded": int(recorded.get(t, 0))}
                 for t in self.opts["record_topics"]}
        cpu = None
        if "recorder" in self.cpu_end and "recorder" in self.cpu_start:
            cpu = self.cpu_end["recorder"] - self.cpu_start["recorder"]
        bag = self.opts["record"]
        size = sum(os.path.getsize(os.path.join(bag, f)) for f in os.listdir(bag)) if os.path.isdir(bag) else 0
        return table, {"bag": os.path.abspath(bag), "bytes": size, "error": rec.get("error") or "",
                       "recorder_cpu_s": cpu, "log": "logs/recorder.log"}


def agent_published(log_path: str) -> dict:
    """The `published {...}` lines of an agent process's log (one per node, written when it exits), merged
    (the topics of different drones are different)."""
    out = {}
    try:
        with open(log_path, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.startswith("published {"):
                    try:
                        out.update(json.loads(line[len("published "):]))
                    except ValueError:
                        pass
    except OSError:
        pass
    return out


def agent_counts(log_path: str, what: str) -> dict:
    """{drone: {key: count}} from the `<what> drone <i> {...}` lines of an agent process's log (one per node,
    written when it exits): `rejected` by reason, `accepted` (--auth) by topic."""
    out = {}
    head = f"{what} drone "
    try:
        with open(log_path, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.startswith(head):
                    try:
                        i, counts = line[len(head):].split(" ", 1)
                        out[int(i)] = json.loads(counts)
                    except ValueError:
                        pass
    except OSError:
        pass
    return out


def say(text: str, err: bool = False) -> None:
    print(text, file=sys.stderr if err else sys.stdout, flush=True)


def finish(out: str, summary: dict, figure: bool = True) -> None:
    """Figure from the series (if any, unless --no-figure), then summary.json last (its presence means
    'done'), and the result line on stdout."""
    series_path = os.path.join(out, "series.npz")
    if figure and os.path.exists(series_path):
        try:
            # matplotlib costs over a second of start-up: imported only when a run has a figure to draw
            from bearing_as_sim.cli.figures import run_figure

            with np.load(series_path) as z:
                series = {k: z[k] for k in z.files}
            if series["t"].size > 1:
                run_figure(series, os.path.join(out, "run.png"),
                           title=f"{summary['method']} on {summary['graph']} (n={summary['n']}, "
                                 f"{summary['mode']}, {summary['transport']})",
                           sensing=Params.from_mapping(summary["params"]).sensing_limited)
        except Exception as exc:  # noqa: BLE001 - a figure failure must not lose the summary
            say(f"warning: no figure: {exc}", err=True)
    say(run_summary.result_line(run_summary.write(out, summary), summary))
    verdict = keep_up_verdict(summary)
    if verdict:
        say(verdict)


def main(argv=None) -> int:
    def _main(av):
        params, graph, dist, opts = parse_args(av)
        say(f"bringup: {describe(opts['preset'], params)}; method {opts['method']}, {graph.name} graph of "
            f"{graph.n} drones, {opts['mode']} over {opts['transport']}")
        if opts["transport"] == "inproc":
            finish(opts["out"], run_inproc(params, graph, dist, opts, simulate), opts["figure"])
            return 0
        b = Bringup(params, graph, dist, opts)
        signal.signal(signal.SIGINT, b.on_signal)
        signal.signal(signal.SIGTERM, b.on_signal)
        return b.run()

    return cli_common.run_cli(_main, argv)
