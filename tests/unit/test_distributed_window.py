"""The receiver's step window (distributed.messages.Inbox, WINDOW_STEPS): a message from the future is rejected
(`out_of_window`), the sender's real messages keep being accepted, and silence detection keeps working; the
realtime clock that bounds a realtime drone's window (protocol.Realtime.current_step); the simulator's window on
StepDone (ros.scheduler.StepSchedule.in_window)."""
import numpy as np

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_agent.distributed.agent import make_agent
from bearing_as_agent.distributed.config import DistParams
from bearing_as_agent.distributed.messages import WINDOW_STEPS, Inbox, NeighborMessage
from bearing_as_agent.distributed.protocol import Lockstep, Realtime
from bearing_as_sim.engines.world import World
from bearing_as_sim.ros.scheduler import StepSchedule

FORGED_STEP = 2 ** 62


def _inbox():
    return Inbox(0, [1, 6], n_consensus=2, silent_steps=3)


def _msg(sender, step, rnd=1, p_hat=(1.0, 2.0, 3.0)):
    return NeighborMessage(sender, step, rnd, p_hat, (0.0, 0.0, 0.0), (0.5, 0.5))


def test_a_forged_future_step_is_rejected_and_the_real_sender_stays_heard():
    box = _inbox()
    box.accept([_msg(1, 0, 0), _msg(6, 0, 0)])
    forged = _msg(1, FORGED_STEP, 1, p_hat=(9000.0, 9000.0, 9000.0))
    for t in range(1, 6):
        box.at(t)
        box.accept([forged, _msg(1, t), _msg(6, t)])
        assert box.latest[1].step == t and tuple(box.latest[1].p_hat) == (1.0, 2.0, 3.0)
        assert box.silent(t) == []
    assert box.rejected["out_of_window"] == 5 and box.rejected["not_newer"] == 0
    assert box.last_step_heard[1] == 5
    # drone 1 falls silent: after silent_steps it is reported, whatever the forger keeps sending
    for t in range(6, 10):
        box.at(t)
        box.accept([forged, _msg(6, t)])
    assert box.silent(9) == [1]
    assert box.rejected["out_of_window"] == 9


def test_the_window_edge():
    box = _inbox()
    box.at(10)
    assert box.in_window(10 + WINDOW_STEPS) and not box.in_window(11 + WINDOW_STEPS)
    assert box.in_window(0) and not box.in_window(-1)
    box.accept([_msg(1, 10 + WINDOW_STEPS), _msg(6, 11 + WINDOW_STEPS)])
    assert list(box.latest) == [1] and box.rejected["out_of_window"] == 1


def _cycle_agents():
    """(params, graph, world, agents, initial messages) of AS agents on the cycle, initial messages sent."""
    p = Params(duration=0.1)
    g = make_graph("cycle", p.n)
    world = World(g, p, 0)
    agents = [make_agent(g, i, p, world.p_hat0[i], method="as", dist=DistParams(rounds=1), seed=0)
              for i in range(g.n)]
    return p, g, world, agents, [a.initial_message() for a in agents]


def test_the_agent_sets_its_inbox_window_to_its_own_step():
    p, g, world, agents, hello = _cycle_agents()
    a0 = agents[0]
    inbox = [m for m in hello if m.sender in g.neighbors[0]]
    forged = NeighborMessage(1, FORGED_STEP, 1, (9000.0, 9000.0, 9000.0), inbox[0].x, hello[1].consensus)
    u, _ = a0.step(world.measurements(0), inbox + [forged])
    assert a0.inbox.rejected["out_of_window"] == 1 and np.all(np.isfinite(u))
    assert a0.inbox.latest[1].step == 0


def test_lockstep_current_step_is_the_step_being_computed():
    ls = Lockstep(0, [], rounds=1, kinds=("b",))
    assert ls.current_step(123.0) == 0
    ls.sense(0, "b", 1)
    assert ls.step() is not None and ls.current_step(0.0) == 1


def test_realtime_clock_starts_at_ready_and_only_moves_with_wall_time():
    rt = Realtime(dt=0.02)
    assert rt.current_step(100.0) == 0            # before READY: the initial messages only
    rt.start_clock(100.0)
    rt.start_clock(200.0)                         # the first READY is the origin
    assert rt.current_step(100.0) == 0
    assert rt.current_step(100.0 + 0.02 * 50 + 1e-6) == 50
    assert rt.current_step(100.0 + 3600.0) == 180000


def test_the_simulator_looks_at_no_answer_from_the_future():
    s = StepSchedule(3, np.zeros((3, 3)), 1.5)
    s.begin(7, 0.0)
    assert s.in_window(7 + WINDOW_STEPS) and s.in_window(0) and not s.in_window(8 + WINDOW_STEPS)
    assert not s.in_window(FORGED_STEP)


def test_realtime_keeps_the_newest_data_of_each_kind():
    rt = Realtime(kinds=("b", "p"))
    rt.sense(5, "b", "b5")
    rt.sense(3, "b", "b3")          # late (or replayed late): ignored
    rt.sense(5, "p", "p5")
    got = rt.step()
    assert got is not None and got.step == 5 and got.sensed == {"b": "b5", "p": "p5"}


def test_a_realtime_window_follows_the_clock_not_the_step_count():
    """In realtime drones skip different numbers of steps, so their step counts drift apart: a neighbour that
    skipped fewer steps sends a count past this drone's own count + WINDOW_STEPS. With the clock's step as the
    origin (what the agent node gives, protocol.Realtime.current_step) its messages are accepted; a forged
    step past the clock is still rejected."""
    p, g, world, agents, hello = _cycle_agents()
    first = [m for m in hello if m.sender in g.neighbors[0]]
    ahead = WINDOW_STEPS + 3                       # drone 1's count, drone 0 still at count 0
    real = NeighborMessage(1, ahead, 1, hello[1].p_hat, hello[1].x, hello[1].consensus)
    forged = NeighborMessage(1, 10 * ahead, 1, (9000.0, 9000.0, 9000.0), hello[1].x, hello[1].consensus)
    a0 = agents[0]
    a0.step(world.measurements(0), first + [real, forged], window_step=ahead)
    assert a0.inbox.latest[1].step == ahead and a0.inbox.rejected["out_of_window"] == 1
    # without the clock, the count alone would have rejected the real message too
    b0 = make_agent(g, 0, p, world.p_hat0[0], method="as", dist=DistParams(rounds=1), seed=0)
    b0.initial_message()
    b0.step(world.measurements(0), first + [real])
    assert b0.inbox.rejected["out_of_window"] == 1 and b0.inbox.latest[1].step == 0
