"""ros_cdr's one-pack encoders (pack_*) against the plain ones (encode_*: the same bytes, byte for byte) and,
for the agent's messages (NeighborState, StepDone, TwistStamped) that have no plain encoder, against rclpy's
own serialization (read back as the same message, and decoded by ros_cdr as the receivers do), on random
sizes (every alignment, empty sequences) and stamps."""
import math

import numpy as np
import pytest

from bearing_as_agent import ros_cdr
from bearing_as_agent import ros_transport as rt
from bearing_as_agent.distributed.messages import NeighborMessage

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("seed", range(3))
def test_pack_equals_plain_encoders(seed):
    rng = np.random.default_rng(seed)
    for _ in range(40):
        sec, nsec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
        i, step = int(rng.integers(0, 2**32)), int(rng.integers(0, 2**63))
        frame = "world" if rng.random() < 0.5 else "f" * int(rng.integers(1, 9))
        k, m = int(rng.integers(0, 9)), int(rng.integers(0, 9))
        ids = [int(j) for j in rng.integers(0, 2**32, k)]
        b, w, psi = rng.normal(size=(k, 3)), rng.uniform(0, 1, k), float(rng.normal())
        assert ros_cdr.pack_bearings(sec, nsec, frame, i, step, ids, b, w, psi) == \
            ros_cdr.encode_bearings(sec, nsec, frame, i, step, ids, b, w, psi)
        pids = [int(j) for j in rng.integers(0, 2**32, m)]
        rel, rel_v = rng.normal(size=(m, 3)), rng.normal(size=(m, 3))
        for v in ((), rel_v):
            assert ros_cdr.pack_proximity(sec, nsec, frame, i, step, pids, rel, v) == \
                ros_cdr.encode_proximity(sec, nsec, frame, i, step, pids, rel, v)
        child = "drone_" + str(int(rng.integers(0, 1000)))
        pos, q, lin, ang = rng.normal(size=3), tuple(rng.normal(size=4)), rng.normal(size=3), tuple(rng.normal(size=3))
        assert ros_cdr.pack_odometry(sec, nsec, frame, child, pos, q, lin, ang) == \
            ros_cdr.encode_odometry(sec, nsec, frame, child, pos, q, lin, ang)


def _state(rng, n_cons, k_seen, smooth=False):
    sender, step, rnd = int(rng.integers(0, 2**32)), int(rng.integers(0, 2**63)), int(rng.integers(0, 2**32))
    x = tuple(float(v) for v in rng.normal(size=9 if smooth else 3))
    return NeighborMessage(sender=sender, step=step, round=rnd, p_hat=tuple(float(v) for v in rng.normal(size=3)),
                           x=x, consensus=tuple(float(v) for v in rng.normal(size=n_cons)),
                           heading=float(rng.normal()), seen_ids=tuple(int(j) for j in rng.integers(0, 50, k_seen)),
                           seen_weights=tuple(float(v) for v in rng.uniform(0, 1, k_seen)),
                           seen_bearings=tuple(float(v) for v in rng.normal(size=3 * k_seen)))


@pytest.mark.parametrize("seed", range(3))
def test_agent_messages_as_bytes_equal_rclpy(seed):
    from bearing_as_msgs.msg import StepDone
    from geometry_msgs.msg import TwistStamped
    from rclpy.serialization import deserialize_message, serialize_message

    rng = np.random.default_rng(seed)
    for _ in range(30):
        msg = _state(rng, int(rng.integers(0, 40)), int(rng.integers(0, 5)), smooth=rng.random() < 0.3)
        t = float(rng.uniform(0, 1e5))
        raw = rt.state_bytes(msg, t)
        ref = rt.state_msg(msg, t)
        assert deserialize_message(raw, type(ref)) == ref
        assert len(raw) <= len(serialize_message(ref)) <= len(raw) + 8
        got = rt.message_from_state(ros_cdr.DECODERS["NeighborState"](raw))
        assert got.tag == msg.tag and tuple(got.consensus) == msg.consensus and tuple(got.x) == msg.x
        assert tuple(got.seen_ids) == msg.seen_ids and tuple(got.seen_bearings) == msg.seen_bearings
        # and from numpy arrays, as the DDS path's messages hold them
        arr = NeighborMessage(msg.sender, msg.step, msg.round, np.array(msg.p_hat), np.array(msg.x),
                              np.array(msg.consensus), msg.heading, np.array(msg.seen_ids, dtype=np.int64),
                              np.array(msg.seen_weights), np.array(msg.seen_bearings))
        assert rt.state_bytes(arr, t) == raw

        i, step = int(rng.integers(0, 2**32)), int(rng.integers(0, 2**63))
        u, p = rng.normal(size=3), rng.normal(size=3)
        lam = float(rng.normal()) if rng.random() < 0.8 else math.nan
        rej, om, odo = int(rng.integers(0, 2**32)), float(rng.normal()), int(rng.integers(0, 2**32))
        status = int(rng.integers(0, 2))
        raw = rt.step_done_bytes(i, step, t, status, u, p, lam, rej, om, odo)
        ref = StepDone(header=rt.header(t), id=i, step=step, status=status, velocity=u, p_hat=p, lambda4_hat=lam,
                       rejected_messages=rej, omega=om, odometry_missing=odo)
        back = deserialize_message(raw, StepDone)
        assert (back.id, back.step, back.status, back.rejected_messages, back.odometry_missing) == (i, step, status,
                                                                                                    rej, odo)
        assert back.header == ref.header and back.omega == om and list(back.velocity) == list(u)
        assert list(back.p_hat) == list(p) and (back.lambda4_hat == lam or math.isnan(lam) and math.isnan(back.lambda4_hat))
        d = ros_cdr.DECODERS["StepDone"](raw)
        assert (d.id, d.step, d.status, d.rejected_messages, d.odometry_missing, d.omega) == (i, step, status, rej,
                                                                                              odo, om)
        assert list(d.velocity) == u.tolist() and list(d.p_hat) == p.tolist()

        w = float(rng.normal())
        raw = rt.twist_bytes(t, u, w)
        ref = TwistStamped(header=rt.header(t))
        ref.twist.linear.x, ref.twist.linear.y, ref.twist.linear.z = (float(v) for v in u)
        ref.twist.angular.z = w
        assert deserialize_message(raw, TwistStamped) == ref


@pytest.mark.parametrize("seed", range(3))
def test_step_batch_equals_rclpy(seed):
    """StepBatch (the per-process batches of a realtime step): pack_step_batch's bytes read back in rclpy as
    the same message (and are as long as rclpy's), and the decoder (fast and general) reads rclpy's own bytes,
    on random part counts, sizes and frame ids."""
    from bearing_as_msgs.msg import StepBatch
    from rclpy.serialization import deserialize_message, serialize_message

    rng = np.random.default_rng(seed)
    for _ in range(30):
        k = int(rng.integers(0, 9))
        sec, nsec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
        step = int(rng.integers(0, 2**63))
        frame = "world" if rng.random() < 0.5 else "f" * int(rng.integers(1, 9))
        ids = [int(j) for j in rng.integers(0, 2**32, k)]
        kinds = [int(j) for j in rng.integers(0, 4, k)]
        chunks = [bytes(rng.integers(0, 256, int(rng.integers(0, 40))).astype(np.uint8)) for _ in range(k)]
        raw = ros_cdr.pack_step_batch(sec, nsec, frame, step, ids, kinds, chunks)
        m = StepBatch()
        m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id = sec, nsec, frame
        m.step, m.ids, m.kinds = step, ids, kinds
        m.sizes = [len(c) for c in chunks]
        m.data = b"".join(chunks)
        ours = serialize_message(m)   # rclpy leaves its alignment padding unset: compared field by field
        assert len(raw) == len(ours)
        back = deserialize_message(raw, StepBatch)
        assert (back.header.stamp.sec, back.header.stamp.nanosec, back.header.frame_id) == (sec, nsec, frame)
        assert back.step == step and list(back.ids) == ids and list(back.kinds) == kinds
        assert list(back.sizes) == [len(c) for c in chunks] and bytes(back.data) == b"".join(chunks)
        for decode in (ros_cdr.DECODERS["StepBatch"], ros_cdr.GENERAL["StepBatch"]):
            d = decode(ours)
            assert (d.header.stamp.sec, d.header.stamp.nanosec, d.header.frame_id) == (sec, nsec, frame)
            assert (d.step, list(d.ids), list(d.kinds), list(d.sizes)) == (step, ids, kinds, [len(c) for c in chunks])
            assert bytes(d.data) == b"".join(chunks)
