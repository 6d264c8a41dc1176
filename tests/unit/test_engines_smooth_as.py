"""The smooth AS law in the batched centralized engine: each step's nominal input against an independent
recomputation from the engine's state (exact eigh of G, the surrogate's weights on the K lowest pairs, the
rate-bounded QP toward the measured velocity), with the integrator and the lag, with and without a limited
camera; the paper's law stays the default; the rate term bounds the command's change per step."""
import numpy as np
import pytest

from bearing_as_agent.core import active_sensing as AS
from bearing_as_agent.core import bearings as B
from bearing_as_agent.core import gramian as GR
from bearing_as_agent.core import qp_clf as QP
from bearing_as_agent.core import sensing as SEN
from bearing_as_agent.core import spectral_surrogate as SS
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.engines import centralized as C


def reference_input(sim):
    """The smooth AS input of every run from the state the engine has just measured (no tracker, no engine code)."""
    P, n, edges = sim.P, sim.n, sim.edges
    Gd = GR.assemble_deflated(sim.W, edges, n)
    lam, Vc = SS.lowest_pairs(Gd, P.as_modes)
    V = np.matmul(GR.translation_complement(n), Vc).reshape(sim.R, n, 3, P.as_modes)
    _, pi = SS.surrogate_weights(lam, P.as_power)
    z = B.edge_vectors(sim.p_hat, edges)
    d_hat = np.linalg.norm(z, axis=-1)
    if sim.sensing:
        g, _, scale = SEN.gradient(V, sim.beta_m, d_hat, sim.psi, edges, sim.camera, P.d_min, weights=pi)
    else:
        g, scale = AS.gradient(V, sim.beta_m, d_hat, edges, P.d_min, weights=pi)
    c = AS.direction(g, scale, P.grad_eps)
    u, _ = QP.as_rate_input(sim.a, sim.b, c, sim.v, P.k, P.eta, P.as_rate_weight)
    return u


@pytest.mark.parametrize("vehicle,fov", [("integrator", 360.0), ("lag", 360.0), ("lag", 120.0)])
def test_each_step_matches_an_independent_recomputation(vehicle, fov):
    P = Params(duration=0.5, as_law="smooth", vehicle=vehicle, u_max=1.0, fov=fov, yaw_law="centroid",
               formation_task="yaw-free")
    g = make_graph("rbr", 7)
    sim = C.BatchSim([g, g], ["as", "as"], [4, 5], P, 10, exact=True, compiled=False)
    moved = 0.0
    for _ in range(P.steps):
        sim.measure(), sim.rates(), sim.spectrum(), sim.nominal_input()
        np.testing.assert_allclose(sim.u, reference_input(sim), atol=1e-10)
        sim.saturate(), sim.cbf(), sim.record(), sim.integrate()
        moved = max(moved, np.abs(sim.v).max())
    assert moved > 0.01


@pytest.mark.parametrize("K", [3, 4])
def test_tracked_eigenpairs_give_the_exact_input(K):
    # the fast tracker (block widened to K + 2) against exact eigh, over the steps between two refreshes, within
    # the tracker's stated tolerance (engines/tracker.py: projectors within 1e-3 of eigh)
    P = Params(duration=0.3, as_law="smooth", as_modes=K)
    g = make_graph("cycle", 7)
    fast = C.BatchSim([g], ["as"], [2], P, 10, compiled=False)
    assert fast.tracker.b >= K + 2
    for _ in range(P.steps):
        fast.measure(), fast.rates(), fast.spectrum(), fast.nominal_input()
        ref = reference_input(fast)
        np.testing.assert_allclose(fast.u, ref, atol=1e-3 * np.abs(ref).max())
        fast.saturate(), fast.cbf(), fast.record(), fast.integrate()


def test_paper_law_is_the_default_and_ignores_the_smooth_fields():
    g = make_graph("rbr", 7)
    P = Params(duration=0.3)
    assert P.as_law == "paper"
    a = C.simulate(g, P, [1, 2], "as", compiled=False)
    b = C.simulate(g, P.replace(as_modes=5, as_power=2.0, as_rate_weight=0.0), [1, 2], "as", compiled=False)
    for key in ("p_final", "p_hat_final", "lambda4", "chatter"):
        np.testing.assert_array_equal(a[key], b[key])
