"""ROS transport pieces that need no running DDS: message <-> dataclass conversions are exact and reusable,
measurement checks reject what must never reach an estimator, msg_to_dict matches the message's fields, the
bringup's ROS parameter file parses back to the same values."""
import math

import numpy as np
import pytest

from bearing_as_agent.distributed.messages import Measurements, NeighborMessage
from bearing_as_agent import ros_transport as rt  # imports rclpy / the messages lazily
from ros_msg_helpers import bearings_msg, odometry_msg, proximity_msg, seconds_from_stamp

# the message types need the built bearing_as_msgs: skipped (or failed under BEARING_AS_REQUIRE_ROS=1) without
pytestmark = pytest.mark.ros


def test_state_roundtrip_is_bit_exact_and_message_reuse_is_safe():
    rng = np.random.default_rng(1)
    reused = None
    for step in range(3):
        m = NeighborMessage(sender=4, step=step, round=2, p_hat=tuple(rng.normal(size=3)),
                            x=tuple(rng.normal(size=3)), consensus=tuple(rng.normal(size=7)))
        reused = rt.state_msg(m, 0.37 * step, reused)
        back = rt.message_from_state(reused)
        assert back.tag == (step, 2) and back.sender == 4
        for f in ("p_hat", "x", "consensus"):
            assert np.array_equal(np.asarray(getattr(back, f)), np.asarray(getattr(m, f))), f
        # the returned arrays are copies: refilling the message must not change an accepted message
        before = np.array(back.consensus)
        rt.state_msg(NeighborMessage(4, 9, 9, (0.0,) * 3, (0.0,) * 3, (0.0,) * 7), 0.0, reused)
        assert np.array_equal(np.asarray(back.consensus), before)


def test_measurements_roundtrip_exact():
    rng = np.random.default_rng(2)
    beta = rng.normal(size=(2, 3))
    beta /= np.linalg.norm(beta, axis=1, keepdims=True)
    meas = Measurements(drone=3, step=11, neighbor_ids=(2, 4), bearings=beta, applied_velocity=rng.normal(size=3),
                        prox_ids=(1, 4), prox_rel=rng.normal(size=(2, 3)), weights=np.array([0.25, 1.0]),
                        heading=-2.5)
    ids, b, pids, prel, prel_v, w, psi = rt.measurement_arrays(meas)
    assert prel_v is None       # the integrator's: no relative velocities, an empty sequence on the wire
    bm = bearings_msg(3, 11, 0.11, ids, b, weights=w, heading=psi)
    pm = proximity_msg(3, 11, 0.11, pids, prel)
    om = odometry_msg(3, 0.11, rng.normal(size=3), meas.applied_velocity, psi)
    assert rt.check_measurement(bm, 3, [2, 4]) is None and rt.check_measurement(pm, 3, [2, 4]) is None
    assert rt.check_odometry(om, 3) is None and rt.stamp_step(om.header, 0.01) == 11
    assert rt.measurements_from_msgs(bm, pm).applied_velocity is None    # no odometry: missing, not zero
    assert rt.measurements_from_msgs(bm, pm).prox_rel_v is None
    back = rt.measurements_from_msgs(bm, pm, om)
    assert back.drone == 3 and back.step == 11 and back.neighbor_ids == (2, 4) and back.prox_ids == (1, 4)
    assert np.array_equal(back.bearings, beta) and np.array_equal(back.prox_rel, meas.prox_rel)
    assert np.array_equal(back.applied_velocity, meas.applied_velocity)
    assert np.array_equal(back.weights, meas.weights) and back.heading == -2.5
    assert bm.header.frame_id == "world" and bm.header.stamp.sec == 0 and bm.header.stamp.nanosec == 110_000_000


@pytest.mark.parametrize("edit, words", [
    (lambda m: setattr(m, "id", 5), "drone 5"),
    (lambda m: setattr(m, "neighbor_ids", [2, 5]), "neighbours"),
    (lambda m: setattr(m, "neighbor_ids", [4, 2]), "sorted subset"),
    (lambda m: setattr(m, "weights", [1.0]), "weights"),
    (lambda m: setattr(m, "heading", math.nan), "non-finite"),
    (lambda m: setattr(m, "bearings", [1.0, 0.0, 0.0]), "bearing numbers"),
    (lambda m: m.bearings.__setitem__(1, math.nan), "non-finite"),
])
def test_bad_bearings_are_rejected(edit, words):
    m = bearings_msg(3, 0, 0.0, (2, 4), np.tile([1.0, 0.0, 0.0], (2, 1)))
    edit(m)
    why = rt.check_measurement(m, 3, [2, 4])
    assert why is not None and words in why


def test_a_sensed_subset_is_accepted():
    """With a limited camera the simulator delivers only the neighbours seen: a sorted subset (or none)."""
    for ids in ((4,), ()):
        m = bearings_msg(3, 0, 0.0, ids, np.tile([1.0, 0.0, 0.0], (len(ids), 1)),
                            weights=[0.5] * len(ids), heading=1.0)
        assert rt.check_measurement(m, 3, [2, 4]) is None


def test_bad_proximity_is_rejected():
    m = proximity_msg(3, 0, 0.0, (1,), np.zeros((1, 3)))
    m.rel_positions = [0.0, 0.0]
    assert "proximity numbers" in rt.check_measurement(m, 3, [2, 4])
    m = proximity_msg(3, 0, 0.0, (1,), np.array([[0.0, math.nan, 0.0]]))
    assert "non-finite" in rt.check_measurement(m, 3, [2, 4])


def test_msg_to_dict_follows_the_fields():
    from bearing_as_msgs.msg import StepDone

    m = StepDone(id=2, step=7, status=StepDone.DONE)
    m.velocity[:] = [1.0, 2.0, 3.0]
    m.lambda4_hat = math.nan
    d = rt.msg_to_dict(m)
    assert list(d) == list(StepDone.get_fields_and_field_types())
    assert d["velocity"] == [1.0, 2.0, 3.0] and d["lambda4_hat"] == "nan"
    assert d["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}


def test_stamp_rounding():
    for t in (0.0, 0.01, 0.3, 12.345678901, 1e5 + 0.99):
        s = rt.stamp_from_seconds(t)
        assert 0 <= s.nanosec < 1_000_000_000
        assert abs(seconds_from_stamp(s) - t) < 1e-9


def test_bringup_ros_params_yaml_parses_back(tmp_path):
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_agent.distributed.config import DistParams
    from bearing_as_sim.cli import bringup
    from bearing_as_sim.cli import common as cli_common

    params, graph, dist = Params(n=5, k=0.3), make_graph("cycle", 5), DistParams(rounds=3)
    opts = dict(method="clf", mode="realtime", rate=50.0, out=str(tmp_path), step_timeout=1.5,
                discovery_timeout=60.0, record_every=5, quiet=True)
    path = tmp_path / "p.yaml"
    path.write_text(bringup.ros_params_yaml(params, graph, dist, opts))
    import yaml

    doc = yaml.safe_load(path.read_text())
    shared = doc["/**"]["ros__parameters"]
    assert shared["k"] == 0.3 and shared["rounds"] == 3 and shared["method"] == "clf" and shared["n"] == 5
    assert doc["/drone_2/agent"]["ros__parameters"] == {"id": 2, "neighbors": [1, 3]}
    assert doc["/sim"]["ros__parameters"]["out_dir"] == str(tmp_path)
    # the shared section is also a valid --params file for the experiment / bringup (same keys)
    flat = cli_common.load_config_file(str(path))
    assert flat["k"] == 0.3


def test_example_ros_params_file_is_accepted_by_the_bringup():
    from pathlib import Path

    from bearing_as_sim.cli import bringup

    example = Path(__file__).resolve().parents[2] / "ros_ws/src/bearing_as_sim/config/example_params.yaml"
    params, graph, dist, opts = bringup.parse_args(["--params", str(example), "--k", "0.25"])
    assert graph.name == "cycle" and params.n == 7 and params.duration == 20.0 and dist.rounds == 1
    assert opts["method"] == "as" and opts["mode"] == "lockstep" and params.dt == 0.01
    assert params.k == 0.25  # the command line wins over the file


def test_orphaned_compares_the_parent_with_the_one_that_started_us(monkeypatch):
    """The spin loop's second line of defence against stray nodes: re-parented means the starter is gone."""
    import os

    from bearing_as_agent.node_lifetime import orphaned

    assert not orphaned(str(os.getppid()))
    assert orphaned(str(os.getppid() + 100000))
    assert not orphaned("")            # not started by the bringup: never orphaned
    monkeypatch.setenv("BEARING_AS_PARENT_PID", str(os.getppid()))
    assert not orphaned()
    monkeypatch.setenv("BEARING_AS_PARENT_PID", "1" if os.getppid() != 1 else "2")
    assert orphaned()


@pytest.mark.parametrize("edit, words", [
    (lambda m: setattr(m.header, "frame_id", "map"), "frames"),
    (lambda m: setattr(m, "child_frame_id", "drone_4"), "frames"),
    (lambda m: setattr(m.twist.twist.linear, "y", math.nan), "non-finite"),
])
def test_bad_odometry_is_rejected(edit, words):
    m = odometry_msg(3, 0.5, np.zeros(3), np.ones(3), 0.3)
    assert rt.check_odometry(m, 3) is None
    edit(m)
    why = rt.check_odometry(m, 3)
    assert why is not None and words in why


def test_stamp_step_inverts_the_stamps_of_every_step():
    """The step an odometry belongs to is read back from its stamp t = step dt, for every dt the CLI allows."""
    for dt in (0.01, 0.0025, 0.02, 1 / 30, 0.1):
        for step in list(range(0, 3000, 7)) + [10**7 + 3]:
            m = odometry_msg(0, step * dt, np.zeros(3), np.zeros(3))
            assert rt.stamp_step(m.header, dt) == step, (dt, step)


def test_warnings_log_each_kind_at_most_once_a_period(monkeypatch):
    """Every rejected message is warned of: a line per kind per period reaches the logger, the rest cost a
    clock read (rclpy's throttle_duration_sec would cost a frame inspection each)."""
    lines, now = [], [100.0]
    monkeypatch.setattr(rt.time, "monotonic", lambda: now[0])
    w = rt.Warnings(type("Logger", (), {"warn": lambda self, text: lines.append(text)})(), period=1.0)
    for k in range(5):
        w.warn("signed", f"a{k}")
        w.warn("state", f"b{k}")
        now[0] += 0.3
    assert lines == ["a0", "b0", "a4", "b4"]
