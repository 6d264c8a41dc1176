"""The hot path's shortcuts against their plain forms: the Agent's measurement conversions (float_rows,
float_vector), its non-finite check, the Inbox's checks with ids that are not plain ints, and the
TagBuffer's batch put."""
import copy
import dataclasses
import math

import numpy as np
import pytest

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_agent.distributed.agent import float_rows, float_vector, make_agent
from bearing_as_agent.distributed.messages import Inbox, NeighborMessage
from bearing_as_agent.distributed.protocol import TagBuffer
from bearing_as_sim.engines.world import World

P = Params(duration=0.2)


def _plain_rows(a, k):
    return np.asarray(a, dtype=float).reshape(k, 3).tolist()


@pytest.mark.parametrize("make", [
    lambda r: r,                                   # the World's (k, 3) float64 array: the shortcut
    lambda r: r.astype(np.float32),
    lambda r: r.reshape(-1),                       # flat, as a decoded message may carry it
    lambda r: r.tolist(),                          # lists of floats (the in-process World's): the shortcut
    lambda r: [[np.float64(x) for x in row] for row in r.tolist()],   # numpy scalars: converted
    lambda r: [[int(10 * x) for x in row] for row in r.tolist()],     # ints: converted
    lambda r: [tuple(row) for row in r.tolist()],
    lambda r: np.asfortranarray(r),
    lambda r: r[:, ::-1][:, ::-1],                 # a non-contiguous view
    lambda r: r.astype(">f8"),                     # non-native byte order
])
def test_float_rows_and_vector_equal_the_plain_conversion(make):
    rng = np.random.default_rng(1)
    for k in (0, 1, 3):
        r = rng.normal(size=(k, 3))
        got = float_rows(make(r), k)
        assert got == _plain_rows(make(r), k) and all(type(v) is float for row in got for v in row)
    v = make(rng.normal(size=(1, 3)))
    v = v[0] if isinstance(v, list) else v.reshape(-1)
    got = float_vector(v)
    assert got == np.asarray(v, dtype=float).reshape(3).tolist() and all(type(x) is float for x in got)
    with pytest.raises(ValueError):
        float_rows(np.zeros((2, 3)), 3)             # the wrong count still fails as the plain form does


def _agent_and_measurements():
    g = make_graph("cycle", P.n)
    world = World(g, P, 0)
    a = make_agent(g, 0, P, world.p_hat0[0], seed=0)
    return a, world.measurements(0)


@pytest.mark.parametrize("field,where", [("bearings", (1, 2)), ("applied_velocity", (0,)),
                                         ("prox_rel", (0, 1))])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_measurement_is_refused_wherever_it_is(field, where, bad):
    a, m = _agent_and_measurements()
    a.initial_message()
    if field == "prox_rel":
        m = dataclasses.replace(m, prox_ids=(3,), prox_rel=np.array([[1.0, 0.5, 0.0]]))
    arr = np.array(getattr(m, field), dtype=float)
    arr[where] = bad
    with pytest.raises(ValueError, match="non-finite"):
        a._begin(dataclasses.replace(m, **{field: arr}))


def test_huge_finite_measurements_are_not_taken_for_non_finite_ones():
    a, m = _agent_and_measurements()
    big = np.array([[1e308, 1e308, 0.0], [1e308, 0.0, 0.0]])   # their sum overflows; every number is finite
    a._begin(dataclasses.replace(m, prox_ids=(2, 5), prox_rel=big))
    assert a._prox_l == big.tolist()


def test_inbox_checks_ids_that_are_not_plain_ints_as_the_plain_ones():
    g = make_graph("cycle", P.n)
    world = World(g, P, 0)
    agents = [make_agent(g, i, P, world.p_hat0[i], seed=0) for i in range(g.n)]
    good = agents[1].initial_message()
    variants = {"np.int64": np.int64, "float": float, "int": int}
    for name, conv in variants.items():
        box, ref = Inbox(0, (1, 6), agents[0].n_consensus, 50), Inbox(0, (1, 6), agents[0].n_consensus, 50)
        m = dataclasses.replace(good, sender=conv(good.sender), step=conv(good.step), round=conv(good.round))
        assert box.reason(m) is None, name
        box.accept([m])
        ref.accept([good])
        assert box.latest.keys() == ref.latest.keys() and box.last_step_heard == ref.last_step_heard, name
        assert all(type(j) is int for j in box.senders_seen) and box.rejected == ref.rejected, name
    box = Inbox(0, (1, 6), agents[0].n_consensus, 50)
    cases = {"non_neighbor": dataclasses.replace(good, sender="x"),
             "size": dataclasses.replace(good, step="x"),
             "out_of_window": dataclasses.replace(good, step=np.int64(10 ** 9)),
             "non_finite": dataclasses.replace(good, heading=math.nan)}
    for why, m in cases.items():
        assert box.reason(m) == why
    box.accept(list(cases.values()))
    assert {k: v for k, v in box.rejected.items() if v} == dict.fromkeys(cases, 1)
    # seen measurements enter the finite check too
    seen = dataclasses.replace(good, seen_ids=(0,), seen_weights=(1.0,), seen_bearings=(0.0, math.inf, 0.0))
    assert box.reason(seen) == "non_finite"


def test_tag_buffer_put_all_equals_puts_in_order():
    msgs = [NeighborMessage(s, 1, 1, (0.0,) * 3, (0.0,) * 3, ()) for s in (4, 1, 4)]
    a, b = TagBuffer(0, [1, 4]), TagBuffer(0, [1, 4])
    a.put((0, 0), msgs[0])
    b.put((0, 0), msgs[0])
    for m in msgs:
        a.put((1, 1), m)
    b.put_all((1, 1), msgs)
    assert {t: list(d.items()) for t, d in a.due.items()} == {t: list(d.items()) for t, d in b.due.items()}
    assert copy.copy(b.take((1, 1)))[4] is msgs[2]
