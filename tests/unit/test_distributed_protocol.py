"""The round protocol shared by the ROS agent node and the in-process network: the tag each round consumes,
the buffer of early messages, when a lockstep round can run, realtime answers, and the network's delivery.
The strongest check: agents driven by `Lockstep` with every message and measurement delivered in a random
order give exactly the in-process backend's run (what lockstep over DDS must also give)."""
from types import SimpleNamespace

import numpy as np
import pytest

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_agent.distributed.agent import make_agent
from bearing_as_agent.distributed.config import DistParams
from bearing_as_agent.distributed.messages import Inbox, NeighborMessage
from bearing_as_agent.distributed.protocol import (INITIAL_TAG, Lockstep, Realtime, TagBuffer, consumed_tag,
                                                   round_index)
from bearing_as_sim.engines import distributed as DB
from bearing_as_sim.engines.network import Network
from bearing_as_sim.engines.world import World


def msg(sender, step, rnd):
    return SimpleNamespace(sender=sender, step=step, round=rnd, tag=(step, rnd))


def test_consumed_tags_follow_the_rounds():
    assert [consumed_tag(k, 3) for k in range(8)] == [(0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3),
                                                      (2, 1)]
    assert [consumed_tag(k, 1) for k in range(4)] == [(0, 0), (0, 1), (1, 1), (2, 1)]
    for R in (1, 2, 5):
        for k in range(30):
            assert round_index(consumed_tag(k, R), R) == k
    assert round_index(INITIAL_TAG, 4) == 0


@pytest.mark.parametrize("R", [1, 3])
def test_agent_messages_carry_the_tag_of_the_next_round(R):
    g = make_graph("cycle", 5)
    p = Params(n=5, duration=0.05)
    world = World(g, p, 0)
    agents = [make_agent(g, i, p, world.p_hat0[i], dist=DistParams(rounds=R)) for i in range(5)]
    hello = [a.initial_message() for a in agents]
    assert all(m.tag == INITIAL_TAG == consumed_tag(0, R) for m in hello)
    boxes = [[hello[j] for j in g.neighbors[i]] for i in range(5)]
    for k in range(3 * R):
        outs = [a.step(world.measurements(i) if k % R == 0 else None, boxes[i]) for i, a in enumerate(agents)]
        assert {m.tag for _, m in outs} == {consumed_tag(k + 1, R)}
        boxes = [[outs[j][1] for j in g.neighbors[i]] for i in range(5)]
        if k % R == R - 1:
            world.step(np.array([u for u, _ in outs]))


def test_tag_buffer_keeps_early_messages_until_taken():
    buf = TagBuffer(0, [4, 1])
    buf.put((2, 1), msg(1, 2, 1))
    buf.put((1, 1), msg(4, 1, 1))
    assert buf.neighbors == (1, 4) and not buf.complete((1, 1))
    buf.put((1, 1), msg(1, 1, 1))
    assert buf.complete((1, 1)) and not buf.complete((2, 1))
    assert sorted(buf.take((1, 1))) == [1, 4]
    assert buf.take((1, 1)) == {} and list(buf.take((2, 1))) == [1]


def test_lockstep_runs_a_round_only_when_its_inputs_are_here():
    ls = Lockstep(0, [1, 2], rounds=2)
    assert ls.step() is None
    ls.sense(0, "bearings", "b0")
    ls.receive(msg(1, 0, 0))
    ls.receive(msg(2, 0, 1))                            # early: round 1 of step 0 consumes it
    ls.receive(msg(2, 0, 0))
    assert ls.step() is None                            # proximity of step 0 missing
    ls.sense(0, "proximity", "p0")
    r = ls.step()
    assert (r.step, r.round, r.sensed) == (0, 0, {"bearings": "b0", "proximity": "p0"})
    assert [m.sender for m in r.messages] == [1, 2] and ls.needed_tag == (0, 1)
    assert ls.step() is None                            # neighbour 1's (0, 1) is not here yet
    ls.receive(msg(1, 0, 1))
    r = ls.step()
    assert (r.step, r.round) == (0, 1) and ls.needed_tag == (0, 2) and (ls.t, ls.r) == (1, 0)
    ls.sense(0, "bearings", "stale")                    # of a step already computed: dropped
    assert 0 not in ls.sensed
    ls.sense(1, "bearings", "b1")
    ls.sense(1, "proximity", "p1")
    for j in (1, 2):
        ls.receive(msg(j, 0, 2))
    assert ls.step().step == 1 and ls.step() is None
    assert not ls.repeated_initial(msg(1, 0, 0), heard=True)


def state(sender, step, rnd):
    """A neighbour message that passes every check of drone 0's audit (cycle of 5: neighbours 1 and 4)."""
    return NeighborMessage(sender=sender, step=step, round=rnd, p_hat=np.zeros(3), x=np.zeros(3),
                           consensus=np.zeros(1 if sender > 0 else 3))


def test_lockstep_takes_an_older_round_that_a_later_one_overtook():
    """With --auth a verified copy of a neighbour's later round (replayed by anyone) can arrive before the
    real message of the round before it: that one is still taken for its round, once; a repeat, or a message
    of a round already run, is `not_newer`. The realtime audit keeps "newer than the latest"."""
    ls, gate = Lockstep(0, [1, 4], rounds=2), Inbox(0, [1, 4], 1, 100)

    def offer(m):      # what the agent node does with a message that verified
        why = ls.admit(gate, m)
        if why is None:
            ls.receive(m)
        return why

    assert [offer(state(j, 0, 0)) for j in (1, 4)] == [None, None]
    assert offer(state(1, 0, 1)) is None
    assert [offer(m) for m in (state(1, 0, 0), state(4, 0, 0), state(1, 0, 1))] == ["not_newer"] * 3  # repeats
    assert offer(state(4, 0, 2)) is None                                  # round 1's copy overtakes ...
    assert offer(state(4, 0, 1)) is None                                  # ... round 0's real message
    assert offer(state(4, 0, 1)) == "not_newer" and offer(state(4, 0, 2)) == "not_newer"
    assert gate.latest[4].tag == (0, 2)
    ls.sense(0, "bearings", "b0")
    ls.sense(0, "proximity", "p0")
    assert [(r.round, [m.tag for m in r.messages]) for r in (ls.step(), ls.step())] == [
        (0, [(0, 0), (0, 0)]), (1, [(0, 1), (0, 1)])]
    assert ls.step() is None and ls.needed_tag == (0, 2)
    assert offer(state(1, 0, 2)) is None and ls.inbox.complete((0, 2))
    assert offer(state(1, 0, 1)) == "not_newer"                           # older, and its round has run
    rt_gate, rt = Inbox(0, [1, 4], 1, 100), Realtime()
    assert rt.admit(rt_gate, state(4, 0, 2)) is None and rt.admit(rt_gate, state(4, 0, 1)) == "not_newer"


def test_realtime_answers_each_step_once_with_the_messages_since():
    rt = Realtime()
    rt.sense(3, "bearings", "b3")
    rt.receive("m1")
    assert rt.step() is None
    rt.sense(4, "proximity", "p4")
    assert rt.step() is None                            # newest data of different steps
    rt.sense(4, "bearings", "b4")
    r = rt.step()
    assert (r.step, r.round, r.sensed, r.messages) == (4, 0, {"bearings": "b4", "proximity": "p4"}, ["m1"])
    assert rt.step() is None
    rt.receive("m2")
    rt.sense(4, "bearings", "b4 again")
    assert rt.step() is None                            # step 4 is answered already
    rt.sense(5, "bearings", "b5")
    rt.sense(5, "proximity", "p5")
    assert rt.step().messages == ["m2"]
    assert rt.repeated_initial(msg(1, 0, 0), heard=True)
    assert not rt.repeated_initial(msg(1, 0, 0), heard=False) and not rt.repeated_initial(msg(1, 0, 1), True)


def test_network_delivers_for_the_consuming_round_late_by_delay_steps():
    g = make_graph("line", 3)
    net = Network(g, rounds=2, delay=1)
    net.handshake([msg(i, 0, 0) for i in range(3)])
    assert [sorted(m.sender for m in box) for box in net.inboxes(0)] == [[1], [0, 2], [1]]
    net.send([msg(i, 0, 1) for i in range(3)])          # sent in round 0, for round 1 + 1 step = round 3
    assert all(box == [] for k in (1, 2) for box in net.inboxes(k))
    assert [len(box) for box in net.inboxes(3)] == [1, 2, 1]
    assert net.delivered == 4 and net.dropped == 0


def _run_over_lockstep(g, p, seed, R, rng, copies=False):
    """A World and N agents that talk only through Lockstep objects; every message and measurement is
    delivered in a random order (with `copies`, every neighbour message twice, each through the agent node's
    audit: messages.Inbox and Lockstep.admit). Returns (p(T), p_hat(T)) as the in-process backend reports
    them."""
    n = g.n
    world = World(g, p, seed)
    agents = [make_agent(g, i, p, world.p_hat0[i], method="as", dist=DistParams(rounds=R), seed=seed)
              for i in range(n)]
    protos = [Lockstep(i, g.neighbors[i], R, kinds=("meas",)) for i in range(n)]
    gates = [Inbox(i, g.neighbors[i], a.n_consensus, 100, a.layout.x_len) for i, a in enumerate(agents)]
    sends = 2 if copies else 1
    queue = [(j, None, a.initial_message()) for i, a in enumerate(agents) for j in g.neighbors[i]] * sends
    for step in range(p.steps + 1):
        p_hat_t = np.array([a.p_hat for a in agents])
        queue += [(i, step, world.measurements(i)) for i in range(n)]
        u = [None] * n
        while any(x is None for x in u):
            assert queue, f"stalled at step {step}: a round waits for a message its drone rejected"
            j, sensed_step, item = queue.pop(int(rng.integers(len(queue))))
            if sensed_step is None:
                gates[j].at(protos[j].current_step())
                if not copies or protos[j].admit(gates[j], item) is None:
                    protos[j].receive(item)
            else:
                protos[j].sense(sensed_step, "meas", item)
            while (rnd := protos[j].step()) is not None:
                uj, out = agents[j].step(rnd.sensed["meas"] if rnd.round == 0 else None, rnd.messages)
                queue += [(nb, None, out) for nb in g.neighbors[j]] * sends
                if uj is not None:
                    u[j] = uj
        if step == p.steps:
            return world.p.copy(), p_hat_t
        world.step(np.array(u))


@pytest.mark.parametrize("R, copies", [(1, False), (2, False), (2, True)])
def test_lockstep_in_any_arrival_order_equals_the_in_process_network(R, copies):
    """With copies: what a receiver sees when a rogue replays verified messages (signing.py lets the first
    arrival of each through, whichever it is): each round still takes the one message it consumes."""
    g = make_graph("cycle", 5)
    p = Params(n=5, duration=0.3, seed=3)
    ref = DB.simulate(g, p, [3], "as", rounds=R)
    p_final, p_hat_final = _run_over_lockstep(g, p, 3, R, np.random.default_rng(R), copies)
    np.testing.assert_array_equal(p_final, ref["p_final"][0])
    np.testing.assert_array_equal(p_hat_final, ref["p_hat_final"][0])


def test_realtime_optional_odometry_only_with_its_own_step():
    """Realtime: the answer waits for the required kinds only; odometry goes with it when it is of the step
    answered, else as None (missing), never an older reading."""
    rt = Realtime(optional=("odom",))
    rt.sense(0, "bearings", "b0")
    rt.sense(0, "proximity", "p0")
    rnd = rt.step()
    assert rnd.step == 0 and rnd.sensed["odom"] is None          # none yet: missing
    rt.sense(1, "odom", "o1")
    assert rt.step() is None                                       # odometry alone does not trigger a step
    rt.sense(1, "bearings", "b1")
    rt.sense(1, "proximity", "p1")
    assert rt.step().sensed == {"bearings": "b1", "proximity": "p1", "odom": "o1"}
    rt.sense(2, "bearings", "b2")
    rt.sense(2, "proximity", "p2")
    assert rt.step().sensed["odom"] is None                        # o1 is stale for step 2


def test_lockstep_waits_for_the_odometry_of_the_step():
    ls = Lockstep(0, [], rounds=1, kinds=("bearings", "proximity", "odom"))
    ls.sense(0, "bearings", "b0")
    ls.sense(0, "proximity", "p0")
    assert ls.step() is None
    ls.sense(0, "odom", None)            # a rejected odometry of step 0: the step goes on, without it
    assert ls.step().sensed["odom"] is None
