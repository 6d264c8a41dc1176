"""The hand CDR decoders (ros_cdr) against rclpy's own deserialization, on random messages whose sequence
lengths and frame ids shift every alignment; malformed buffers raise ValueError."""
import math

import numpy as np
import pytest

from bearing_as_agent import ros_cdr
from bearing_as_agent.distributed.agent import N_CONSENSUS, consensus_channels
from bearing_as_agent.distributed.consensus import EdgeFlowConsensus
from ros_msg_helpers import bearings_msg

pytestmark = pytest.mark.ros

# consensus lengths of the Agent's layout (estimates, then one flow block per higher-id neighbour), and a few
# off-layout lengths that the decoder must read all the same (the receiver's audit rejects them)
CONSENSUS_SIZES = [EdgeFlowConsensus.payload_size(consensus_channels(yf), up) for yf in (False, True)
                   for up in range(4)] + [0, 1, N_CONSENSUS - 1]


def _same(a, b, path=""):
    if hasattr(b, "get_fields_and_field_types"):
        for name in b.get_fields_and_field_types():
            _same(getattr(a, name), getattr(b, name), f"{path}.{name}")
        return
    if isinstance(b, (float, int, str)) and not isinstance(b, bool):
        if isinstance(b, float) and math.isnan(b):
            assert math.isnan(a), path
        else:
            assert a == b and type(a) is type(b) or (isinstance(b, int) and a == b), (path, a, b)
        return
    assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True), (path, a, b)


def _random_messages(rng):
    from bearing_as_msgs.msg import Bearings, NeighborState, Proximity, StepDone

    for k in range(40):
        frame = "w" * int(rng.integers(0, 9))
        nb = int(rng.integers(0, 5))
        b = Bearings(id=int(rng.integers(0, 2**32)), step=int(rng.integers(0, 2**63)))
        b.header.frame_id = frame
        b.header.stamp.sec, b.header.stamp.nanosec = int(rng.integers(-2**31, 2**31)), int(rng.integers(0, 10**9))
        b.neighbor_ids = [int(v) for v in rng.integers(0, 2**32, size=nb)]
        b.bearings = rng.normal(size=3 * nb)
        b.weights = rng.uniform(size=int(rng.integers(0, 5)))
        b.heading = float(rng.normal())
        yield "Bearings", b
        p = Proximity(id=int(rng.integers(0, 100)), step=k)
        p.header.frame_id = frame
        p.ids = [int(v) for v in rng.integers(0, 100, size=nb)]
        p.rel_positions = rng.normal(size=3 * nb)
        p.rel_velocities = rng.normal(size=3 * nb * int(rng.integers(0, 2)))
        yield "Proximity", p
        s = NeighborState(sender_id=k, step=k * 7, round=int(rng.integers(0, 2**32)))
        s.header.frame_id = frame
        s.p_hat, s.x = rng.normal(size=3), rng.normal(size=3 * (1 + k % 4))   # K = 1..4 vectors
        s.consensus = rng.normal(size=CONSENSUS_SIZES[k % len(CONSENSUS_SIZES)])
        if k % 5 == 0:
            s.p_hat[1] = math.nan
        s.heading = float(rng.normal())
        ns = int(rng.integers(0, 4))
        s.seen_ids = [int(v) for v in rng.integers(0, 2**32, size=ns)]
        s.seen_weights = rng.uniform(size=ns)
        s.seen_bearings = rng.normal(size=3 * ns + int(rng.integers(0, 2)))   # off-layout lengths decode too
        yield "NeighborState", s
        d = StepDone(id=k, step=k, status=int(rng.integers(0, 2)))
        d.header.frame_id = frame
        d.velocity, d.p_hat = rng.normal(size=3), rng.normal(size=3)
        d.lambda4_hat = math.nan if k % 3 == 0 else float(rng.normal())
        d.rejected_messages = int(rng.integers(0, 2**32))
        d.omega = float(rng.normal())
        d.odometry_missing = int(rng.integers(0, 2**32))
        yield "StepDone", d


def test_decoders_equal_rclpy_deserialization():
    from rclpy.serialization import deserialize_message, serialize_message

    for kind, msg in _random_messages(np.random.default_rng(0)):
        raw = serialize_message(msg)
        ref = deserialize_message(raw, type(msg))
        _same(ros_cdr.DECODERS[kind](raw), ref, kind)      # the fast path (little endian)
        _same(ros_cdr.GENERAL[kind](raw), ref, kind)       # the general reader, against the same truth


def test_odometry_decoder_equals_rclpy_deserialization():
    """nav_msgs/Odometry from rclpy (random frames of every alignment, random pose, twist and covariances) read
    by ros_cdr: the header, child frame, pose and twist equal rclpy's own deserialization, both readers."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message, serialize_message

    rng = np.random.default_rng(1)
    for k in range(40):
        m = Odometry()
        m.header.frame_id = "w" * int(rng.integers(0, 9))
        m.child_frame_id = "d" * int(rng.integers(0, 13))
        m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(-2**31, 2**31)), int(rng.integers(0, 10**9))
        pose, twist = m.pose.pose, m.twist.twist
        for vec, names in ((pose.position, "xyz"), (pose.orientation, "xyzw"), (twist.linear, "xyz"),
                           (twist.angular, "xyz")):
            for c in names:
                setattr(vec, c, float(rng.normal()))
        m.pose.covariance = rng.normal(size=36)
        m.twist.covariance = rng.normal(size=36)
        raw = serialize_message(m)
        ref = deserialize_message(raw, Odometry)
        for got in (ros_cdr.DECODERS["Odometry"](raw), ros_cdr.GENERAL["Odometry"](raw)):
            assert (got.header.frame_id, got.child_frame_id) == (ref.header.frame_id, ref.child_frame_id)
            assert (got.header.stamp.sec, got.header.stamp.nanosec) == (ref.header.stamp.sec, ref.header.stamp.nanosec)
            for part in ("pose.pose.position", "pose.pose.orientation", "twist.twist.linear", "twist.twist.angular"):
                a, b = got, ref
                for name in part.split("."):
                    a, b = getattr(a, name), getattr(b, name)
                for c in "xyzw" if part.endswith("orientation") else "xyz":
                    assert getattr(a, c) == getattr(b, c), (k, part, c)
        for bad in (raw[:-5], raw[:30]):
            with pytest.raises(ValueError):
                ros_cdr.DECODERS["Odometry"](bad)


def test_agent_messages_survive_the_wire():
    """Real Agent messages (every formation task: the layout is the same) -> NeighborState -> CDR -> ros_cdr
    -> NeighborMessage, accepted by the neighbour's audit and equal to what was sent."""
    from rclpy.serialization import serialize_message

    from bearing_as_agent import ros_transport as rt
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_agent.distributed.agent import make_agent
    from bearing_as_agent.distributed.messages import Inbox

    from bearing_as_agent.distributed.messages import StateLayout

    g = make_graph("rbr", 7)
    for task in ({}, {"formation_task": "yaw-free"}, {"rotation_rate": 0.2}, {"fov": 120.0, "sensing_range": 5.0},
                 {"as_law": "smooth"}, {"as_law": "smooth", "as_modes": 2, "formation_task": "yaw-free"}):
        P = Params(**task)
        agents = [make_agent(g, i, P, np.zeros(3) + i) for i in range(7)]
        K = P.as_modes if P.as_law == "smooth" else 1
        layout = StateLayout(K, P.yaw_free)
        for a in agents:
            msg = a.initial_message()
            assert a.layout == layout and a.n_consensus == layout.n_consensus == len(layout.names())
            if K == 1:
                assert a.n_consensus == consensus_channels(P.yaw_free)
            assert len(msg.x) == layout.x_len == 3 * K
            assert len(msg.consensus) == EdgeFlowConsensus.payload_size(a.n_consensus, len(a.cons.up))
            got = rt.message_from_state(ros_cdr.DECODERS["NeighborState"](serialize_message(rt.state_msg(msg, 0.0))))
            assert np.array_equal(got.consensus, msg.consensus) and got.tag == msg.tag
            assert np.array_equal(got.x, msg.x)
            for j in a.nbrs:
                assert Inbox(j, g.neighbors[j], a.n_consensus, 50, layout.x_len).reason(got) is None
                # a receiver expecting another layout rejects it by size
                if K > 1:
                    assert Inbox(j, g.neighbors[j], a.n_consensus, 50).reason(got) == "size"


def test_malformed_buffers_raise_value_error():
    from bearing_as_msgs.msg import Bearings
    from rclpy.serialization import serialize_message

    b = Bearings(id=1, step=2)
    b.neighbor_ids = [1, 2]
    b.bearings = np.zeros(6)
    raw = serialize_message(b)
    for bad in (raw[:-5], raw[:20], b"\x07\x01\x00\x00" + raw[4:], b"", raw[:36] + b"\xff\xff\xff\x7f" + raw[40:]):
        with pytest.raises(ValueError):
            ros_cdr.DECODERS["Bearings"](bad)
        with pytest.raises(ValueError):
            ros_cdr.GENERAL["Bearings"](bad)


def test_sensing_messages_survive_the_wire():
    """With the sensing model: a stepped Agent's message of step 0 carries its heading and its measurements
    (ids, weights, bearings); through NeighborState, CDR and ros_cdr it arrives unchanged and is accepted.
    Bearings (subset of the neighbours, weights, heading) and StepDone's omega make the same trip."""
    from rclpy.serialization import serialize_message

    from bearing_as_agent import ros_transport as rt
    from bearing_as_agent.core.graphs import make_graph
    from bearing_as_agent.core.params import Params
    from bearing_as_agent.distributed.messages import Inbox
    from bearing_as_agent.distributed.agent import make_agent
    from bearing_as_sim.engines.world import World

    g = make_graph("rbr", 7)
    P = Params(fov=120.0, sensing_range=5.0, duration=1.0)
    world = World(g, P, 4)
    agents = [make_agent(g, i, P, world.p_hat0[i], psi0=float(world.psi[i])) for i in range(7)]
    first = [a.initial_message() for a in agents]
    seen_any = False
    for a in agents:
        meas = world.measurements(a.i)
        wire = ros_cdr.DECODERS["Bearings"](serialize_message(bearings_msg(
            a.i, 0, 0.0, meas.neighbor_ids, meas.bearings, weights=meas.weights,
            heading=meas.heading)))
        assert rt.check_measurement(wire, a.i, a.nbrs) is None
        back = rt.measurements_from_msgs(wire, None)
        assert back.neighbor_ids == meas.neighbor_ids and np.array_equal(back.weights, meas.weights)
        assert back.heading == meas.heading and np.array_equal(back.bearings, meas.bearings)
        _, msg = a.step(back, [m for m in first if m.sender in a.nbrs])
        assert msg.heading == world.psi[a.i] and tuple(msg.seen_ids) == meas.neighbor_ids
        seen_any |= 0 < len(msg.seen_ids) < len(a.nbrs)
        got = rt.message_from_state(ros_cdr.DECODERS["NeighborState"](serialize_message(rt.state_msg(msg, 0.0))))
        assert got.heading == msg.heading and list(got.seen_ids) == list(msg.seen_ids)
        assert np.array_equal(got.seen_weights, msg.seen_weights)
        assert np.array_equal(got.seen_bearings, msg.seen_bearings)
        for j in a.nbrs:
            assert Inbox(j, g.neighbors[j], a.n_consensus, 50).reason(got) is None
    assert seen_any   # the 120 deg camera sees some neighbours and not others
