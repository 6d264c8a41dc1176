"""Dynamic average consensus (distributed/consensus.py): tracking of slowly varying averages (sums crossing
zero), exact conservation, and drift under message loss -- the Agent's EdgeFlowConsensus against the plain
first-order law with hold-last-value."""
import numpy as np
import pytest

from bearing_as_agent.core import graphs
from bearing_as_agent.distributed.consensus import EdgeFlowConsensus, consensus_round, metropolis_weights


def _weights(graph):
    deg = [len(nb) for nb in graph.neighbors]
    return [metropolis_weights(deg[i], [deg[j] for j in graph.neighbors[i]]) for i in range(graph.n)]


def _run_plain(graph, inputs, leak, drop=0.0, seed=0):
    """Plain first-order law; a dropped message is replaced by the last value received (hold)."""
    T, n, K = inputs.shape
    wts = _weights(graph)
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


def _run_flow(graph, inputs, drop=0.0, seed=0):
    """EdgeFlowConsensus as the Agent runs it; returns (estimates (T, N, K), in-flight-corrected sums (T, K))."""
    T, n, K = inputs.shape
    wts = _weights(graph)
    ag = [EdgeFlowConsensus(i, graph.neighbors[i], wts[i], inputs[0, i]) for i in range(n)]
    rng = np.random.default_rng(seed)
    held = {(i, j): ag[j].payload() for i in range(n) for j in graph.neighbors[i]}
    out = np.empty_like(inputs)
    total = np.empty((T, K))
    out[0], total[0] = inputs[0], inputs[0].sum(axis=0)
    for t in range(1, T):
        pays = [a.payload() for a in ag]
        for (i, j) in held:
            if rng.random() >= drop:
                held[(i, j)] = pays[j]
        for i in range(n):
            ag[i].round(inputs[t, i], {j: held[(i, j)] for j in graph.neighbors[i]})
        out[t] = [a.z for a in ag]
        # flows computed by the owner but not yet applied by the other end (in flight)
        flight = np.zeros(K)
        for i in range(n):
            for j in ag[i].up:
                flight += np.array(ag[i].F[j]) - np.array(ag[j].applied[i])
        total[t] = out[t].sum(axis=0) - flight
    return out, total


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
    z, _ = _run_flow(g, r)
    avg = r.mean(axis=1, keepdims=True)
    assert np.any(avg[:, 0, 0] > 0) and np.any(avg[:, 0, 0] < 0)      # the average crosses zero
    scale = np.abs(r).max()
    err = np.abs(z - avg)[300:]                                          # after the initial transient
    assert err.max() < 0.01 * scale                                      # measured: 0.34% on the line


def test_sum_conserved_exactly_even_with_losses():
    g = graphs.make_graph("line", 7)
    r = _inputs(7, 400, period=50.0)                                   # fast inputs: big disagreement
    for drop in (0.0, 0.3):
        _, total = _run_flow(g, r, drop=drop, seed=1)
        np.testing.assert_allclose(total, r.sum(axis=1), atol=1e-11)
    z = _run_plain(g, r, leak=0.0)
    np.testing.assert_allclose(z.sum(axis=1), r.sum(axis=1), atol=1e-11)
    z = _run_plain(g, r, leak=0.0, drop=0.3, seed=1)
    assert np.abs(z.sum(axis=1) - r.sum(axis=1)).max() > 1e-3          # the plain law loses it


def test_drift_under_drops():
    g = graphs.make_graph("line", 7)
    r = _inputs(7, 6000, period=2000.0)
    avg = r.mean(axis=1)
    z, _ = _run_flow(g, r, drop=0.1, seed=5)
    flow_err = np.abs(z.mean(axis=1) - avg)[1000:].max()
    plain = {leak: np.abs(_run_plain(g, r, leak, drop=0.1, seed=5).mean(axis=1) - avg)[1000:].max()
             for leak in (0.0, 1e-2)}
    # Measured with this seed (inputs' scale ~3.4): error of the network mean of the estimates over
    # rounds 1000-6000: edge flows 0.0099 (in-flight flows only, no accumulation; 0.0052 without drops),
    # plain law with hold 0.139 without leakage (never recovers), 0.019 with leakage 1e-2 (which biases
    # every estimate by ~15% of the inputs' spread instead).
    assert flow_err < 0.02
    assert plain[0.0] > 5 * flow_err


def _run_flow_delayed(graph, inputs, delay, scale_by_age=True):
    """EdgeFlowConsensus with every message `delay` rounds late (the owner scales by 1/(1 + age))."""
    T, n, K = inputs.shape
    wts = _weights(graph)
    ag = [EdgeFlowConsensus(i, graph.neighbors[i], wts[i], inputs[0, i]) for i in range(n)]
    hist = [[a.payload() for a in ag]]
    out = np.empty_like(inputs)
    out[0] = inputs[0]
    for t in range(1, T):
        pays = hist[max(0, len(hist) - 1 - delay)]
        age = min(delay, len(hist) - 1)
        for i in range(n):
            ages = {j: age for j in graph.neighbors[i]} if (scale_by_age and age) else None
            ag[i].round(inputs[t, i], {j: pays[j] for j in graph.neighbors[i]}, ages=ages)
        hist.append([a.payload() for a in ag])
        out[t] = [a.z for a in ag]
    return out


@pytest.mark.parametrize("delay", [1, 2, 5])
def test_late_messages_stay_stable_with_age_scaling(delay):
    g = graphs.make_graph("cycle", 7)
    r = _inputs(7, 2500, period=2000.0)
    avg = r.mean(axis=1, keepdims=True)
    err = np.abs(_run_flow_delayed(g, r, delay) - avg)[1000:].max()
    # measured max error (inputs' scale ~3.4): 0.031, 0.047, 0.096 for 1, 2, 5 rounds late
    assert err < 0.05 * (1 + delay) / 2
    if delay == 1:
        with np.errstate(all="ignore"):
            bad = np.abs(_run_flow_delayed(g, r[:600], delay, scale_by_age=False) - avg[:600])[-1].max()
        assert not bad < 1.0                                              # unscaled: diverges
