"""The Agent's plain-float formulas (distributed/fastmath.py) against the core functions they transcribe."""
import math

import numpy as np
import pytest

from bearing_as_agent.core import active_sensing, cbf, observer, qp_clf
from bearing_as_agent.distributed import fastmath as fm


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.mark.parametrize("seed", range(20))
def test_gradient_direction_matches_core(seed):
    rng = np.random.default_rng(seed)
    K = int(rng.integers(1, 6))
    x_i, x_n = rng.normal(size=3), rng.normal(size=(K, 3))
    s = rng.uniform(0.1, 2.0)
    beta = _unit(rng.normal(size=(K, 3)))
    ph_i = rng.normal(size=3)
    ph_n = ph_i + rng.normal(size=(K, 3)) * (0.05 if seed % 4 == 0 else 1.0)   # some below d_min
    v_diff = (x_i[None] - x_n) * s
    d_hat = np.linalg.norm(ph_n - ph_i, axis=-1)
    g, scale = active_sensing.gradient_i(v_diff, beta, d_hat, 0.1)
    for eps in (1e-9, 0.5 * np.linalg.norm(g) / scale, 2.0 * np.linalg.norm(g) / scale):
        c_ref = active_sensing.direction(g, scale, eps)
        c, g2, sc2 = fm.gradient_direction(x_i.tolist(), x_n.tolist(), s, beta.tolist(), ph_i.tolist(),
                                           ph_n.tolist(), 0.1, eps)
        np.testing.assert_allclose(g2, g, rtol=1e-12, atol=1e-14)
        assert math.isclose(sc2, scale, rel_tol=1e-12)
        np.testing.assert_allclose(c, c_ref, atol=1e-12)


@pytest.mark.parametrize("seed", range(20))
def test_formation_and_qp_terms_match_core(seed):
    rng = np.random.default_rng(seed)
    K = int(rng.integers(1, 6))
    ph_i, pd_i = rng.normal(size=3), rng.normal(size=3)
    ph_n, pd_n = rng.normal(size=(K, 3)), rng.normal(size=(K, 3))
    a_ref, b_ref = qp_clf.formation_terms_i(ph_i - pd_i, ph_n - pd_n, 1.3)
    a, b = fm.formation_terms(ph_i.tolist(), pd_i.tolist(), ph_n.tolist(), pd_n.tolist(), 1.3)
    np.testing.assert_allclose(a, a_ref, rtol=1e-12, atol=1e-14)
    assert math.isclose(b, float(b_ref), rel_tol=1e-12)
    for c in (_unit(rng.normal(size=3)), np.zeros(3)):
        ref = qp_clf.as_terms(a_ref, b_ref, c, 0.2, 0.01)
        got = fm.as_terms(a, b, c.tolist(), 0.2, 0.01)
        for x, y in zip(got, ref):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
        Hc, Ha, num, den = ref
        S_num, S_den = num * 3.0 + rng.normal(), den * 2.0
        u_ref = qp_clf.as_input_from_sums(Hc, Ha, S_num, S_den, 0.2, eps=1e-9)
        lam = max(0.0, S_num) / max(S_den, 1e-9)
        np.testing.assert_allclose([0.2 * got[0][q] - lam * got[1][q] for q in range(3)], u_ref, rtol=1e-12,
                                   atol=1e-12)


@pytest.mark.parametrize("seed", range(10))
def test_observer_rate_matches_core(seed):
    rng = np.random.default_rng(seed)
    K = int(rng.integers(1, 6))
    ph_i, ph_n, u = rng.normal(size=3), rng.normal(size=(K, 3)), rng.normal(size=3)
    beta = _unit(rng.normal(size=(K, 3)))
    ref = observer.observer_rate_i(ph_i, ph_n, beta, u, 0.1)
    got = fm.observer_rate(ph_i.tolist(), ph_n.tolist(), beta.tolist(), u.tolist(), 0.1)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("seed", range(40))
def test_cbf_violation_check_matches_core(seed):
    rng = np.random.default_rng(seed)
    P = int(rng.integers(1, 5))
    rel = rng.normal(size=(P, 3)) * 0.6
    u = rng.normal(size=3) * 2.0
    _, active, _ = cbf.cbf_filter_i(u, rel, 0.3, 10.0)
    assert fm.cbf_violated(u.tolist(), rel.tolist(), 0.3, 10.0) == bool(np.any(active))
