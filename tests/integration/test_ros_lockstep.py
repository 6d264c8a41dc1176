"""Lockstep over Fast DDS is deterministic: the ROS system (1 simulator + N agent processes) gives the same
run as the same agents in one process (`--transport inproc` = distributed_backend.simulate run 0).

With R = 2 rounds per step the agents exchange two state messages per step, so the test also checks that
the round protocol (messages buffered by (step, round), never by arrival order) matches the in-process one.
Each test runs the paper's task and the two other formation tasks (yaw-free, with bearing noise and a speed
limit; rotating reference, with a speed limit), the sensing model (120 deg cameras with a 5 m range: the
simulator delivers only the bearings seen, the agents share their measurements and steer their headings) and
the lag vehicle (the agents' observers integrate the odometry the simulator publishes): short runs, the same
numbers in every backend.
"""
import json

import numpy as np
import pytest

from ros_bringup_helpers import bringup_cmd, shm_snapshot, stale_shm, wait_gone

TOL = 1e-9
FINALS = ("lambda4_final", "estimation_error_final", "formation_error_final", "formation_error_yawfree_final",
          "peak_speed")
U_MAX = 1.0
# formation task -> (extra flags, the same as Params fields)
MODES = {
    "oriented": ([], {}),
    "yaw-free": (["--formation-task", "yaw-free", "--bearing-noise", 0.01, "--u-max", U_MAX],
                 {"formation_task": "yaw-free", "bearing_noise": 0.01, "u_max": U_MAX}),
    "rotating": (["--rotation-rate", 0.3, "--u-max", U_MAX], {"rotation_rate": 0.3, "u_max": U_MAX}),
    "sensing": (["--fov", 120, "--sensing-range", 5], {"fov": 120.0, "sensing_range": 5.0}),
    # the lag vehicle: the agents integrate their odometry (/drone_<i>/odom) and filter with the relative
    # velocities in Proximity
    "lag": (["--vehicle", "lag"], {"vehicle": "lag"}),
    # the smooth AS law (K = 3 eigenvectors: the NeighborState layout of distributed.messages.StateLayout(3)) in
    # the recommended configuration: yaw-free task, lag vehicle, speed limit, bearing noise
    "smooth": (["--as-law", "smooth", "--formation-task", "yaw-free", "--vehicle", "lag", "--u-max", U_MAX,
                "--bearing-noise", 0.01],
               {"as_law": "smooth", "formation_task": "yaw-free", "vehicle": "lag", "u_max": U_MAX,
                "bearing_noise": 0.01}),
    # and with the limited camera and the centroid heading law
    "smooth-sensing": (["--as-law", "smooth", "--fov", 120, "--sensing-range", 5, "--yaw-law", "centroid"],
                       {"as_law": "smooth", "fov": 120.0, "sensing_range": 5.0, "yaw_law": "centroid"}),
}
FINALS += ("min_distance", "below_ds_steps")


# The rotating and yaw-free tasks move the same messages as the oriented one over DDS (their maths is checked
# against the distributed backend below, in every mode): their DDS runs are in `make test-slow`.
# make test keeps the paper's mode and the smooth law (which flies the lag vehicle) over DDS; the other modes run
# over DDS in make test-slow (each still equals the distributed backend in process in make test, below)
SLOW_OVER_DDS = ("rotating", "yaw-free", "smooth-sensing", "lag", "sensing")


# Composed agents (--agents-per-process K > 1) hand their states to their co-hosted neighbours in memory
# (bearing_as_agent/local_exchange.py) and to the others over DDS: the same numbers (K = 3 on 5 drones: both
# kinds of link; K = 5: every link in memory), in make test-slow.
# "auth": the same run signed (--auth, DDS only): the in-memory copies between co-hosted agents are not signed,
# the DDS copies are, and the numbers are the unsigned run's.
COMPOSED = [pytest.param("oriented", 3, marks=pytest.mark.slow, id="oriented-k3"),
            pytest.param("auth", 3, marks=pytest.mark.slow, id="auth-k3"),
            pytest.param("smooth", 5, marks=pytest.mark.slow, id="smooth-k5"),
            pytest.param("sensing", 3, marks=pytest.mark.slow, id="sensing-k3")]


@pytest.mark.ros
@pytest.mark.timeout(150)
@pytest.mark.parametrize("mode,k", [pytest.param(m, 1, marks=pytest.mark.slow, id=m) if m in SLOW_OVER_DDS
                                    else pytest.param(m, 1, id=m) for m in MODES] + COMPOSED)
def test_lockstep_dds_equals_inproc(ros_env, spawn, tmp_path, mode, k):
    signed = mode == "auth"
    flags, fields = MODES["oriented" if signed else mode]
    args = ["--n", 5, "--graph", "cycle", "--method", "as", "--mode", "lockstep", "--duration", 1.5,
            "--seed", 3, "--rounds", 2, "--record-every", 5, *flags]
    shm_before = shm_snapshot()
    dds = spawn(bringup_cmd(tmp_path / "dds", *args, "--agents-per-process", k, *(["--auth"] if signed else []),
                            figure=True), env=ros_env, name="dds")
    inproc = spawn(bringup_cmd(tmp_path / "inproc", *args, "--transport", "inproc"), env=ros_env, name="inproc")
    assert inproc.wait(timeout=60) == 0, inproc.stderr_text()
    assert dds.wait(timeout=120) == 0, dds.stderr_text()
    a = json.loads((tmp_path / "dds" / "summary.json").read_text())
    b = json.loads((tmp_path / "inproc" / "summary.json").read_text())
    assert a["transport"] == "dds" and b["transport"] == "inproc"
    assert a["status"] == "completed" and a["steps"] == b["steps"] == 150
    for key in FINALS:
        assert abs(a[key] - b[key]) <= TOL * max(1.0, abs(b[key])), (key, a[key], b[key])
    # the sensing framework's means over the recorded steps (every edge with the default sensor): the same counts
    for key in ("sensing_edges_mean", "rigid_fraction"):
        assert a[key] is not None and a[key] == b[key], (key, a[key], b[key])
    assert np.max(np.abs(np.array(a["p_final"]) - np.array(b["p_final"]))) <= TOL
    assert np.max(np.abs(np.array(a["p_hat_final"]) - np.array(b["p_hat_final"]))) <= TOL
    sa, sb = np.load(tmp_path / "dds" / "series.npz"), np.load(tmp_path / "inproc" / "series.npz")
    for key in ("t", "lambda4", "estimation_error", "formation_error", "max_speed", "lambda4_hat"):
        assert sa[key].shape == sb[key].shape == (31,), key
        np.testing.assert_allclose(sa[key], sb[key], rtol=0, atol=TOL, err_msg=key)
    if "fov" in fields:   # inproc records the sensing series only with the sensing model
        for key in ("sensing_edges", "sensing_rigid"):
            np.testing.assert_array_equal(sa[key], sb[key], err_msg=key)
    # the run is not trivial: the drones moved and the estimate improved
    assert a["estimation_error_final"] < sa["estimation_error"][0]
    assert a["rejected_messages"] == 0
    if signed:   # every receiver took signed messages, and each agent's neighbour states over DDS only from
        # drones in other processes (the co-hosted ones come in memory, unsigned)
        auth = a["auth"]
        assert auth["signed"] is True and auth["accepted"]["sim"], auth
        hosts = {ag["id"]: ag["pid"] for ag in a["agents"]}
        for ag in a["agents"]:
            states = {t for t in auth["accepted"][f"drone_{ag['id']}"] if t.endswith("/state")}
            remote = {f"/drone_{j}/state" for j in ((ag["id"] - 1) % 5, (ag["id"] + 1) % 5)
                      if hosts[j] != ag["pid"]}
            assert states == remote, (ag["id"], states, remote)
    # the agents' steps without odometry, reported in StepDone and summed (none here: lockstep waits for it)
    assert a["odometry_missing"] == b["odometry_missing"] == 0
    assert [ag["odometry_missing"] for ag in a["agents"]] == [0] * 5
    assert a["params"] == b["params"] and all(a["params"][k] == v for k, v in fields.items())
    if "fov" in fields:   # the ROS run honours the camera: with the omnidirectional one the same run differs
        from bearing_as_agent.core.graphs import make_graph
        from bearing_as_agent.core.params import Params
        from bearing_as_sim.engines.distributed import simulate

        P = Params.from_mapping(a["params"])
        omni = simulate(make_graph("cycle", 5), P.replace(fov=360.0, sensing_range=0.0), [3], "as", rounds=2,
                        record_every=5)
        assert abs(omni["estimation_error_final"][0] - a["estimation_error_final"]) > 1e-6
    elif "as_law" in fields:   # the ROS run flies the smooth law: with the paper's law the same run differs
        from bearing_as_agent.core.graphs import make_graph
        from bearing_as_agent.core.params import Params
        from bearing_as_sim.engines.distributed import simulate

        P = Params.from_mapping(a["params"])
        paper = simulate(make_graph("cycle", 5), P.replace(as_law="paper"), [3], "as", rounds=2, record_every=5)
        assert abs(paper["estimation_error_final"][0] - a["estimation_error_final"]) > 1e-6
        assert np.max(np.abs(paper["p_final"][0] - np.array(a["p_final"]))) > 1e-3
    elif "vehicle" in fields:   # the ROS run flies the lag: with the integrator the same run differs
        from bearing_as_agent.core.graphs import make_graph
        from bearing_as_agent.core.params import Params
        from bearing_as_sim.engines.distributed import simulate

        P = Params.from_mapping(a["params"])
        point = simulate(make_graph("cycle", 5), P.replace(vehicle="integrator"), [3], "as", rounds=2, record_every=5)
        assert abs(point["estimation_error_final"][0] - a["estimation_error_final"]) > 1e-6
        assert np.max(np.abs(point["p_final"][0] - np.array(a["p_final"]))) > 1e-3
    elif fields:   # the ROS run honours --u-max and --bearing-noise: without them the same run differs
        from bearing_as_agent.core.graphs import make_graph
        from bearing_as_agent.core.params import Params
        from bearing_as_sim.engines.distributed import simulate

        P = Params.from_mapping(a["params"])
        free = simulate(make_graph("cycle", 5), P.replace(u_max=0.0, bearing_noise=0.0), [3], "as", rounds=2,
                        record_every=5)
        # the CBF, which acts after the limit, does not act in these runs (in-process reference: 0 steps)
        assert free["peak_speed"][0] > U_MAX >= a["peak_speed"] - 1e-9
        if "bearing_noise" in fields:
            clean = simulate(make_graph("cycle", 5), P.replace(bearing_noise=0.0), [3], "as", rounds=2,
                             record_every=5)
            assert abs(clean["estimation_error_final"][0] - a["estimation_error_final"]) > 1e-6
    assert (tmp_path / "dds" / "run.png").stat().st_size > 1000
    # every process has exited and left no Fast DDS shared memory behind
    assert wait_gone([ag["pid"] for ag in a["agents"]] + [a["sim"]["pid"]], 5) == []
    assert stale_shm(shm_before, ros_env["ROS_DOMAIN_ID"]) == []


@pytest.mark.ros
@pytest.mark.timeout(60)
@pytest.mark.parametrize("mode", list(MODES))
def test_inproc_equals_distributed_backend_run0(ros_env, spawn, tmp_path, mode):
    """--transport inproc is run 0 of `experiment --backend distributed` (same simulate, same seed)."""
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_sim.engines.distributed import simulate

    flags, fields = MODES[mode]
    p = spawn(bringup_cmd(tmp_path / "inproc", "--n", 4, "--duration", 0.5, "--seed", 7, "--transport",
                          "inproc", "--rate", 50, *flags), env=ros_env, name="inproc")
    assert p.wait(timeout=50) == 0, p.stderr_text()
    s = json.loads((tmp_path / "inproc" / "summary.json").read_text())
    ref = simulate(make_graph("cycle", 4), Params(n=4, duration=0.5, dt=0.02, seed=7, **fields), [7], "as")
    for key in FINALS:
        assert abs(s[key] - float(ref[key][0])) <= TOL, key
    assert s["dt"] == 0.02 and s["steps"] == 25
    # and the experiment CLI itself: `experiment --backend distributed --seed S --dt 1/RATE`, run 0 (its main,
    # in this process: the command's start-up is not what is compared)
    from bearing_as_sim import experiment

    rc = experiment.main(["--backend", "distributed", "--graphs", "cycle", "--runs", "1", "--n", "4", "--duration",
                          "0.5", "--seed", "7", "--dt", "0.02", "--workers", "1", "--no-progress", "--no-figures",
                          "--out", str(tmp_path / "exp"), *map(str, flags)])
    assert rc == 0
    e = json.loads((tmp_path / "exp" / "summary.json").read_text())["results"]["cycle"]["as"]
    for key in FINALS:
        assert abs(s[key] - e[key]["mean"]) <= TOL, key
