"""Distributed orthogonal iteration for the K lowest non-trivial eigenpairs of the Gramian G, one drone's share
(docs/method.md, "Distributed pieces"): power_iteration.py on K vectors, orthogonalised by Gram-Schmidt with
inner products from the same dynamic average consensus, in the same message rounds, then Rayleigh-Ritz.

Drone i holds X_i = [x_i^1 .. x_i^K] (its blocks of K global iterates x^b in R^3N) and, once per round, column by
column (b = 1..K; C_hat_ab = Q_hat_ab - m_hat^a . m_hat^b, the centred inner products estimated by consensus):

    y_i^b = x_i^b - h_b (G x^b)_i - k1_b m_hat^b - g sum_(a<b) (C_hat_ab / C_hat_aa) x_i^a
    x_i^b <- y_i^b  C_hat_bb^(-k3)

- Column 1 is power_iteration.py (nothing subtracted) with the step and deflation below, which leave it float
  for float the power iteration while h rho_1 <= RATE_MAX and 2 h rho_1 <= k1 (early in a run, where G is
  small); it does not depend on K (tests/unit/test_distributed_orthogonal_iteration.py). No column depends on
  the ones above it, so a higher column still in its transient cannot disturb a lower one.
- Gram-Schmidt as a gain g = GS_GAIN < 1, not a full projection: each drone projects with its own lagging
  estimates, and a full projection with a lagging estimate is a delayed dead-beat loop (measured unstable, as is
  the hard renormalisation k3 = 1/2 of power_iteration.py). A component of x^b along x^a grows relative to x^b by
  (1 - h_b lambda_a) / (1 - h_b lambda_b) per round and loses the fraction g; hence
- h_b = min(h, RATE_MAX / rho_b), rho_b = B_hat_bb / C_hat_bb the column's Rayleigh quotient: the
  growth stays <= 1 / (1 - RATE_MAX) per round whatever the spectrum (on the complete graph h lambda6 ~ 0.25), and
  the geometric normalisation's equilibrium C_bb = (1 - h_b rho_b)^(1/k3) stays >= 0.12 instead of collapsing to
  ~1e-3, where the consensus error of the centred moments swamps it (measured). The price: the higher columns
  converge at h_b / h of the rate.
- k1_b = max(k1, 2 h_b rho_b) (<= K1_MAX): the translations, which k1 deflates (eigenvalue 1 - k1 of the
  iteration), must shrink faster than column b's mode (1 - h_b lambda_b); K1_MAX while rho_b is unknown (column
  1: k1). Column 1 needs both as much as the others: the a-priori h tracks w_bar lap_bound, not lambda4, and
  once the Gramian is well conditioned h lambda4 passes the fixed k1 = 0.1 (rbr: 0.13 at T, complete: 0.2 --
  the smooth law's lambda4 grows to 23 and 70 against w_bar lap_bound = 175 and 300). Then the translation
  mode of the iteration outgrows v4 by (1 - k1) / (1 - h lambda4) per round, the centred moments become the
  difference of two large consensus estimates, and the iterate is lost: measured on rbr with the lag vehicle,
  from t = 29 s every Ritz pair dropped out and c_i flipped at every step (results.md, "The smooth law: the
  distributed gap").
- |C_hat_ab| is clipped to sqrt(C_hat_aa C_hat_bb) (true of the exact moments), which bounds what a projection
  with a bad estimate can inject.
Each column converges to the dominant eigenvector of I - h_b G on the complement of the translations and of the
columns below it, i.e. to v_(b+3) (b = 1: v4), at about h_b (lambda_(b+4) - lambda_(b+3)) per round.

Eigenpairs by Rayleigh-Ritz on the span, from two K x K consensus estimates (ritz):

    B_hat_ab ~ avg(x_i^a . (G x^b)_i) = x^a^T G x^b / N,     B_hat z = theta C_hat z,  z^T C_hat z = 1,

theta_1 <= .. <= theta_K estimate lambda4 .. lambda(K+3), and v_k,i = (X_i - m_hat) z_k / sqrt(N) the drone's
blocks of the unit Ritz vectors (v_k,i - v_k,j = (X_i - X_j) z_k / sqrt(N), one normalisation, this drone's, for
both ends). Rayleigh-Ritz makes the result independent of the basis the columns settled in: a tie inside the
block (lambda_(k+3) = lambda_(k+4), k < K) leaves the span determined, and a symmetric function of the
eigenvalues in it (the smooth surrogate) is too; a tie across the block's edge is what it cannot resolve, which
the surrogate's small weight on the K-th mode covers. x^T G x is translation invariant (1^T G = 0), so the
translation left in X changes B_hat not at all and C_hat only through the centring.

Consensus channel layout of this module (first in the message's `consensus` list; n_channels(K) numbers):
    [0 : 3K]             avg(x^a), a = 1..K (3 each)
    [3K : 3K + P]        avg(x_i^a . x_i^b), a <= b in pairs(K) order (P = K (K + 1) / 2)
    [3K + P : 3K + 2P]   avg(x_i^a . (G x^b)_i), a <= b
For K = 1 it is power_iteration.py's [avg x (3), avg|x|^2, avg x^T G x]. The message's `x` field carries X_i
flattened column by column: [x_i^1 (3), .., x_i^K (3)]. Plain float math on 3-vectors (consensus.py says why);
numpy only for the Rayleigh-Ritz problem (once per control step in the Agent).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .power_iteration import g_times_x

# Gains of the higher columns (module docstring). Measured on the runs' spectra (line, cycle, rbr, complete):
# GS_GAIN 0.5 and 1 diverge, 0.25 converges; RATE_MAX 0.05 and 0.1 both converge, 0.1 faster.
GS_GAIN = 0.25
RATE_MAX = 0.1
K1_MAX = 0.5           # k1 -> 1 feeds the consensus disagreement of avg(x) back whole
DEFLATION_MARGIN = 2.0


def pairs(K: int) -> list[tuple[int, int]]:
    """The index pairs (a, b), a <= b, of the K x K symmetric estimates, in channel order."""
    return [(a, b) for a in range(K) for b in range(a, K)]


def n_channels(K: int) -> int:
    """Consensus channels of K vectors: K means (3 each), then the two symmetric K x K estimates."""
    return 3 * K + K * (K + 1)


def _dot(u, v) -> float:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def block_inputs(X: Sequence[Sequence[float]], GX: Sequence[Sequence[float]]) -> list[float]:
    """This drone's inputs to the channels: [x^a (3 each), x^a . x^b, x^a . (G x^b)] (module docstring)."""
    K = len(X)
    out = [v for x in X for v in x]
    P = pairs(K)
    out.extend(_dot(X[a], X[b]) for a, b in P)
    out.extend(_dot(X[a], GX[b]) for a, b in P)
    return out


def _symmetric(z: Sequence[float], K: int, off: int) -> np.ndarray:
    M = np.empty((K, K))
    for n, (a, b) in enumerate(pairs(K)):
        M[a, b] = M[b, a] = z[off + n]
    return M


def centred_gram(z: Sequence[float], K: int) -> np.ndarray:
    """C_hat (K, K): avg(x^a . x^b) - avg x^a . avg x^b from this drone's estimates."""
    Q = _symmetric(z, K, 3 * K)
    m = np.asarray(z[:3 * K], dtype=float).reshape(K, 3)
    return Q - m @ m.T


def rayleigh_matrix(z: Sequence[float], K: int) -> np.ndarray:
    """B_hat (K, K): avg(x^a . (G x^b)) from this drone's estimates (symmetric: only a <= b is carried)."""
    return _symmetric(z, K, 3 * K + K * (K + 1) // 2)


def block_update(X, GX, z: Sequence[float], h: float, k1: float, k3: float, g: float) -> list[list[float]]:
    """Column by column (module docstring): x^b <- (x^b - h_b (G x^b) - k1_b m_hat^b - g sum_(a<b) (C_ab / C_aa)
    x^a) (C_bb)^(-k3); column 0 is power_iteration.pi_update float for float."""
    K = len(X)
    out = []
    P = K * (K + 1) // 2
    for b in range(K):
        mb = z[3 * b:3 * b + 3]
        cbb = _centred(z, K, b, b)
        hb, k1b = h, k1
        rq = z[3 * K + P + _pair_index(K, b, b)] / cbb if cbb > 0.0 else math.nan
        if rq > 0.0:
            hb = min(h, RATE_MAX / rq)
            k1b = min(max(k1, DEFLATION_MARGIN * hb * rq), K1_MAX)
        elif b > 0:
            k1b = K1_MAX
        y = [X[b][c] - hb * GX[b][c] - k1b * mb[c] for c in range(3)]
        for a in range(b):
            caa = _centred(z, K, a, a)
            if caa > 0.0 and cbb > 0.0:
                # |C_ab| <= sqrt(C_aa C_bb) holds for the true moments; clipping an estimate that breaks it
                # bounds what the projection can inject into column b by g |x^b|
                lim = math.sqrt(caa * cbb)
                f = g * min(max(_centred(z, K, a, b), -lim), lim) / caa
                y = [y[c] - f * X[a][c] for c in range(3)]
        s = math.exp(-k3 * math.log(cbb)) if cbb > 0.0 else 1.0
        out.append([s * y[c] for c in range(3)])
    return out


def _pair_index(K: int, a: int, b: int) -> int:
    """Position of (a, b), a <= b, in pairs(K)."""
    return a * K - a * (a - 1) // 2 + (b - a)


def _centred(z, K: int, a: int, b: int) -> float:
    """C_hat_ab = Q_hat_ab - m_hat^a . m_hat^b (for a = b = 0 the float of power_iteration.centred_moment)."""
    if a > b:
        a, b = b, a
    ma, mb = z[3 * a:3 * a + 3], z[3 * b:3 * b + 3]
    return z[3 * K + _pair_index(K, a, b)] - (ma[0] * mb[0] + ma[1] * mb[1] + ma[2] * mb[2])


def ritz(z: Sequence[float], K: int, lam_max: float = math.inf) -> tuple[np.ndarray, np.ndarray] | None:
    """(theta (k,) ascending, Z (K, k)) with B_hat Z = C_hat Z diag(theta), Z^T C_hat Z = I over the leading
    k <= K columns: the largest k whose C_hat block is positive definite and whose Ritz values lie in
    (0, lam_max] (lam_max >= lambda_max(G), the a-priori bound of power_iteration.py: a Ritz value above it is a
    consensus transient, not an eigenvalue; a column still in its transient drops out with the ones above it;
    rows of Z past k are 0). None when not even column 0 qualifies."""
    C, B = centred_gram(z, K), rayleigh_matrix(z, K)
    if not (np.all(np.isfinite(C)) and np.all(np.isfinite(B))):
        return None
    for k in range(K, 0, -1):
        # C = L L^T, z = L^-T u: L^-1 B L^-T u = theta u (numpy: scipy's generalized eigh costs ~10x on 3x3)
        try:
            Li = np.linalg.inv(np.linalg.cholesky(C[:k, :k]))
        except np.linalg.LinAlgError:
            continue
        theta, U = np.linalg.eigh(Li @ B[:k, :k] @ Li.T)
        if theta[0] > 0.0 and theta[-1] <= lam_max:
            Z = np.zeros((K, k))
            Z[:k] = Li.T @ U
            return theta, Z
    return None


class OrthogonalIterationState:
    """One drone's orthogonal-iteration state: X_i and (G X)_i of the current iterate (K vectors).

    A communication round is power_iteration.PowerIterationState's: (1) `inputs(X_j received, W)`: (G x^a)_i
    and this drone's inputs (block_inputs); (2) the consensus round (run by the owner with its other
    channels); (3) `update(z)`. `X_used` is the iterate the estimates refer to; `flat()` is the message's x."""

    __slots__ = ("K", "X", "X_used", "GX")

    def __init__(self, x0: Sequence[float], K: int):
        x0 = [float(v) for v in x0]
        if len(x0) != 3 * K:
            raise ValueError(f"{K} vectors need {3 * K} initial numbers, got {len(x0)}")
        self.K = int(K)
        self.X = [x0[3 * a:3 * a + 3] for a in range(K)]
        self.X_used = self.X
        self.GX = [[0.0, 0.0, 0.0] for _ in range(K)]

    def flat(self) -> list[float]:
        return [v for x in self.X for v in x]

    def initial_inputs(self) -> list[float]:
        """Inputs before (G X)_i is known: the Rayleigh inputs are 0 (z(0) = r(0) keeps sum z = sum r)."""
        return block_inputs(self.X, [[0.0, 0.0, 0.0]] * self.K)

    def inputs(self, x_neighbors: Sequence[Sequence[float]], W_blocks) -> list[float]:
        """x_neighbors: each neighbour's flat X_j (3K), sorted-id order; W_blocks: W_ij as sym6."""
        K = self.K
        self.GX = [g_times_x(self.X[a], [xj[3 * a:3 * a + 3] for xj in x_neighbors], W_blocks) for a in range(K)]
        self.X_used = self.X
        return block_inputs(self.X, self.GX)

    def update(self, z: Sequence[float], h: float, k1: float, k3: float, g: float | None = None) -> None:
        self.X = block_update(self.X_used, self.GX, z, h, k1, k3, GS_GAIN if g is None else g)

    def eigvec_differences(self, x_neighbors: Sequence[Sequence[float]], Z: np.ndarray, n: int) -> np.ndarray:
        """v_k,i - v_k,j = (X_i - X_j) z_k / sqrt(N) for each neighbour: (neighbours, 3, K) (X of X_used)."""
        Xi = np.array(self.X_used).T                                          # (3, K)
        Xj = np.array([np.reshape(xj, (self.K, 3)).T for xj in x_neighbors])  # (nbrs, 3, K)
        return ((Xi - Xj) @ Z) / math.sqrt(n)

    def eigvecs(self, z: Sequence[float], Z: np.ndarray, n: int) -> np.ndarray:
        """This drone's blocks of the K unit Ritz vectors, (3, K): (X_i - m_hat) Z / sqrt(N)."""
        m = np.asarray(z[:3 * self.K], dtype=float).reshape(self.K, 3).T
        return ((np.array(self.X_used).T - m) @ Z) / math.sqrt(n)


def run_fixed(W, edges, n: int, X0, K: int, rounds: int, h: float, k1: float, k3: float, eps: float = 1.0):
    """Reference network loop on a fixed Gramian (tests, docs), as power_iteration.run_fixed: all N drones in
    lockstep with EdgeFlowConsensus. X0 (N, 3K). Returns (states, consensus) lists, one entry per drone."""
    from .power_iteration import run_network
    return run_network(W, edges, n, [OrthogonalIterationState(X0[i], K) for i in range(n)], lambda s: s.flat(),
                       rounds, h, k1, k3, eps)
