"""batching.py (the per-process batches of a realtime step) and demand.py (publish what someone reads),
ROS-free: the parts come back as they went in, a malformed batch is refused whole, a port hands each part to
its drone's handler and refuses foreign ones, the rule of who batches, the matched-reader bookkeeping, and the work deferred to the end of a dispatch."""
import pytest

from bearing_as_agent import batching, ros_cdr
from bearing_as_agent.batching import BatchPort, Outbox, parts
from bearing_as_agent.demand import Demand
from bearing_as_agent.distributed.messages import Inbox, NeighborMessage


def _batch(ids, kinds, chunks, step=7):
    return ros_cdr.step_batch(ros_cdr.pack_step_batch(3, 5, "world", step, ids, kinds, chunks))


def test_parts_round_trip_in_order():
    chunks = [b"\x00\x01\x00\x00abc", b"", b"\x00\x01\x00\x00" + bytes(range(200))]
    msg = _batch([4, 4, 9], [batching.ODOMETRY, batching.BEARINGS, batching.PROXIMITY], chunks)
    assert msg.step == 7 and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 5)
    assert parts(msg) == [(4, batching.ODOMETRY, chunks[0]), (4, batching.BEARINGS, b""),
                          (9, batching.PROXIMITY, chunks[2])]
    assert parts(_batch([], [], [])) == []


def test_malformed_batch_is_refused_whole():
    msg = _batch([1, 2], [0, 1], [b"ab", b"cd"])
    msg.sizes = [2, 3]
    with pytest.raises(ValueError, match="add up"):
        parts(msg)
    msg = _batch([1, 2], [0, 1], [b"ab", b"cd"])
    msg.kinds = [0]
    with pytest.raises(ValueError, match="ids"):
        parts(msg)
    with pytest.raises(ValueError):
        ros_cdr.pack_step_batch(0, 0, "world", 0, [1], [0, 1], [b"x"])
    raw = ros_cdr.pack_step_batch(0, 0, "world", 0, [1], [0], [b"xyz"])
    with pytest.raises(ValueError):
        ros_cdr.step_batch(raw[:-2])          # the data sequence is cut short


def test_outbox_take_empties():
    out = Outbox()
    out.add(3, batching.STEP_DONE, b"a")
    out.add(5, batching.STEP_DONE, b"b")
    assert len(out) == 2
    assert out.take() == ([3, 5], [batching.STEP_DONE] * 2, [b"a", b"b"])
    assert len(out) == 0 and out.take() == ([], [], [])


def test_port_dispatches_to_each_drone_and_refuses_foreign_parts():
    port = BatchPort([0, 1])
    got = []
    for i in (0, 1):
        port.join(i, {k: (lambda part, i=i, k=k: got.append((i, k, part))) for k in batching.MEASUREMENT_KINDS})
    with pytest.raises(ValueError):
        port.join(2, {})
    assert port.members == [0, 1] and port.matched() is False
    refused = port.dispatch([(0, batching.ODOMETRY, b"o"), (1, batching.BEARINGS, b"b"), (2, batching.BEARINGS, b"x"),
                             (0, batching.STEP_DONE, b"d")])
    assert refused == 2 and port.rejected == 2
    assert got == [(0, batching.ODOMETRY, b"o"), (1, batching.BEARINGS, b"b")]
    port.answer(1, b"one")
    port.answer(0, b"zero")
    assert port.take_answers() == ([1, 0], [batching.STEP_DONE] * 2, [b"one", b"zero"])


def test_who_batches(monkeypatch):
    monkeypatch.delenv("BEARING_AS_BATCH", raising=False)
    assert batching.batches((0, 1), "realtime")
    assert not batching.batches((0, 1), "lockstep")      # lockstep never: its messages make it deterministic
    assert not batching.batches((3,), "realtime")        # one drone: the per-drone interface
    monkeypatch.setenv("BEARING_AS_BATCH", "0")
    assert not batching.batches((0, 1), "realtime")


def test_kinds_are_the_message_constants():
    pytest.importorskip("rclpy")
    from bearing_as_msgs.msg import StepBatch

    assert (StepBatch.BEARINGS, StepBatch.PROXIMITY, StepBatch.ODOMETRY, StepBatch.STEP_DONE) == (
        batching.BEARINGS, batching.PROXIMITY, batching.ODOMETRY, batching.STEP_DONE)


def test_demand_follows_matched_counts():
    d = Demand()
    assert d.wanted("anything")             # not watched: always published (lockstep)
    d.watch("cmd_vel")
    assert not d.wanted("cmd_vel")          # no reader yet
    d.matched("cmd_vel", 1)
    assert d.wanted("cmd_vel")
    d.matched("cmd_vel", 0)
    assert not d.wanted("cmd_vel")
    d.watch("step_done", base=1, count=1)   # the simulator's reader takes the batch instead
    assert not d.wanted("step_done")
    d.matched("step_done", 2)
    assert d.wanted("step_done")
    d.matched("unknown", 5)                 # an event of a key not watched changes nothing
    assert d.wanted("unknown")


def _msg(sender, step, rnd, p_hat=(0.0, 0.0, 0.0)):
    return NeighborMessage(sender=sender, step=step, round=rnd, p_hat=p_hat, x=(0.0, 0.0, 0.0),
                           consensus=(0.0,) * 7, heading=0.0)


def test_order_reason_is_the_order_part_of_the_audit():
    box = Inbox(own_id=0, neighbors=[1, 2], n_consensus=7, silent_steps=10)
    assert box.order_reason(_msg(5, 0, 1)) == "non_neighbor"
    assert box.order_reason(_msg(1, 9, 1)) == "out_of_window" == box.reason(_msg(1, 9, 1))
    box.latest[1] = _msg(1, 1, 1)
    assert box.order_reason(_msg(1, 1, 1)) == "not_newer" == box.reason(_msg(1, 1, 1))
    assert box.order_reason(_msg(1, 2, 1)) is None
    bad = _msg(1, 2, 1, p_hat=(float("nan"), 0.0, 0.0))
    assert box.order_reason(bad) is None and box.reason(bad) == "non_finite"   # the full audit's, not this


def test_port_sends_answers_in_chunks():
    port = BatchPort(range(12))
    sent = []
    for i in range(2 * batching.ANSWER_CHUNK + 1):
        port.answer(i, bytes([i]))
        if i == 0:
            assert sent == []        # no carrier yet: the answers wait in the outbox
            port.send = lambda ids, kinds, parts: sent.append(list(ids))
    assert sent == [list(range(batching.ANSWER_CHUNK)), list(range(batching.ANSWER_CHUNK, 2 * batching.ANSWER_CHUNK))]
    assert port.take_answers()[0] == [2 * batching.ANSWER_CHUNK]    # the rest: the carrier's, after the dispatch


def test_port_defers_work_queued_during_a_dispatch_until_run_later():
    port = BatchPort([0, 1])
    done = []
    port.later(lambda: done.append("before"))          # not dispatching (the initial messages): at once
    assert done == ["before"]

    def on_part(part):
        port.later(lambda: done.append(part))           # a drone's state, queued while the batch is served
        done.append("answer " + part.decode())

    port.join(0, {batching.BEARINGS: on_part})
    port.join(1, {batching.BEARINGS: on_part})
    port.dispatch([(0, batching.BEARINGS, b"a"), (1, batching.BEARINGS, b"b")])
    assert done == ["before", "answer a", "answer b"]   # every answer first
    port.run_later()
    assert done == ["before", "answer a", "answer b", b"a", b"b"]
    port.run_later()
    assert len(done) == 5                               # run once
