"""Distributed power iteration for v4 and lambda4 of the matrix-weighted Gramian G (docs/method.md, "Distributed
pieces"; Yang et al., Automatica 2010; Zelazo et al., IJRR 2015), one drone's share.

Drone i holds x_i in R^3 and, once per communication round (iteration time, decoupled from dt),

    x_i <- (x_i - h (G x)_i - k1 m_hat_i) * s_i,     s_i = (q_hat_i - |m_hat_i|^2)^(-k3),
    (G x)_i = sum_{j in N_i} W_ij (x_i - x_j)            ([G]_ij = -W_ij, [G]_ii = sum_j W_ij),

with m_hat_i ~ avg(x) (3) and q_hat_i ~ avg(|x|^2) from dynamic average consensus (consensus.py). This is the
paper's x' = -k1 avg(x) - k2 (G x)_i - k3 (avg|x|^2 - 1) x_i stepped with unit step in iteration time and
k2 = h, with two changes to the normalisation, both measured necessary:
- it uses the *centred* second moment avg|x|^2 - |avg x|^2, so that a translation offset of x (e.g. left by
  consensus drift after lost messages) does not shrink v4's estimate;
- it is geometric, s = q^-k3 ~ 1 - k3 (q - 1) near q = 1, instead of linear. The linear law's equilibrium is
  avg|x|^2 = 1 - h lambda4 / k3, which goes negative (x collapses to 0) as soon as h lambda4 > k3 -- the
  paper's condition k3 > k2 lambda4, violated on rigid graphs where lambda4 grows. The geometric law's
  equilibrium is avg|x|^2 = (1 - h lambda4)^(1/k3) > 0 for every lambda4, and log q contracts by (1 - 2 k3)
  per round, hence 0 < k3 <= 0.5 (k3 = 0.5 is a hard renormalisation) for exact averages; with consensus
  estimates the loop is slower and we allow k3 <= 0.1 (config.py: 0.2 measured unstable).

Conditioning and the choice of h (docs/method.md): explicit stepping needs h lambda_max(G) < 2 while the rate is
h (lambda5 - lambda4), and lambda_max(G) ~ 100-150 against lambda4 ~ 0.01-1. We therefore rescale G by an
a-priori, rigorous and locally computable bound instead of a tuned constant:

    W_k(t) <= w_bar(t) I3,  w_bar' = -rho w_bar + 1, w_bar(0) = g0     (since Pi_k <= I3; the same recursion as
                                                                        the Euler update of W, so it holds for
                                                                        the discrete Gramian too)
    G = sum_k (e_k e_k^T) (x) W_k <= w_bar (L (x) I3)  =>  lambda_max(G) <= w_bar * lap_bound,

with lap_bound >= mu_N(L) the Anderson-Morley bound max_{(i,j) in E} (deg_i + deg_j) (known from the fixed
graph; w_bar is the same at every drone because t and rho are). Then h = pi_step / lambda_bar with
pi_step <= 1, so I - hG has its spectrum in [0, 1] on every configuration: the iteration is a power iteration
on I - hG, whose dominant eigenvector off the translations (which k1 deflates) is v4, with ratio
(1 - h lambda5)/(1 - h lambda4) ~ 1 - h (lambda5 - lambda4) per round. No setting of dt, rounds or G can make
it unstable; the cost is speed: convergence needs ~1/(h (lambda5 - lambda4)) rounds, which is why rounds per
control step is a parameter and why a (near) tie yields a vector in the tied eigenspace, not v4 itself.

lambda4 by the Rayleigh quotient lambda4_hat = avg(x_i^T (G x)_i) / (avg|x|^2 - |avg x|^2) (its error is
second order in the direction error; x^T G x is translation-invariant because G (1 (x) I3) = 0).
v4_i ~ (x_i - m_hat_i) / sqrt(N (q_hat_i - |m_hat_i|^2)) (unit-norm v4 estimate from the consensus
normalisation).

Consensus channel layout of this module (5 numbers, first in the message's `consensus` list):
    [0:3] avg(x)   [3] avg(|x|^2)   [4] avg(x_i^T (G x)_i)
Plain float math on lists of 3 (see consensus.py for why).
"""
from __future__ import annotations

import math
from typing import Sequence

N_CHANNELS = 5
CH_MEAN, CH_SQ, CH_RAY = 0, 3, 4


def lap_bound(degrees: Sequence[int], edges) -> float:
    """Anderson-Morley bound max over edges (deg_i + deg_j) >= mu_N(L), the largest Laplacian eigenvalue."""
    return float(max(degrees[int(i)] + degrees[int(j)] for i, j in edges))


def w_bar_next(w_bar: float, rho: float, dt: float) -> float:
    """One Euler step of the bound w_bar' = -rho w_bar + 1 (W_k <= w_bar I3 stays true for the Euler
    Gramian W+ = (1 - rho dt) W + dt Pi when rho dt < 1)."""
    return (1.0 - rho * dt) * w_bar + dt


def sym6(M) -> list[float]:
    """Symmetric 3x3 as 6 floats (xx, xy, xz, yy, yz, zz)."""
    return [float(M[0][0]), float(M[0][1]), float(M[0][2]), float(M[1][1]), float(M[1][2]), float(M[2][2])]


def g_times_x(x_i: Sequence[float], x_neighbors: Sequence[Sequence[float]],
              W_blocks: Sequence[Sequence[float]]) -> list[float]:
    """(G x)_i = sum_j W_ij (x_i - x_j), neighbours in sorted-id order, W_ij as 6 floats (sym6)."""
    gx0 = gx1 = gx2 = 0.0
    xi0, xi1, xi2 = x_i
    for W, xj in zip(W_blocks, x_neighbors):
        d0, d1, d2 = xi0 - xj[0], xi1 - xj[1], xi2 - xj[2]
        gx0 += W[0] * d0 + W[1] * d1 + W[2] * d2
        gx1 += W[1] * d0 + W[3] * d1 + W[4] * d2
        gx2 += W[2] * d0 + W[4] * d1 + W[5] * d2
    return [gx0, gx1, gx2]


def centred_moment(z: Sequence[float]) -> float:
    """avg|x|^2 - |avg x|^2 from this drone's consensus estimates."""
    return z[CH_SQ] - (z[0] * z[0] + z[1] * z[1] + z[2] * z[2])


def pi_inputs(x_i: Sequence[float], gx: Sequence[float]) -> list[float]:
    """This drone's inputs to the power-iteration consensus channels: [x_i, |x_i|^2, x_i^T (G x)_i]."""
    return [x_i[0], x_i[1], x_i[2], x_i[0] * x_i[0] + x_i[1] * x_i[1] + x_i[2] * x_i[2],
            x_i[0] * gx[0] + x_i[1] * gx[1] + x_i[2] * gx[2]]


def pi_update(x_i: Sequence[float], gx: Sequence[float], z: Sequence[float], h: float, k1: float,
              k3: float) -> list[float]:
    """x_i <- (x_i - h (G x)_i - k1 m_hat) * (q_hat - |m_hat|^2)^-k3 (module docstring); no rescaling while
    the moment estimate is not positive (a transient of the consensus)."""
    q = centred_moment(z)
    s = math.exp(-k3 * math.log(q)) if q > 0.0 else 1.0
    return [s * (x_i[c] - h * gx[c] - k1 * z[c]) for c in range(3)]


def rayleigh(z: Sequence[float]) -> float:
    """lambda4_hat = avg(x^T G x) / (avg|x|^2 - |avg x|^2); nan while the moment estimate is not positive."""
    q = centred_moment(z)
    return z[CH_RAY] / q if q > 0.0 else math.nan


def v4_estimate(x_i: Sequence[float], z: Sequence[float], n: int) -> list[float]:
    """v4_i ~ (x_i - m_hat) / sqrt(N (q_hat - |m_hat|^2)); zeros while the moment estimate is not positive."""
    q = centred_moment(z)
    if not q > 0.0:
        return [0.0, 0.0, 0.0]
    s = 1.0 / math.sqrt(n * q)
    return [(x_i[c] - z[c]) * s for c in range(3)]


class PowerIterationState:
    """One drone's power-iteration state: x_i and (G x)_i of the current iterate.

    A communication round is (1) `inputs(x_j received, W)`: (G x)_i for the current iterate and this drone's
    inputs [x, |x|^2, x^T G x] to the consensus; (2) the consensus round (run by the owner, e.g. the Agent,
    together with its other channels); (3) `update(z)`: the power-iteration step with the fresh estimates.
    `x_used` is the iterate the estimates refer to (the one consistent with the neighbours' x_j)."""

    __slots__ = ("x", "x_used", "gx")

    def __init__(self, x0: Sequence[float]):
        self.x = [float(v) for v in x0]
        self.x_used = list(self.x)
        self.gx = [0.0, 0.0, 0.0]

    def initial_inputs(self) -> list[float]:
        """Inputs before (G x)_i is known: the Rayleigh input is 0 (z(0) = r(0) keeps sum z = sum r)."""
        return pi_inputs(self.x, [0.0, 0.0, 0.0])

    def inputs(self, x_neighbors, W_blocks) -> list[float]:
        self.gx = g_times_x(self.x, x_neighbors, W_blocks)
        self.x_used = self.x
        return pi_inputs(self.x, self.gx)

    def update(self, z: Sequence[float], h: float, k1: float, k3: float) -> None:
        self.x = pi_update(self.x_used, self.gx, z, h, k1, k3)


def run_fixed(W, edges, n: int, x0, rounds: int, h: float, k1: float, k3: float, eps: float = 1.0,
              leak: float = 0.0):
    """Reference network loop on a *fixed* Gramian (tests, docs): all N drones in lockstep, each using only
    its neighbours' previous-round values, with the Agent's consensus (EdgeFlowConsensus). W: per-edge blocks
    (M, 3, 3) in `edges` order; x0 (N, 3). Returns (states, consensus) lists, one entry per drone."""
    return run_network(W, edges, n, [PowerIterationState(x0[i]) for i in range(n)], lambda s: s.x, rounds,
                       h, k1, k3, eps, leak)


def run_network(W, edges, n: int, states, vector, rounds: int, h: float, k1: float, k3: float,
                eps: float = 1.0, leak: float = 0.0):
    """The lockstep network loop of run_fixed for any per-drone iteration state with inputs / update
    (this module's, or orthogonal_iteration's): `vector(state)` is what a drone sends its neighbours."""
    from .consensus import EdgeFlowConsensus, metropolis_weights
    nbrs = [[] for _ in range(n)]
    for k, (i, j) in enumerate(edges):
        i, j = int(i), int(j)
        nbrs[i].append((j, sym6(W[k])))
        nbrs[j].append((i, sym6(W[k])))
    for i in range(n):
        nbrs[i].sort(key=lambda t: t[0])
    ids = [[j for j, _ in nbrs[i]] for i in range(n)]
    blk = [[b for _, b in nbrs[i]] for i in range(n)]
    deg = [len(ids[i]) for i in range(n)]
    wts = [metropolis_weights(deg[i], [deg[j] for j in ids[i]], eps) for i in range(n)]
    cons = [EdgeFlowConsensus(i, ids[i], wts[i], states[i].initial_inputs()) for i in range(n)]
    for _ in range(rounds):
        xs = [vector(s) for s in states]
        pays = [c.payload() for c in cons]
        for i in range(n):
            r = states[i].inputs([xs[j] for j in ids[i]], blk[i])
            z = cons[i].round(r, {j: pays[j] for j in ids[i]}, leak)
            states[i].update(z, h, k1, k3)
    return states, cons
