"""World.snapshot(): the state of one step, read after the World stepped on (the realtime simulator records a
step's metrics after it has published the next step's measurements). It must give the numbers a World that
did not step gives, bit for bit, with every vehicle, the camera model and the list and numpy paths."""
import numpy as np
import pytest

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.engines.world import World

CASES = {
    "n7-lists": ("cycle", 7, {}),
    "n9-numpy": ("cycle", 9, {}),
    "lag": ("rbr", 6, {"vehicle": "lag"}),
    "camera": ("cycle", 7, {"fov": 120.0, "sensing_range": 5.0}),
    "noise": ("cycle", 7, {"bearing_noise": 0.01}),
    "rotorpy": ("cycle", 4, {"vehicle": "rotorpy"}),
}


def same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a.hex() == b.hex() or (a != a and b != b)
    return a == b


@pytest.mark.parametrize("case", list(CASES))
def test_a_snapshot_keeps_its_step_after_the_world_steps_on(case):
    graph, n, fields = CASES[case]
    if fields.get("vehicle") == "rotorpy":
        pytest.importorskip("rotorpy")
    P = Params(n=n, dt=0.02, **fields)
    g = make_graph(graph, n)
    a, b = World(g, P, 3), World(g, P, 3)
    rng = np.random.default_rng(0)
    omega = np.zeros(n) if a.sensing else None
    for _ in range(4):
        u = rng.normal(size=(n, 3)) * 0.5
        a.step(u, omega)
        b.step(u, omega)
    p_hat = a.p + rng.normal(size=(n, 3)) * 0.1
    b.measurement_lists(0)   # the simulator has taken the step's measurements (its caches are filled)
    snap = b.snapshot()
    b.step(rng.normal(size=(n, 3)), omega)                   # the World goes on
    ma, ms = a.metrics(p_hat), snap.metrics(p_hat)
    assert ma.keys() == ms.keys()
    bad = [k for k in ma if not same(ma[k], ms[k])]
    assert bad == [], (bad, {k: (ma[k], ms[k]) for k in bad})
    assert np.array_equal(a.p, snap.p) and np.array_equal(a.psi, snap.psi)
    assert not np.array_equal(b.p, snap.p)                   # the World itself did move on
