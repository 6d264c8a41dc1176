"""The Agent's message handling: audit of senders, rejection of malformed messages, silent neighbours,
determinism (arrival order does not matter), bad configuration refused."""
import copy
import math

import numpy as np
import pytest

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_agent.distributed.agent import Agent, make_agent
from bearing_as_agent.distributed.config import DistParams
from bearing_as_agent.distributed.messages import NeighborMessage
from bearing_as_sim.engines import distributed as DB
from bearing_as_sim.engines.world import World

P = Params(duration=0.5)


def _setup(graph_name="cycle", method="as", rounds=1, seed=3):
    g = make_graph(graph_name, P.n)
    world = World(g, P, seed)
    dist = DistParams(rounds=rounds)
    agents = [make_agent(g, i, P, world.p_hat0[i], method=method, dist=dist, seed=seed) for i in range(g.n)]
    hello = [a.initial_message() for a in agents]
    return g, world, agents, hello


def test_every_delivered_message_comes_from_a_graph_neighbour(monkeypatch):
    seen = []
    orig_send = DB.Network.send

    def spy(self, messages):
        before = [{tag: dict(got) for tag, got in box.due.items()} for box in self.boxes]
        orig_send(self, messages)
        for j, box in enumerate(self.boxes):                   # box j: what receiver j will get
            for tag, got in box.due.items():
                for m in got.values():
                    if before[j].get(tag, {}).get(m.sender) is not m:
                        seen.append((m.sender, j))

    monkeypatch.setattr(DB.Network, "send", spy)
    g = make_graph("rbr", P.n)
    out = DB.simulate(g, P.replace(duration=0.2), [0], "as", rounds=2)
    assert seen and all(s in g.neighbors[j] for s, j in seen)
    assert {(s, j) for s, j in seen} == {(i, j) for j in range(g.n) for i in g.neighbors[j]}
    assert out["rejected_count"][0] == 0 and out["stale_uses"][0] == 0


def test_malformed_messages_are_rejected_counted_and_never_used():
    g, world, agents, hello = _setup()
    twin = copy.deepcopy(agents[0])
    nbrs = g.neighbors[0]
    inbox = [m for m in hello if m.sender in nbrs]
    good = inbox[0]
    other = next(j for j in range(g.n) if j not in nbrs and j != 0)
    bad = [
        NeighborMessage(other, 0, 1, good.p_hat, good.x, good.consensus),                  # non-neighbour
        NeighborMessage(0, 0, 1, good.p_hat, good.x, good.consensus),                      # itself
        NeighborMessage(good.sender, 0, 1, good.p_hat[:2], good.x, good.consensus),        # size
        NeighborMessage(good.sender, 0, 1, good.p_hat, good.x, good.consensus[:-1]),       # size
        NeighborMessage(good.sender, 0, 1, (math.nan, 0.0, 0.0), good.x, good.consensus),  # non-finite
        NeighborMessage(good.sender, 0, 1, good.p_hat, good.x, (math.inf,) * agents[0].n_consensus),
        NeighborMessage(good.sender, 0, 0, (9.0, 9.0, 9.0), good.x, good.consensus),       # not newer
    ]
    m0 = world.measurements(0)
    u_bad, msg_bad = agents[0].step(m0, inbox + bad)
    u_ref, msg_ref = twin.step(m0, inbox)
    assert {k: v for k, v in agents[0].inbox.rejected.items() if v} == {"non_neighbor": 2, "size": 2,
                                                                     "non_finite": 2, "not_newer": 1}
    np.testing.assert_array_equal(u_bad, u_ref)
    assert msg_bad == msg_ref
    # a replay of an already accepted message is rejected too
    agents[0].inbox.accept([good])
    assert agents[0].inbox.rejected["not_newer"] == 2


def test_arrival_order_does_not_change_anything():
    g, world, agents, hello = _setup(rounds=2)
    twin = copy.deepcopy(agents)
    boxes = [[m for m in hello if m.sender in g.neighbors[i]] for i in range(g.n)]
    rng = np.random.default_rng(0)
    for step in range(5):
        meas = [world.measurements(i) for i in range(g.n)]
        for r in range(2):
            outs = [agents[i].step(meas[i] if r == 0 else None, boxes[i]) for i in range(g.n)]
            outs2 = [twin[i].step(meas[i] if r == 0 else None, list(rng.permutation(boxes[i])))
                     for i in range(g.n)]
            assert [o[1] for o in outs] == [o[1] for o in outs2]
            boxes = [[outs[j][1] for j in g.neighbors[i]] for i in range(g.n)]
        world.step(np.array([o[0] for o in outs]))


def test_silent_neighbour_is_reported():
    g, world, agents, hello = _setup(graph_name="line")
    a = make_agent(g, 1, P, world.p_hat0[1], dist=DistParams(silent_steps=5))
    a.initial_message()
    msgs = {j: hello[j] for j in (0, 2)}
    for step in range(12):
        # neighbour 2 keeps talking, neighbour 0 fell silent after the handshake
        msgs[2] = NeighborMessage(2, step, 1, hello[2].p_hat, hello[2].x, hello[2].consensus) if step else hello[2]
        a.step(world.measurements(1), [msgs[2]] if step else [hello[0], hello[2]])
        world.step(np.zeros((g.n, 3)))
    assert a.silent_neighbors() == [0]
    assert a.inbox.stale_uses >= 10


def test_bad_configuration_refused_one_line():
    g = make_graph("cycle", P.n)
    with pytest.raises(ParamError, match="method"):
        Agent(0, [1, 6], P, np.zeros(3), {1: np.zeros(3), 6: np.zeros(3)}, np.zeros(3), method="foo")
    with pytest.raises(ParamError, match="neighbours"):
        Agent(0, [0, 1], P, np.zeros(3), {0: np.zeros(3), 1: np.zeros(3)}, np.zeros(3))
    for kw, name in ((dict(drop=1.0), "drop"), (dict(delay=-1), "delay"), (dict(pi_k3=0.3), "pi_k3"),
                     (dict(bogus=1), "bogus"), (dict(rounds=0), "rounds")):
        with pytest.raises(ParamError, match=name) as err:
            DB.simulate(g, P, [0], "as", **kw)
        assert "\n" not in str(err.value)
