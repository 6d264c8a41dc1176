"""The Agent's plain-float forms of core.qp_clf (distributed/fastmath.py) against the functions they transcribe."""
import math

import numpy as np
import pytest

from bearing_as_agent.core import qp_clf
from bearing_as_agent.distributed import fastmath as fm


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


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
        lam = fm.multiplier(S_num, S_den, 1e-9)
        assert lam == float(qp_clf.multiplier(S_num, S_den, 1e-9))
        np.testing.assert_allclose([0.2 * got[0][q] - lam * got[1][q] for q in range(3)], u_ref, rtol=1e-12,
                                   atol=1e-12)


@pytest.mark.parametrize("seed", range(10))
def test_rate_bounded_qp_terms_match_core(seed):
    rng = np.random.default_rng(100 + seed)
    a, b, v = rng.normal(size=3), float(rng.uniform(0, 2)), rng.normal(size=3)
    mu = float(rng.uniform(0, 20))
    for c in (_unit(rng.normal(size=3)), np.zeros(3)):
        ref = qp_clf.as_rate_terms(a, b, c, v, 0.2, 0.01, mu)
        got = fm.as_rate_terms(a.tolist(), b, c.tolist(), v.tolist(), 0.2, 0.01, mu)
        for x, y in zip(got, ref):
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12)
