"""The simulator's pre-serialized measurements (ros_cdr encoders via ros_transport.bearings_bytes /
proximity_bytes / odometry_bytes) are what rclpy serializes from the message bearings_msg / proximity_msg /
odometry_msg fill: the same length (up to rclpy's unused tail), and rclpy reads them back as that message (rclpy leaves its alignment padding uninitialized, so
the bytes themselves differ there), on random sizes (every alignment, empty sequences) and stamps."""
import numpy as np
import pytest

from bearing_as_agent import ros_cdr
from bearing_as_agent import ros_transport as rt
from ros_msg_helpers import bearings_msg, odometry_msg, proximity_msg

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("seed", range(4))
def test_encoded_measurements_equal_rclpy_serialization(seed):
    from bearing_as_msgs.msg import Bearings, Proximity
    from rclpy.serialization import deserialize_message, serialize_message

    def same(raw, msg):
        # rclpy's buffer may end with a few bytes more than the message uses (its size estimate reserves
        # alignment for empty float64 sequences, e.g. Proximity's two): the content must match, not the tail
        ref = serialize_message(msg)
        assert len(raw) <= len(ref) <= len(raw) + 8
        assert deserialize_message(raw, type(msg)) == msg

    rng = np.random.default_rng(seed)
    for _ in range(50):
        i, step = int(rng.integers(0, 2**32)), int(rng.integers(0, 2**63))
        t = float(rng.uniform(0, 1e5)) if rng.random() < 0.8 else float(rng.integers(0, 100))
        k, m = int(rng.integers(0, 9)), int(rng.integers(0, 9))
        ids = [int(j) for j in rng.integers(0, 2**32, k)]
        bearings, vel = rng.normal(size=(k, 3)), rng.normal(size=3)
        prox_ids = [int(j) for j in rng.integers(0, 2**32, m)]
        rel = rng.normal(size=(m, 3))
        same(rt.bearings_bytes(i, step, t, ids, bearings), bearings_msg(i, step, t, ids, bearings))
        w, psi = rng.uniform(0, 1, k), float(rng.normal())
        same(rt.bearings_bytes(i, step, t, ids, bearings, w, psi),
             bearings_msg(i, step, t, ids, bearings, weights=w, heading=psi))
        same(rt.proximity_bytes(i, step, t, prox_ids, rel), proximity_msg(i, step, t, prox_ids, rel))
        rel_v = rng.normal(size=(m, 3))
        same(rt.proximity_bytes(i, step, t, prox_ids, rel, rel_v),
             proximity_msg(i, step, t, prox_ids, rel, rel_velocities=rel_v))
        yaw_rate = float(rng.normal())
        same(rt.odometry_bytes(i % 1000, t, rel_v[0] if m else vel, vel, psi, yaw_rate),
             odometry_msg(i % 1000, t, rel_v[0] if m else vel, vel, psi, yaw_rate))
        assert isinstance(bearings_msg(i, step, t, ids, bearings), Bearings)
        assert isinstance(proximity_msg(i, step, t, prox_ids, rel), Proximity)
    # and the receiver's decoder reads them back
    got = ros_cdr.bearings(rt.bearings_bytes(3, 7, 0.07, [1, 2], np.ones((2, 3))))
    assert (got.id, got.step, got.neighbor_ids, list(got.bearings), got.header.frame_id) == \
        (3, 7, [1, 2], [1.0] * 6, "world")


def test_frame_id_and_stamp_are_encoded():
    from bearing_as_msgs.msg import Bearings
    from rclpy.serialization import deserialize_message

    m = Bearings(id=1, step=2, neighbor_ids=[4], bearings=[0.0, 1.0, 0.0])
    m.header.frame_id = "map"
    m.header.stamp.sec, m.header.stamp.nanosec = 5, 6
    raw = ros_cdr.encode_bearings(5, 6, "map", 1, 2, [4], [0.0, 1.0, 0.0])
    assert deserialize_message(raw, Bearings) == m
    raw = ros_cdr.encode_bearings(5, 7, "world", 1, 2, [4], [0.0, 1.0, 0.0])
    assert deserialize_message(raw, Bearings) != m
