"""Dynamic average consensus (distributed/consensus.py): tracking, conservation, drift under drops."""
import numpy as np
import pytest

from bearing_as_agent.core import graphs
from bearing_as_agent.distributed.config import DistParams
from bearing_as_agent.distributed.consensus import consensus_round, metropolis_weights


def _run(graph, inputs, leak, drop=0.0, seed=0):
    """inputs: (T, N, K) input sequence, one consensus round per row. Returns estimates (T, N, K).
    A dropped message is replaced by the last value received from that sender (hold)."""
    T, n, K = inputs.shape
    deg = [len(nb) for nb in graph.neighbors]
    wts = [metropolis_weights(deg[i], [deg[j] for j in graph.neighbors[i]]) for i in range(n)]
    rng = np.random.default_rng(seed)
    z = [list(inputs[0, i]) for i in range(n)]
    held = {(i, j): list(z[j]) for i in range(n) for j in graph.neighbors[i]}
    out = np.empty_like(inputs)
    out[0] = inputs[0]
    for t in range(1, T):
        for (i, j) in held:
            if rng.random() >= drop:
                held[(i, j)] = list(z[j])
        z = [consensus_round(z[i], inputs[t, i], inputs[t - 1, i], [held[(i, j)] for j in graph.neighbors[i]],
                             wts[i], leak) for i in range(n)]
        out[t] = z
    return out


def _inputs(n, T, seed=0, period=10000.0):
    """Slowly varying inputs whose sum crosses zero (channel 0) plus a positive channel (1)."""
    rng = np.random.default_rng(seed)
    k = np.arange(T)[:, None]
    amp, ph = rng.uniform(0.5, 1.5, n), rng.uniform(0, 2 * np.pi, n)
    off = rng.normal(0, 0.5, n)
    ch0 = amp * np.sin(2 * np.pi * k / period + ph) + off - off.mean() + 0.3 * np.sin(2 * np.pi * k / period)
    ch1 = 2.0 + amp * np.cos(2 * np.pi * k / (0.7 * period) + ph)
    return np.stack([ch0, ch1], axis=-1)


@pytest.mark.parametrize("name", ["line", "cycle", "rbr"])
def test_tracks_slowly_varying_average(name):
    g = graphs.make_graph(name, 7)
    r = _inputs(7, 6000)
    z = _run(g, r, leak=DistParams().cons_leak)
    avg = r.mean(axis=1, keepdims=True)
    assert np.any(avg[:, 0, 0] > 0) and np.any(avg[:, 0, 0] < 0)      # the average crosses zero
    scale = np.abs(r).max()
    err = np.abs(z - avg)[300:]                                          # after the initial transient
    assert err.max() < 0.01 * scale


def test_sum_conserved_without_leak_or_drops():
    g = graphs.make_graph("line", 7)
    r = _inputs(7, 500, period=50.0)                                   # fast inputs: big disagreement
    z = _run(g, r, leak=0.0)
    np.testing.assert_allclose(z.sum(axis=1), r.sum(axis=1), atol=1e-11)


def test_drift_under_drops_is_bounded_by_leak():
    g = graphs.make_graph("line", 7)
    r = _inputs(7, 6000, period=2000.0)
    avg = r.mean(axis=1)
    drift = {}
    for leak in (0.0, 1e-3, 1e-2):
        z = _run(g, r, leak=leak, drop=0.1, seed=5)
        drift[leak] = np.abs(z.mean(axis=1) - avg)[1000:].max()          # error of the network mean
    # Measured with this seed (inputs' scale ~3): max error of the network mean 0.139 with no leakage
    # (it never recovers), 0.057 with leak 1e-3, 0.019 with leak 1e-2; most of it is picked up while the
    # initial disagreement is large.
    assert drift[1e-3] < 0.1 and drift[1e-2] < 0.03
    assert drift[1e-2] < drift[0.0] / 3
