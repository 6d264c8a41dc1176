"""The ROS system across three "machines": Linux network namespaces joined by veth pairs to a bridge in a
fourth (netns_helpers.Lan). The simulator runs in one, the agents alternate between the other two, so most
graph edges and every simulator-agent link cross the bridge as real UDP.

Each node is started as the compose file / launch file start it -- its console script with
`--ros-args --params-file` the bringup's own ROS params YAML (`cli.bringup.ros_params_yaml`) -- via
`ip netns exec`, with discovery by ROS_STATIC_PEERS (the other namespaces' addresses) and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. /dev/shm is shared by the namespaces, but Fast DDS only uses shared
memory with participants of its own host id, a hash of the host's non-loopback IPv4 addresses, which differ
per namespace: between namespaces the data goes over the veths, whose packet counters the test reads.

Lockstep is deterministic, so the run must equal the same configuration run in one process
(`bringup --transport inproc`) bit for bit: summary metrics and every series.npz array.

Skipped, with the reason, where network namespaces cannot be created (not root / no CAP_NET_ADMIN).
"""
from __future__ import annotations

import json
import os
import re
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import netns_helpers
from ros_bringup_helpers import bringup_cmd

N = 5
RUN_ARGS = ["--n", N, "--graph", "cycle", "--method", "as", "--mode", "lockstep", "--duration", 3.0,
            "--seed", 3, "--record-every", 10, "--discovery-timeout", 40, "--quiet"]
STEPS = 300  # 3.0 s at the lockstep default of 100 Hz
HOSTS = ("sim", "a", "b")
SEGMENT = re.compile(r"fastrtps_[0-9a-f]{16}")  # a participant's data segment (ports are fastrtps_port<n>)
FINALS = ("steps", "lambda4_final", "lambda5_final", "estimation_error_final", "formation_error_final",
          "peak_speed", "p_final", "p_hat_final", "rejected_messages")


def agent_host(i: int) -> str:
    return "a" if i % 2 == 0 else "b"  # alternate: on the cycle only the edge (N-1, 0) stays inside one host


def node_cmd(script: str, module: str) -> list[str]:
    """The venv's console script (as `ros2 run` / compose start it), else `python -m module`."""
    exe = Path(sys.executable).with_name(script)
    return [str(exe)] if exe.is_file() else [sys.executable, "-m", module]


@pytest.fixture
def lan():
    reason = netns_helpers.unavailable_reason()
    if reason:
        pytest.skip(reason)
    veths_before = netns_helpers.root_veths()
    lan = netns_helpers.Lan(list(HOSTS))
    try:
        assert netns_helpers.root_veths() == veths_before, "a veth end appeared in the root namespace"
        yield lan
    finally:
        left = lan.close()
        leaked = netns_helpers.root_veths() - veths_before
        assert not left, f"network namespaces still there after teardown: {left}"
        assert not leaked, f"veth interfaces left in the root namespace: {sorted(leaked)}"


def shm_segments(pid: int) -> tuple[set, set]:
    """(own, mapped) Fast DDS shared-memory segments of a process: the one it created (it holds the segment's
    `_el` lock file open) and every segment it has mapped (its own and those of the peers it writes to)."""
    fd_dir = f"/proc/{pid}/fd"
    opened = set()
    for fd in os.listdir(fd_dir):
        try:
            opened.add(os.path.basename(os.readlink(os.path.join(fd_dir, fd))))
        except OSError:  # closed meanwhile
            pass
    own = {name[:-3] for name in opened if name.endswith("_el") and SEGMENT.fullmatch(name[:-3])}
    with open(f"/proc/{pid}/maps", encoding="utf-8") as fh:
        mapped = {os.path.basename(line.split()[-1]) for line in fh if "/dev/shm/" in line}
    return own, {name for name in mapped if SEGMENT.fullmatch(name)}


def write_params(out: Path) -> Path:
    """The bringup's ROS params YAML for RUN_ARGS, with the simulator writing into `out`."""
    from bearing_as_sim.cli.bringup import parse_args, ros_params_yaml

    params, graph, dist, opts = parse_args([str(a) for a in RUN_ARGS] + ["--out", str(out)])
    out.mkdir(parents=True)
    path = out / "params.yaml"
    path.write_text(ros_params_yaml(params, graph, dist, opts))
    return path


def wait_exit(proc, timeout: float) -> int | None:
    end = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < end:
        time.sleep(0.05)
    return proc.poll()


@pytest.mark.ros
@pytest.mark.slow   # three network namespaces and a bringup across them: `make test-slow`
@pytest.mark.timeout(120)
def test_lockstep_across_network_namespaces_equals_one_process(lan, ros_env, spawn, tmp_path):
    t0 = time.monotonic()
    # only the subnet is routable inside the namespaces: nothing can go to any other address
    for host in HOSTS:
        assert lan.routes(host) == [f"{netns_helpers.SUBNET}.0/24 dev eth0 proto kernel scope link src "
                                    f"{lan.address[host]}"], lan.routes(host)
    ref = spawn(bringup_cmd(tmp_path / "ref", *RUN_ARGS, "--transport", "inproc"), env=ros_env, name="inproc")

    out = tmp_path / "netns"
    params_file = write_params(out)
    before = {h: lan.counters(h) for h in HOSTS}

    def env_for(host: str) -> dict:
        return dict(ros_env, ROS_STATIC_PEERS=lan.peers_of(host), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                    BEARING_AS_PARENT_PID=str(os.getpid()))

    sim = spawn(lan.exec_prefix("sim") + node_cmd("sim_node", "bearing_as_sim.sim_node")
                + ["--ros-args", "--params-file", params_file], env=env_for("sim"), name="sim")
    agents = [spawn(lan.exec_prefix(agent_host(i)) + node_cmd("agent_node", "bearing_as_agent.agent_node")
                    + ["--ros-args", "-r", f"__ns:=/drone_{i}", "--params-file", params_file],
                    env=env_for(agent_host(i)), name=f"drone_{i}") for i in range(N)]

    # while the run goes on: which shared memory does each node use? Only segments of its own namespace.
    end = time.monotonic() + 60
    while "all agents ready" not in sim.stdout_text() and sim.poll() is None and time.monotonic() < end:
        time.sleep(0.02)
    assert "all agents ready" in sim.stdout_text(), f"no discovery: rc={sim.poll()}\n{sim.stdout_text()[-3000:]}"
    nodes = {"sim": sim, **{f"drone_{i}": a for i, a in enumerate(agents)}}
    host_of = {"sim": "sim", **{f"drone_{i}": agent_host(i) for i in range(N)}}
    segs = {k: shm_segments(p.pid) for k, p in nodes.items()}
    owner = {seg: host_of[k] for k, (own, _) in segs.items() for seg in own}
    assert len(owner) == len(nodes), f"expected one own segment per node: {segs}"
    crossing = {k: sorted(m for m in mapped if owner.get(m) != host_of[k]) for k, (_, mapped) in segs.items()}
    assert not any(crossing.values()), f"shared memory used across namespaces: {crossing}"
    # ... whereas the agents inside one namespace do share memory (so the check above can see it)
    assert any(len(segs[f"drone_{i}"][1]) > 1 for i in range(0, N, 2)), segs

    assert wait_exit(sim, 90) == 0, f"simulator: rc={sim.poll()}\n{sim.stdout_text()[-3000:]}"
    for a in agents:
        a.send_signal(signal.SIGINT)  # an ordered stop: rclpy shuts down and frees its shared memory
    for a in agents:
        assert wait_exit(a, 15) == 0, f"{a.name}: rc={a.poll()}\n{a.stderr_text()[-2000:]}"
    after = {h: lan.counters(h) for h in HOSTS}
    assert ref.wait(timeout=60) == 0, ref.stderr_text()

    res = json.loads((out / "sim_result.json").read_text())
    want = json.loads((tmp_path / "ref" / "summary.json").read_text())
    assert res["status"] == "completed" and res["steps"] == STEPS, res.get("error")
    for key in FINALS:
        assert res[key] == want[key], (key, res[key], want[key])  # exact: same floats, bit for bit
    with np.load(out / "series.npz") as got, np.load(tmp_path / "ref" / "series.npz") as exp:
        assert sorted(got.files) == sorted(exp.files)
        for key in exp.files:
            # the same bytes: equal floats, and NaN where the reference has NaN (lambda4_hat before the
            # estimators have a positive moment estimate)
            assert got[key].dtype == exp[key].dtype and got[key].shape == exp[key].shape, key
            assert got[key].tobytes() == exp[key].tobytes(), (key, got[key], exp[key])
        assert got["t"].size == STEPS // 10 + 1
        # not a trivial run: the estimate improved, and the estimators produced values to compare
        assert got["estimation_error"][-1] < got["estimation_error"][0]
        assert np.isfinite(got["lambda4_hat"]).any()

    # real UDP across the bridge: every lockstep step is at least one message each way on every veth
    grown = {h: {k: after[h][k] - before[h][k] for k in after[h]} for h in HOSTS}
    print(f"\nnetns run: {time.monotonic() - t0:.1f} s wall; veth eth0 counters grown by {grown}")
    for host in HOSTS:
        assert grown[host]["rx_packets"] >= STEPS and grown[host]["tx_packets"] >= STEPS, (host, grown[host])
