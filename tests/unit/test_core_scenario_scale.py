"""Defaults that scale with N (docs/method.md, "Defaults at larger N"): the paper's at N <= 7, spaced formation and start box above."""
import numpy as np
import pytest

from bearing_as_agent.core import scenario as S
from bearing_as_agent.core.params import ParamError, Params


def _pairwise_min(p):
    d = np.linalg.norm(p[:, None] - p[None], axis=-1)
    return d[np.triu_indices(len(p), 1)].min()


@pytest.mark.parametrize("n", [2, 3, 5, 7])
def test_defaults_up_to_seven_drones_are_the_papers(n):
    P = Params(n=n)
    theta = 2.0 * np.pi * np.arange(n) / n
    circle = np.stack([2.0 * np.cos(theta), 2.0 * np.sin(theta), np.zeros(n)], axis=1)
    assert np.array_equal(S.desired_formation(P), circle)
    assert S.start_box(P) == 4.0


def _plain_initial_conditions(seed, params):
    """The original sampler, verbatim: one uniform draw per try, accepted if >= min_init_dist from all."""
    rng = np.random.default_rng(seed)
    pts = []
    while len(pts) < params.n:
        q = rng.uniform(0.0, params.box, size=3)
        if all(np.linalg.norm(q - r) >= params.min_init_dist for r in pts):
            pts.append(q)
    p0 = np.array(pts)
    return p0, p0 + rng.normal(0.0, params.sigma_hat, size=(params.n, 3))


def test_initial_conditions_at_seven_drones_equal_the_plain_sampler_bit_for_bit():
    P = Params()
    for seed in range(200):
        a, b = S.initial_conditions(seed, P)
        c, d = _plain_initial_conditions(seed, P)
        assert np.array_equal(a, c) and np.array_equal(b, d), seed


@pytest.mark.parametrize("n", [8, 14, 28, 56, 112, 200])
def test_large_formation_spacing_rule(n):
    P = Params(n=n)
    p = S.desired_formation(P)
    assert p.shape == (n, 3)
    # every pair (not only neighbours) at least FORMATION_SPACING * D_s apart, and the radius is the
    # smallest that achieves it (or formation_radius)
    spacing = _pairwise_min(p)
    assert spacing >= S.FORMATION_SPACING * P.d_safe * (1 - 1e-12)
    radius = np.linalg.norm(p, axis=1)
    assert np.allclose(radius, radius[0])
    assert np.isclose(radius[0], P.formation_radius) or np.isclose(spacing, S.FORMATION_SPACING * P.d_safe)
    assert np.isclose(S.min_spacing(p)[0], spacing)


def test_formation_spacing_follows_d_safe():
    P = Params(n=56, d_safe=0.5, min_init_dist=0.8)
    assert _pairwise_min(S.desired_formation(P)) >= 4 * 0.5 * (1 - 1e-12)


@pytest.mark.parametrize("n", [8, 28, 112])
def test_start_box_keeps_the_papers_density(n):
    P = Params(n=n)
    edge = S.start_box(P)
    assert np.isclose(edge ** 3 / n, 4.0 ** 3 / 7)


@pytest.mark.parametrize("n", [28, 56, 112])
def test_start_box_sampling_succeeds_and_keeps_the_separation(n):
    P = Params(n=n)
    for seed in range(3):
        p0, p_hat0 = S.initial_conditions(seed, P, max_tries=20 * n)   # a jammed box would need far more
        assert p0.shape == p_hat0.shape == (n, 3)
        assert _pairwise_min(p0) >= P.min_init_dist
        assert p0.min() >= 0 and p0.max() <= S.start_box(P)


def test_a_box_too_small_is_a_one_line_error():
    with pytest.raises(ParamError, match="cannot place 112 drones"):
        S.initial_conditions(0, Params(n=112, box=1.0))


def test_dense_formation_is_refused():
    P = Params(n=56)
    dense = S.circle_formation(56, 2.0)               # 0.22 m between neighbours
    with pytest.raises(ParamError, match="at or below d_safe"):
        S.check_formation_spacing(dense, P.d_safe)
    with pytest.raises(ParamError, match="at or below d_safe"):   # exactly D_s apart is refused too
        S.check_formation_spacing(np.array([[0, 0, 0], [0.3, 0, 0], [5, 0, 0]]), 0.3)
    S.check_formation_spacing(S.desired_formation(P), P.d_safe)
