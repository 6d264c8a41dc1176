"""Centralized simulator: result contract, batched == one run at a time, mixed batches, workers, and the
fast eigen-tracking path against the exact path (eigh every step) on a short horizon."""
import numpy as np
import pytest

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import ParamError, Params
from bearing_as_sim.engines.centralized import simulate, simulate_many

KEYS_RT = ("lambda4", "lambda5", "estimation_error", "formation_error", "max_speed")
KEYS_R = ("lambda4_final", "estimation_error_final", "formation_error_final", "peak_speed",
          "cbf_active_fraction", "cbf_infeasible_count", "tie_fraction")


def short(**kw):
    base = dict(duration=2.0, dt=0.01)
    base.update(kw)
    return Params(**base)


def test_result_contract():
    P = short(duration=1.05)
    r = simulate(make_graph("cycle", 7), P, [0, 1, 2], "as", record_every=20)
    assert r["t"][0] == 0.0 and abs(r["t"][-1] - 1.05) < 1e-12
    T = len(r["t"])
    for k in KEYS_RT:
        assert r[k].shape == (3, T), k
    for k in KEYS_R:
        assert r[k].shape == (3,), k
    assert r["p_final"].shape == (3, 7, 3) and r["p_hat_final"].shape == (3, 7, 3)
    np.testing.assert_array_equal(r["lambda4_final"], r["lambda4"][:, -1])
    assert np.all(r["peak_speed"] >= r["max_speed"].max(axis=1) - 1e-15)
    assert np.all(r["lambda5"] >= r["lambda4"])
    # lambda4 at t = 0 is g0 * mu2(L) of the cycle, mu2 = 2 - 2 cos(2 pi / 7)
    np.testing.assert_allclose(r["lambda4"][:, 0], 0.5 * (2 - 2 * np.cos(2 * np.pi / 7)), rtol=1e-12)


@pytest.mark.parametrize("method,exact", [("as", True), ("clf", True), ("as", False)])
def test_batched_equals_one_at_a_time(method, exact):
    P = short(duration=3.0)
    g = make_graph("line", 7)
    seeds = [3, 4, 5]
    batch = simulate(g, P, seeds, method, record_every=50, exact=exact)
    for r, s in enumerate(seeds):
        one = simulate(g, P, [s], method, record_every=50, exact=exact)
        for k in KEYS_RT + KEYS_R:
            np.testing.assert_allclose(batch[k][r], one[k][0], rtol=1e-9, atol=1e-12, err_msg=k)
        np.testing.assert_allclose(batch["p_final"][r], one["p_final"][0], rtol=1e-9, atol=1e-12)


def test_mixed_batch_and_workers_equal_separate_runs():
    P = short(duration=1.5, bearing_noise=0.01)
    jobs = [(make_graph("line", 7), "as", [0, 1]), (make_graph("rbr", 7), "clf", [0, 1]),
            (make_graph("cycle", 7), "as", [2])]
    mixed = simulate_many(jobs, P, record_every=30, exact=True)
    par = simulate_many(jobs, P, record_every=30, exact=True, workers=2)
    for (g, m, seeds), res, rp in zip(jobs, mixed, par):
        alone = simulate(g, P, seeds, m, record_every=30, exact=True)
        for k in KEYS_RT + KEYS_R:
            np.testing.assert_allclose(res[k], alone[k], rtol=1e-9, atol=1e-12, err_msg=k)
            np.testing.assert_allclose(rp[k], alone[k], rtol=1e-9, atol=1e-12, err_msg=k)


def test_same_seed_same_start_for_both_methods():
    P = short(duration=0.01)
    g = make_graph("rbr", 7)
    a = simulate(g, P, [7], "as", record_every=1)
    c = simulate(g, P, [7], "clf", record_every=1)
    assert a["estimation_error"][0, 0] == c["estimation_error"][0, 0]
    assert a["formation_error"][0, 0] == c["formation_error"][0, 0]


def _capture_gramians(name, duration, seeds):
    """The AS runs' deflated Gramians Q^T G(t_k) Q at every step of an exact simulation."""
    import bearing_as_sim.engines.tracker as C
    Gs, orig = [], C.EigenTracker.update

    def update(self, G, step, force_exact=False):
        Gs.append(G.copy())
        return orig(self, G, step, force_exact)
    C.EigenTracker.update = update
    try:
        simulate(make_graph(name, 7), Params(duration=duration), seeds, "as", exact=True, record_every=10 ** 6)
    finally:
        C.EigenTracker.update = orig
    return Gs


@pytest.mark.parametrize("name", ["line", "cycle", "rbr"])
def test_eigen_tracker_per_step_accuracy(name):
    """Stated tolerance of the tracker, step by step on a real AS trajectory (3 s, 4 runs): lambda4 and
    lambda5 within 1e-5 relative of numpy.linalg.eigh; the same tie clusters; the tie-cluster projector
    sum_a w_a v_a v_a^T (what the gradient uses) within 1e-3 max-abs at every step, 2e-5 in median
    (measured: max 1.5e-4, median 3e-6; the max occurs at near-ties, where v4 is ill-conditioned)."""
    from bearing_as_agent.core import gramian as GR
    from bearing_as_sim.engines.tracker import EigenTracker
    Gs = _capture_gramians(name, 3.0, [0, 1, 2, 3])
    tr = EigenTracker(7)
    Q = GR.translation_complement(7)
    lam_err, proj_err, mismatches = [], [], 0
    for step, G in enumerate(Gs):                # G: the deflated Gramian Q^T G Q the simulator tracks
        w, V = tr.update(G, step)
        V = Q @ V
        redo = tr.needs_exact(w, 1e-3)
        we, Ve = GR.spectrum(Q @ G @ Q.T)
        K = w.shape[-1]
        wt, st = GR.cluster_weights(w, 1e-3)
        wx, sx = GR.cluster_weights(we, 1e-3)
        ok = ~redo                           # rows the simulator takes from the tracker
        if ok.any():
            lam_err.append(np.max((np.abs(w[:, :2] - we[:, :2]) / we[:, :1])[ok]))
            mismatches += int(np.sum((st != sx)[ok]))
            Pf = np.einsum("rik,rk,rjk->rij", V, wt, V)
            Px = np.einsum("rik,rk,rjk->rij", Ve[..., :K], wx[:, :K], Ve[..., :K])
            proj_err.extend(np.abs(Pf - Px).max(axis=(1, 2))[ok])
        if redo.any():                       # what the simulator does: exact for these runs
            tr._exact(G[redo], np.nonzero(redo)[0])
    assert max(lam_err) < 1e-5
    assert mismatches == 0
    assert max(proj_err) < 1e-3 and np.median(proj_err) < 2e-5
    assert tr.exact_count < 0.1 * 4 * len(Gs)        # mostly tracked, not solved exactly


@pytest.mark.parametrize("name", ["line", "cycle", "rbr"])
def test_fast_path_matches_exact_path_short_horizon(name):
    """Trajectories, fast vs exact, over 0.3 s (30 steps): 1e-4 relative. Beyond that, trajectory-level
    agreement is not a meaningful target: the AS law switches discontinuously (tie status, eigenvalue
    order, QP/CBF activity), and even the exact path turns a 1e-9 perturbation of p_hat(0) into
    differences of 1e-3..0.25 relative within 5 s (docs/performance.md, "Centralized simulator")."""
    P = short(duration=0.3)
    g = make_graph(name, 7)
    seeds = [0, 1, 2, 3]
    ex = simulate(g, P, seeds, "as", record_every=5, exact=True)
    fa = simulate(g, P, seeds, "as", record_every=5, exact=False)
    for k in ("lambda4", "estimation_error", "formation_error"):
        np.testing.assert_allclose(fa[k], ex[k], rtol=1e-4, err_msg=k)


# slow: statistics over 24 runs of 10 s, twice (make test keeps the short-horizon trajectory comparison above)
@pytest.mark.slow
def test_fast_path_matches_exact_path_in_distribution():
    """Final metrics over 8 runs x 10 s x 3 graphs: mean difference below 0.1 standard deviation across
    runs, median per-run relative difference below 2e-2 (measured at 20 s, 12 runs: <= 0.044 std and
    <= 4e-3)."""
    P = short(duration=10.0)
    jobs = [(make_graph(gname, 7), "as", list(range(8))) for gname in ("line", "cycle", "rbr")]
    ex = simulate_many(jobs, P, record_every=100, exact=True)
    fa = simulate_many(jobs, P, record_every=100, exact=False)
    for e, f in zip(ex, fa):
        for k in ("lambda4_final", "estimation_error_final", "formation_error_final"):
            assert abs(e[k].mean() - f[k].mean()) < 0.1 * e[k].std(ddof=1), k
            assert np.median(np.abs(e[k] - f[k]) / np.abs(e[k])) < 2e-2, k


def test_bad_inputs():
    g = make_graph("cycle", 5)
    with pytest.raises(ParamError, match="params.n"):
        simulate(g, short(), [0], "as")
    with pytest.raises(ParamError, match="method"):
        simulate(make_graph("cycle", 7), short(), [0], "pid")
    with pytest.raises(ParamError, match="seeds"):
        simulate(make_graph("cycle", 7), short(), [], "as")


def test_cbf_keeps_safety_distance_in_a_crowded_start():
    # a small box packs drones close; the filter must keep every pair >= d_safe (true positions)
    P = short(duration=2.0, box=1.6, min_init_dist=0.35, d_safe=0.3)
    r = simulate(make_graph("rbr", 7), P, [0, 1, 2, 3], "as", record_every=10)
    p = r["p_final"]
    d = np.linalg.norm(p[:, :, None] - p[:, None, :], axis=-1) + np.eye(7) * 9
    assert d.min() >= 0.3 - 1e-9
    assert r["cbf_active_fraction"].max() > 0


def test_saturation_and_progress_with_workers():
    P = short(duration=0.5, u_max=0.05, cbf=False)
    calls = []
    r = simulate(make_graph("cycle", 7), P, [0, 1, 2], "as", record_every=10, workers=2, progress=calls.append)
    assert r["peak_speed"].max() <= 0.05 + 1e-12
    assert abs(sum(calls) - P.steps) < 1e-9
    assert r["cbf_active_fraction"].max() == 0.0


def test_kernel_that_fails_to_compile_falls_back_to_numpy(monkeypatch, capsys):
    """A numba that imports but cannot compile (e.g. a distribution's numba/llvmlite mismatch): one line on
    stderr, then the numpy forms, same results."""
    from bearing_as_sim.engines.kernels import jit as _numba

    def broken(fn):
        def call(*a, **k):
            raise RuntimeError("LLVM ERROR: simulated")
        return call
    monkeypatch.setattr(_numba, "_numba", lambda: object())          # "installed"
    monkeypatch.setattr(_numba, "_jit", broken)
    monkeypatch.setattr(_numba, "_kernels", {})                      # a fresh process: nothing compiled yet
    monkeypatch.setattr(_numba, "_disabled", False)
    P = short(duration=0.2)
    r = simulate(make_graph("cycle", 7), P, [0], "as", record_every=5)
    assert "numba kernels disabled" in capsys.readouterr().err
    assert not _numba.available()
    ref = simulate(make_graph("cycle", 7), P, [0], "as", record_every=5, compiled=False)
    np.testing.assert_array_equal(r["lambda4"], ref["lambda4"])


def test_errors_of_chunked_records_are_those_of_single_records():
    """BatchSim.flush_errors takes the errors of up to ERROR_CHUNK records in one call: every number is the
    one-record call's (core.metrics on each recorded state), bit for bit, across a chunk boundary."""
    from bearing_as_agent.core import metrics as MET
    from bearing_as_agent.core.params import Params
    from bearing_as_sim.engines import centralized as C
    P = Params(duration=1.4, dt=0.01)
    g = make_graph("cycle", 7)
    sim = C.BatchSim([g, g], ["as", "clf"], [3, 4], P, 1)
    states = []
    for _ in range(sim.steps):
        states.append((sim.p.copy(), sim.p_hat.copy()))
        sim.step()
    states.append((sim.p.copy(), sim.p_hat.copy()))
    res = sim.finish()
    assert len(states) > C.ERROR_CHUNK
    for c, (p, p_hat) in enumerate(states):
        assert np.array_equal(res["estimation_error"][:, c], MET.estimation_error(p_hat, p))
        assert np.array_equal(res["formation_error"][:, c], MET.formation_error(p, sim.p_des))
        assert np.array_equal(res["formation_error_yawfree"][:, c], MET.formation_error_yawfree(p, sim.p_des))


@pytest.mark.parametrize("compiled", [None, False])
def test_gradient_of_a_subset_of_runs_is_the_full_batch_rows(compiled):
    """nominal_input runs a cluster size's gradient pass on its own runs only: every number is the one a pass
    over the whole batch gives those runs, bit for bit, for any subset (one run, a few, out of order), on a
    batch of mixed graphs (edge mask) and cluster sizes 1-3."""
    from bearing_as_agent.core.params import Params
    from bearing_as_sim.engines import centralized as C
    P = Params(duration=0.6, dt=0.01)
    graphs = [make_graph(name, 7) for name in ("line", "cycle", "rbr") for _ in range(3)]
    sim = C.BatchSim(graphs, ["as"] * len(graphs), list(range(len(graphs))), P, 10, compiled=compiled)
    checked = 0
    for k in range(sim.steps):
        sim.step()
        if k % 20 != 5:
            continue
        d_hat = np.sqrt(np.einsum("rkx,rkx->rk", sim.z_hat, sim.z_hat))
        for kc in (1, 2, 3):
            g, scale, _ = sim.gradient(kc, d_hat)
            for rows in (np.array([4]), np.array([0, 8]), np.array([7, 2, 5]), np.arange(0, 9, 2)):
                g_r, scale_r, _ = sim.gradient(kc, d_hat, rows)
                assert np.array_equal(g_r, g[rows]) and np.array_equal(scale_r, scale[rows])
                checked += 1
    assert checked >= 24
