"""The in-process distributed backend against the centralized one (paired seeds, short horizon) and under
message loss. Horizons are short to keep the suite fast; the long-horizon fidelity is a command
(`python -m bearing_as_sim.bench fidelity`, docs/results.md, "The distributed controller")."""
import numpy as np
import pytest

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.engines import centralized as C
from bearing_as_sim.engines import distributed as DB

P = Params(duration=5.0)
KEYS = ("lambda4_final", "estimation_error_final", "formation_error_final")
REQUIRED = ("t", "lambda4", "lambda5", "estimation_error", "formation_error", "max_speed", "lambda4_final",
            "estimation_error_final", "formation_error_final", "peak_speed", "cbf_active_fraction",
            "cbf_infeasible_count", "tie_fraction", "p_final", "p_hat_final", "lambda4_hat", "v4_alignment",
            "consensus_error", "rejected_count")


@pytest.fixture(scope="module")
def paired():
    g = make_graph("cycle", P.n)
    seeds = [0, 1, 2]
    return {m: (DB.simulate(g, P, seeds, m), C.simulate(g, P, seeds, m)) for m in ("clf", "as")}


def test_result_contract(paired):
    d, c = paired["as"]
    for key in REQUIRED:
        assert key in d, key
    for key in c:
        assert key in d and np.shape(d[key]) == np.shape(c[key]), key
    np.testing.assert_array_equal(d["t"], c["t"])
    # same seeds -> same initial state in both backends
    np.testing.assert_allclose(d["formation_error"][:, 0], c["formation_error"][:, 0], rtol=1e-12)
    np.testing.assert_allclose(d["estimation_error"][:, 0], c["estimation_error"][:, 0], rtol=1e-12)


def test_clf_runs_match_centralized_run_for_run(paired):
    # CLF-only differs from the centralized law only by the consensus estimate of the two sums.
    # Measured at T = 5 s on 3 seeds: per-run gaps <= 1.9% (lambda4 0.3-0.7%, errors 0.3-1.9%).
    d, c = paired["clf"]
    for key in KEYS:
        gap = np.abs(d[key] - c[key]) / np.abs(c[key])
        assert np.all(gap < 0.05), (key, gap)


def test_as_runs_match_centralized_on_average(paired):
    # AS also estimates v4 by the power iteration (converging into a near-tied cluster rather than onto v4,
    # one round per step) and its trajectories separate from the centralized ones: measured at T = 5 s,
    # per-run gaps up to 18%, gaps of the 3-run means 9% (lambda4), 3% (estimation), 8% (formation).
    d, c = paired["as"]
    for key in KEYS:
        gap = abs(d[key].mean() - c[key].mean()) / abs(c[key].mean())
        assert gap < 0.2, (key, gap)


def test_deterministic_per_seed():
    g = make_graph("line", P.n)
    a = DB.simulate(g, P.replace(duration=0.5), [4], "as", drop=0.2, delay=1, rounds=2)
    b = DB.simulate(g, P.replace(duration=0.5), [4], "as", drop=0.2, delay=1, rounds=2)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])


def test_ten_percent_drops_still_reach_the_formation():
    # Measured (cycle, AS, T = 10 s, seeds 0, 1): formation error 3.07 -> 0.44 and 2.05 -> 0.84 with 10%
    # drops (0.49, 0.89 without); median relative error of the QP-sum consensus 0.056, 0.040 (0.052, 0.029
    # without drops), max 0.35 (0.20): the edge-flow consensus conserves the sums, so nothing accumulates.
    g = make_graph("cycle", P.n)
    d = DB.simulate(g, P.replace(duration=10.0), [0, 1], "as", drop=0.1)
    assert np.all(d["dropped_count"] > 0) and np.all(d["rejected_count"] == 0)
    assert np.all(d["formation_error_final"] < 0.5 * d["formation_error"][:, 0])
    late = d["consensus_error"][:, 3:]
    assert np.all(np.median(late, axis=1) < 0.1) and np.all(late.max(axis=1) < 0.5)
    assert np.all(np.isfinite(d["lambda4_hat"][:, -1]))


def test_one_step_delay_stays_stable():
    # Without the age scaling of the edge flows a delay of one step diverged (formation error 1e29 after
    # 60 s). Measured with it (cycle, AS, 60 s, seeds 0, 1): formation error 0.42, 0.84 (0.44, 0.85 without
    # delay), median consensus error 0.024.
    g = make_graph("cycle", P.n)
    d = DB.simulate(g, P.replace(duration=5.0), [0], "as", delay=1)
    assert np.all(d["stale_uses"] > 0)
    assert np.all(d["formation_error_final"] < 0.8 * d["formation_error"][:, 0])
    assert np.all(d["consensus_error"][:, 2:].max(axis=1) < 0.5)
