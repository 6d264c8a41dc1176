"""`python -m bearing_as_sim.bench ros`: what the ROS 2 system costs on this machine, measured in one run.

1. lockstep steps per second, N = 7, cycle, over Fast DDS and with --transport inproc (same agents, one
   process, no ROS);
2. realtime at 50 Hz, N = 7: mean CPU share of an agent process (utime + stime from /proc/<pid>/stat over
   the running phase, fraction of one core) and the missed-deadline rate; beside it, the CPU share of a bare
   rclpy node that only spins, and of one that publishes and receives one small message at 50 Hz -- the
   floor that rclpy itself sets;
3. the largest N among 7, 10, 15, 20, 30, ... that holds 50 Hz realtime with under 1% missed deadlines;
4. signed messages (--auth, docs/ros.md "Authenticated messages"): lockstep steps/s (N = 7) and the agents'
   CPU at 50 Hz realtime (N = 7), each without and with --auth, run back to back, side by side; before them
   the cost of one Ed25519 signature and one verification (PyNaCl, and `cryptography` if installed).
   `--auth-only`: only this part.

`--phases`: also the in-process lockstep run's time per phase (bench/phases.py: per message kind -- the
NeighborMessages in and out, the Measurements in -- and per piece of the agent's maths, beside the World's and
the Network's share), measured in this process; `--inproc-only`: only the in-process lockstep (and --phases).

Ends with one JSON line: lockstep_steps_per_s_dds, lockstep_steps_per_s_inproc, agent_cpu_fraction_50hz,
missed_deadline_rate_50hz, max_n_realtime_50hz (+ the bare-node figures). Targets are printed, not asserted.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from bearing_as_sim.bench.load import load_average, verdict

TARGETS = {"lockstep_steps_per_s_dds": ">= 100", "agent_cpu_fraction_50hz": "<= 0.05",
           "max_n_realtime_50hz": ">= 20"}


def target_met(value, target: str) -> bool | None:
    """Whether `value` meets a TARGETS text (">= 100", "<= 0.05"); None without a figure."""
    if value is None:
        return None
    op, bound = target.split()
    return value >= float(bound) if op == ">=" else value <= float(bound)


def bringup(out: str, domain: int, *args, timeout: float = 600, sampler=None, on_line=None) -> dict:
    """Run one bringup to its end; with `sampler`, call it when the run starts (discovery done) and at each
    progress line (once a second while it runs), and return the first and the last in s["_samples"];
    `on_line(line)` sees every line the bringup prints (after the sampler)."""
    cmd = [sys.executable, "-m", "bearing_as_sim.bringup", "--out", out, "--domain-id", str(domain),
           *[str(a) for a in args]]
    if "--quiet" not in cmd and sampler is None:
        cmd.append("--quiet")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    samples = []
    end = time.monotonic() + timeout
    for line in proc.stdout:  # progress lines arrive once per second: the loop is cheap
        if sampler is not None and (line.startswith("discovery done") or (samples and line.startswith("t="))):
            samples.append(sampler())
        if on_line is not None:
            on_line(line)
        if time.monotonic() > end:
            proc.kill()
            break
    err = proc.stderr.read()
    rc = proc.wait()
    path = os.path.join(out, "summary.json")
    if not os.path.exists(path):
        raise RuntimeError(f"bringup wrote no summary (exit {rc}): {err.strip()[-300:]}")
    with open(path, encoding="utf-8") as fh:
        s = json.load(fh)
    s["_exit"] = rc
    s["_samples"] = [samples[0], samples[-1]] if len(samples) >= 2 else None
    return s


def mean_agent_cpu(s: dict) -> float | None:
    v = [a["cpu_fraction"] for a in s["agents"] if a.get("cpu_fraction") is not None]
    return sum(v) / len(v) if v else None


# ------------------------------------------------------------------------------------- bare nodes
def bare_node(kind: str, seconds: float) -> int:
    """A bare rclpy node (EventsExecutor): 'idle' only spins; '50hz' publishes a Vector3Stamped at 50 Hz
    and receives it on its own subscription (one small message each way per period); 'shadow' receives what
    drone 0 of a running cycle receives (its bearings, proximity and its two neighbours' states) and, on each
    bearings message, publishes a NeighborState and a StepDone (on /bench topics): an agent's messaging
    without its maths."""
    import rclpy
    from geometry_msgs.msg import Vector3Stamped

    from bearing_as_agent.node_lifetime import make_executor, set_parent_death_signal
    from bearing_as_agent.ros_transport import qos_realtime

    set_parent_death_signal()
    rclpy.init()
    node = rclpy.create_node(f"bare_{kind}")
    if kind == "50hz":
        pub = node.create_publisher(Vector3Stamped, "/bench/bare", qos_realtime())
        node.create_subscription(Vector3Stamped, "/bench/bare", lambda _m: None, qos_realtime())
        msg = Vector3Stamped()
        node.create_timer(0.02, lambda: pub.publish(msg))
    elif kind == "shadow":
        from bearing_as_msgs.msg import Bearings, NeighborState, Proximity, StepDone

        q = qos_realtime()
        st, done = NeighborState(), StepDone()
        st.consensus = [0.0] * 7
        p_st = node.create_publisher(NeighborState, "/bench/shadow_state", q)
        p_done = node.create_publisher(StepDone, "/bench/shadow_done", q)

        def on_bearings(m):
            st.step = done.step = m.step
            p_st.publish(st)
            p_done.publish(done)

        node.create_subscription(Bearings, "/drone_0/bearings", on_bearings, q)
        node.create_subscription(Proximity, "/drone_0/proximity", lambda _m: None, q)
        node.create_subscription(NeighborState, "/drone_1/state", lambda _m: None, q)
        node.create_subscription(NeighborState, "/drone_6/state", lambda _m: None, q)
    ex, _ = make_executor()
    ex.add_node(node)
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    rclpy.shutdown()
    return 0


def start_bare(kind: str, seconds: float, domain: int) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return subprocess.Popen([sys.executable, "-m", "bearing_as_sim.bench.ros", "--bare", kind, "--seconds",
                             str(seconds)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


# --------------------------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bearing_as_sim.bench ros", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0") or 0) or 57)
    ap.add_argument("--lockstep-duration", type=float, default=10.0, help="simulated seconds (100 Hz)")
    ap.add_argument("--realtime-duration", type=float, default=20.0, help="seconds at 50 Hz, N = 7")
    ap.add_argument("--maxn-duration", type=float, default=10.0, help="seconds at 50 Hz per N tried")
    ap.add_argument("--ns", default="7,10,15,20,30,40", help="N tried for the 50 Hz limit, in order")
    ap.add_argument("--out", default=None, help="keep the runs' folders here (default: a temp dir)")
    ap.add_argument("--phases", action="store_true", help="also the in-process lockstep's time per phase")
    ap.add_argument("--inproc-only", dest="inproc_only", action="store_true",
                    help="only the in-process lockstep (no DDS, no realtime runs)")
    ap.add_argument("--auth-only", dest="auth_only", action="store_true",
                    help="only the cost of signed messages (part 4)")
    ap.add_argument("--bare", choices=("idle", "50hz", "shadow"), default=None, help=argparse.SUPPRESS)
    ap.add_argument("--seconds", type=float, default=10.0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.bare:
        return bare_node(args.bare, args.seconds)
    from bearing_as_sim.ros.processes import cpu_seconds, fastdds_shm_clean

    root = args.out or tempfile.mkdtemp(prefix="bench_ros_")
    dom = args.domain_id
    res: dict = {"load_average_start": load_average()}
    args.load_start = res["load_average_start"]
    print(f"bench ros: runs in {root}, ROS_DOMAIN_ID {dom}, {os.cpu_count()} cores, load average "
          f"{res['load_average_start']:.2f} (other work on the machine competes for the cores)", flush=True)

    if args.inproc_only:
        return inproc_only(root, dom, args)
    if args.auth_only:
        res.update(auth_cost(root, dom, args))
        res["load_average_end"] = os.getloadavg()[0]
        print(f"load average at the end: {res['load_average_end']:.2f}")
        print(json.dumps(res))
        return 0

    # 1. lockstep throughput
    s = bringup(os.path.join(root, "lockstep_dds"), dom, "--n", 7, "--mode", "lockstep", "--duration",
                args.lockstep_duration)
    res["lockstep_steps_per_s_dds"] = s["steps_per_s"]
    lat = s["latency_ms"] or {}
    print(f"lockstep N=7 dds:    {s['steps_per_s']:.1f} steps/s ({s['steps']} steps, step latency p50 "
          f"{lat.get('p50', float('nan')):.2f} ms p99 {lat.get('p99', float('nan')):.2f} ms, agent CPU "
          f"{mean_agent_cpu(s):.3f} of a core)", flush=True)
    s = bringup(os.path.join(root, "lockstep_inproc"), dom, "--n", 7, "--mode", "lockstep", "--duration",
                args.lockstep_duration, "--transport", "inproc")
    res["lockstep_steps_per_s_inproc"] = s["steps_per_s"]
    print(f"lockstep N=7 inproc: {s['steps_per_s']:.1f} steps/s", flush=True)
    if args.phases:
        res["inproc_phases_us_per_step"] = inproc_phases(args.lockstep_duration)

    # 2. realtime 50 Hz, N = 7, with two bare nodes beside it
    span = args.realtime_duration + 40.0
    bares = {k: start_bare(k, span, dom) for k in ("idle", "50hz", "shadow")}
    # sampled over the bringup's running phase (its summary says when that was, in this clock)
    s = bringup(os.path.join(root, "realtime_n7"), dom, "--n", 7, "--mode", "realtime", "--duration",
                args.realtime_duration, sampler=lambda: {k: (cpu_seconds(p.pid), time.monotonic())
                                                         for k, p in bares.items()})
    c0, c1 = s["_samples"] or ({}, {})
    for k, p in bares.items():
        p.terminate()
        p.wait(timeout=10)
        a, b = c0.get(k, (None, 0.0)), c1.get(k, (None, 0.0))
        ok = None not in (a[0], b[0]) and b[1] > a[1]
        res[f"bare_node_cpu_fraction_{k}"] = (b[0] - a[0]) / (b[1] - a[1]) if ok else float("nan")
    res["agent_cpu_fraction_50hz"] = mean_agent_cpu(s)
    res["missed_deadline_rate_50hz"] = s["missed_deadline_rate"]
    lat = s["latency_ms"] or {}
    print(f"realtime N=7 50 Hz:  agent CPU {res['agent_cpu_fraction_50hz']:.3f} of a core, missed "
          f"{100 * s['missed_deadline_rate']:.2f}% of answers, loop latency p50 {lat.get('p50', 0):.2f} ms p99 "
          f"{lat.get('p99', 0):.2f} ms; bare rclpy node beside it: idle "
          f"{res['bare_node_cpu_fraction_idle']:.3f}, 50 Hz ping {res['bare_node_cpu_fraction_50hz']:.3f}, "
          f"an agent's messages without its maths {res['bare_node_cpu_fraction_shadow']:.3f}", flush=True)

    # 3. the largest N holding 50 Hz with < 1% missed deadlines (N and every smaller N tried); the runs go
    #    on past a failure (the trend is informative) and stop after two failures in a row
    best, failures, broken = None, 0, False
    res["realtime_by_n"] = {}
    for n in [int(v) for v in args.ns.split(",") if v.strip()]:
        if n == 7:
            rate, cpu, ok = s["missed_deadline_rate"], res["agent_cpu_fraction_50hz"], s["_exit"] == 0
        else:
            t = bringup(os.path.join(root, f"realtime_n{n}"), dom, "--n", n, "--mode", "realtime", "--duration",
                        args.maxn_duration, "--discovery-timeout", 120)
            rate, cpu, ok = t["missed_deadline_rate"], mean_agent_cpu(t), t["_exit"] == 0
        holds = bool(ok and rate is not None and rate < 0.01)
        res["realtime_by_n"][n] = {"missed_deadline_rate": rate, "agent_cpu_fraction": cpu, "completed": ok}
        print(f"realtime N={n:<3d} 50 Hz: missed {100 * (rate or 0):.2f}%, agent CPU "
              f"{(cpu or float('nan')):.3f} -> {'holds' if holds else 'does not hold'}", flush=True)
        if holds and not broken:
            best = n
        if not holds:
            broken = True
            failures += 1
            if failures >= 2:
                break
        else:
            failures = 0
    res["max_n_realtime_50hz"] = best
    res.update(auth_cost(root, dom, args))
    fastdds_shm_clean()
    res["load_average_end"] = os.getloadavg()[0]
    print(f"load average at the end: {res['load_average_end']:.2f}")
    for k, target in TARGETS.items():
        print(f"target {k} {target}: measured {res[k]} -> {verdict(target_met(res[k], target), res['load_average_start'])}")
    print(json.dumps({k: res[k] for k in ("lockstep_steps_per_s_dds", "lockstep_steps_per_s_inproc",
                                          "agent_cpu_fraction_50hz", "missed_deadline_rate_50hz",
                                          "max_n_realtime_50hz", "bare_node_cpu_fraction_idle",
                                          "bare_node_cpu_fraction_50hz", "bare_node_cpu_fraction_shadow",
                                          "load_average_start", "load_average_end", *AUTH_KEYS)
                      if k in res}, **({"inproc_phases_us_per_step": res["inproc_phases_us_per_step"]}
                                      if args.phases else {})))
    return 0


AUTH_KEYS = ("ed25519_sign_us", "ed25519_verify_us", "lockstep_steps_per_s_dds_auth", "agent_cpu_fraction_50hz_auth",
             "agent_cpu_auth_increase")


def signature_costs(size: int = 400, reps: int = 2000) -> dict:
    """us per Ed25519 signature and verification of `size` bytes, PyNaCl (what --auth uses) and, when it is
    installed, the `cryptography` package (the alternative)."""
    msg = os.urandom(size)

    def per_call(f) -> float:
        f()
        t0 = time.perf_counter()
        for _ in range(reps):
            f()
        return (time.perf_counter() - t0) / reps * 1e6

    import nacl.signing

    key = nacl.signing.SigningKey.generate()
    sig = key.sign(msg).signature
    out = {"pynacl": (per_call(lambda: key.sign(msg)), per_call(lambda: key.verify_key.verify(msg, sig)))}
    try:
        from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey
    except ImportError:
        return out
    k = Ed25519PrivateKey.generate()
    s2 = k.sign(msg)
    out["cryptography"] = (per_call(lambda: k.sign(msg)), per_call(lambda: k.public_key().verify(s2, msg)))
    return out


def auth_cost(root: str, dom: int, args) -> dict:
    """Part 4: the cost of --auth, each measurement without and with it, back to back."""
    res = {}
    costs = signature_costs()
    for lib, (sign, verify) in costs.items():
        print(f"ed25519 {lib:<12s}: sign {sign:.1f} us, verify {verify:.1f} us (400 bytes)", flush=True)
    res["ed25519_sign_us"], res["ed25519_verify_us"] = costs["pynacl"]
    rows = {}
    for auth in (False, True):
        tag = "auth" if auth else "plain"
        flags = ["--auth"] if auth else []
        s = bringup(os.path.join(root, f"auth_lockstep_{tag}"), dom, "--n", 7, "--mode", "lockstep", "--duration",
                    args.lockstep_duration, *flags)
        t = bringup(os.path.join(root, f"auth_realtime_{tag}"), dom, "--n", 7, "--mode", "realtime", "--duration",
                    args.realtime_duration, *flags)
        rows[tag] = (s["steps_per_s"], mean_agent_cpu(t), t["missed_deadline_rate"])
    for tag, (sps, cpu, missed) in rows.items():
        print(f"--auth {'on ' if tag == 'auth' else 'off'}: lockstep N=7 {sps:.1f} steps/s; realtime N=7 50 Hz agent "
              f"CPU {cpu:.3f} of a core, missed {100 * (missed or 0):.2f}%", flush=True)
    res["lockstep_steps_per_s_dds_auth"] = rows["auth"][0]
    res["agent_cpu_fraction_50hz_auth"] = rows["auth"][1]
    res["lockstep_steps_per_s_dds_plain"] = rows["plain"][0]
    res["agent_cpu_fraction_50hz_plain"] = rows["plain"][1]
    res["agent_cpu_auth_increase"] = rows["auth"][1] / rows["plain"][1] - 1.0
    print(f"--auth costs {100 * res['agent_cpu_auth_increase']:+.1f}% agent CPU at 50 Hz (target <= +20%: "
          f"{verdict(res['agent_cpu_auth_increase'] <= 0.20, getattr(args, 'load_start', load_average()))}) and "
          f"{100 * (rows['auth'][0] / rows['plain'][0] - 1.0):+.1f}% lockstep steps/s", flush=True)
    return res


def inproc_only(root: str, dom: int, args) -> int:
    """The in-process lockstep alone (bringup --transport inproc), and its phases with --phases."""
    s = bringup(os.path.join(root, "lockstep_inproc"), dom, "--n", 7, "--mode", "lockstep", "--duration",
                args.lockstep_duration, "--transport", "inproc")
    res = {"lockstep_steps_per_s_inproc": s["steps_per_s"]}
    print(f"lockstep N=7 inproc: {s['steps_per_s']:.1f} steps/s", flush=True)
    if args.phases:
        res["inproc_phases_us_per_step"] = inproc_phases(args.lockstep_duration)
    res["load_average_end"] = os.getloadavg()[0]
    print(f"load average at the end: {res['load_average_end']:.2f}")
    print(json.dumps(res))
    return 0


def inproc_phases(duration: float) -> dict:
    """The run of `bringup --transport inproc` (N = 7, cycle, AS, seed 0 of the defaults, recorded every 0.1 s)
    in this process, timed per phase; prints the table, returns {phase: us per control step}."""
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params

    from bearing_as_sim.bench import phases
    from bearing_as_sim.engines.distributed import simulate

    params = Params().replace(duration=duration)
    graph = make_graph("cycle", params.n)
    rec = max(1, int(round(0.1 / params.dt)))
    simulate(graph, params.replace(duration=10 * params.dt), [params.seed], "as", record_every=rec)  # imports
    with phases.timing(phases.AGENT_PHASES) as table:
        simulate(graph, params, [params.seed], "as", record_every=rec)
    print("\n".join(phases.report(table, phases.AGENT_PHASES, params.steps, "in-process lockstep N=7 cycle as")),
          flush=True)
    return phases.per_step_us(table, params.steps)


if __name__ == "__main__":
    sys.exit(main())
