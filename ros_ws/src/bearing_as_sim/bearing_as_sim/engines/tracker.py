"""Fast eigen tracking for the batched centralized simulator: the smallest eigenpairs of each AS run's
Gramian, carried from step to step instead of solved from scratch (docs/method.md,
"Active-sensing gradient (13)-(19)" and "Pitfalls": lambda4 off the translations, tied clusters).

Why: G is 3N x 3N per run and changes by O(dt) per step; an exact eigh per step per AS run is the cost that
matters. Every eigen-solve works on Gd = Q^T G Q (3N-3 square, assembled straight from the edge blocks,
gramian.assemble_deflated), so the translations never enter. Per AS run the tracker keeps a block X of b
orthonormal Ritz vectors of Gd (default b = 5) and, each step, does one shifted inverse iteration
Y = (Gd - sigma I)^-1 X, sigma = 0.99 * (last step's lambda4), with the *current* Gd (an LU solve), then a
Rayleigh-Ritz step of the current Gd on span(Y) (Cholesky-orthonormalized, one b x b eigenproblem). With
numba installed this step runs compiled (kernels/tracker.py: the same algorithm run by run, about 1.9x
faster than numpy's batched LAPACK calls, whose cost at these sizes is per-matrix overhead);
`compiled=False` or BEARING_AS_NUMBA=0 keeps numpy. (A cheaper variant with a stale pseudo-inverse as
preconditioner was 1e4 times less accurate: the low eigenvectors of G turn by ~1e-2 rad per step, since
dt |L_beta| is not small against the gaps of G.)
Exact eigh is done every `refresh` steps (100), for any run whose tied cluster would not fit the block
(size >= b - 1), and for runs whose block did not end at a 1 % gap at the last exact solve.
Stated tolerance (tests/unit/test_engines_centralized.py): per step lambda4, lambda5 within 1e-5 relative and
the tie-cluster projector within 1e-3 of eigh; the compiled step gives the numpy step's Ritz values to 1e-10
(tests/unit/test_engines_kernels.py).
"""
from __future__ import annotations

import numpy as np

from bearing_as_agent.core import gramian as GR
from bearing_as_agent.core.params import ParamError

from bearing_as_sim.engines.kernels import gramian as GK
from bearing_as_sim.engines.kernels import tracker as TK

DEFAULT_BLOCK = 5
DEFAULT_REFRESH = 100   # steps between exact solves of every AS run
DEFAULT_SHIFT = 0.99
DEFAULT_ITERS = 1
DEFAULT_BLOCK_GAP = 0.01   # relative gap required after the block's last eigenvalue


class EigenTracker:
    """Smallest `block` eigenpairs of Gd = Q^T G Q (G with the translations deflated,
    gramian.assemble_deflated) for a batch of AS runs, tracked in time by one shifted inverse iteration +
    Rayleigh-Ritz per step (warm start: last step's Ritz vectors). Vectors are in the 3N-3 coordinates of
    Gd; lift them with gramian.translation_complement(n)."""

    def __init__(self, n: int, block: int = DEFAULT_BLOCK, refresh: int = DEFAULT_REFRESH, exact: bool = False,
                 shift: float = DEFAULT_SHIFT, iters: int = DEFAULT_ITERS, compiled: bool | None = None):
        if block < 3:
            raise ParamError(f"eigen block must be at least 3, got {block}")
        self.n, self.b, self.refresh, self.exact = n, min(block, 3 * n - 3), max(1, refresh), exact
        self.shift, self.iters = shift, max(1, iters)
        self.block_gap = DEFAULT_BLOCK_GAP
        # compiled: the same step in numba (kernels/tracker.py), ~1.9x faster; None = whenever numba is installed
        self.compiled = TK.available() if compiled is None else bool(compiled) and TK.available()
        # the tie mask and its count: one compiled loop with the tracker step (kernels/gramian.py, the same mask)
        self.tie = GK.tie_cluster if self.compiled else GK.tie_cluster_numpy
        self.sticky = None   # (R,) runs that must be solved exactly at the next step
        self.theta4 = None   # (R,) lambda4 of the last step (exact or Ritz)
        self.X = None        # (R, 3N-3, b) Ritz vectors of Gd, orthonormal
        self.exact_count = 0
        self.fallbacks = 0

    def eigenpairs(self, G: np.ndarray, step: int, tie_tol: float):
        """What the simulator uses at one step: `update`, then an exact solve for the runs `needs_exact`
        names. G: Gd (R, 3N-3, 3N-3). Returns (w (R, K), V (R, 3N-3, K), tie mask (R, K), its count (R,))
        ascending, the tied cluster of lambda4 complete in every run."""
        w, V = self.update(G, step)
        mask, size = self.tie(w, tie_tol)
        redo = self.needs_exact(w, tie_tol, mask, size)
        if redo.any():
            # the cluster may extend past the block: exact eigh for these runs; the other rows are
            # padded with +inf eigenvalues (never tied) and zero vectors
            w_r, V_r = self._exact(G[redo], np.nonzero(redo)[0])
            K = w_r.shape[-1]
            w_full = np.full((G.shape[0], K), np.inf)
            V_full = np.zeros((G.shape[0], G.shape[-1], K))
            w_full[:, : w.shape[-1]], V_full[..., : V.shape[-1]] = w, V
            w_full[redo], V_full[redo] = w_r, V_r
            w, V = w_full, V_full
            mask, size = self.tie(w, tie_tol)
        return w, V, mask, size

    def _exact(self, G, idx=None):
        w, V = np.linalg.eigh(G)
        # a block is only trackable if it ends at a gap: otherwise the eigenvector just outside it is as
        # close to lambda4 as those inside, and the next steps would miss it (e.g. the six-fold tie of
        # G(0) on a cycle). Such runs stay on the exact solve until the gap opens.
        b = self.b
        sticky = (w[:, b] - w[:, b - 1]) <= self.block_gap * np.abs(w[:, b - 1]) if w.shape[-1] > b \
            else np.ones(w.shape[0], bool)
        if idx is None:
            self.X = V[..., :b].copy()
            self.sticky = sticky
            self.theta4 = w[:, 0].copy()
        else:
            self.X[idx] = V[..., :b]
            self.sticky[idx] = sticky
            self.theta4[idx] = w[:, 0]
        self.exact_count += G.shape[0]
        return w, V

    def update(self, G: np.ndarray, step: int, force_exact: bool = False):
        """G: Gd (R, 3N-3, 3N-3). Returns (w (R, K), V (R, 3N-3, K)) ascending; K = 3N-3 after an exact
        solve, else b."""
        if self.exact or force_exact or self.X is None or step % self.refresh == 0:
            return self._exact(G)
        for _ in range(self.iters):
            w, X = self._iterate(G, self.X)
            if w is None:  # pragma: no cover - Y lost rank: start over exactly
                self.fallbacks += 1
                return self._exact(G)
            self.X = X
        return w, self.X

    def _iterate(self, G, X):
        # Shift just below lambda4: sigma = shift * (lambda4 of the last step's Ritz values); lambda4 moves
        # by O(dt) per step, so this is as good as the current Rayleigh quotient and saves a product.
        # (Gd - sigma I) Y = X amplifies the eigenvectors nearest lambda4 by (lambda_j - sigma)/(lambda4 - sigma).
        sigma = self.shift * self.theta4
        if self.compiled:
            w, V, ok = TK.iterate(G, X, sigma)
            if not ok.all():  # pragma: no cover - Y lost rank
                return None, None
            self.theta4 = w[:, 0].copy()
            return w, V
        A = G.copy()
        A.reshape(A.shape[0], -1)[:, :: G.shape[-1] + 1] -= sigma[:, None]
        try:
            Y = np.linalg.solve(A, X)
            # orthonormal basis of span(Y) by Cholesky QR: Q = Y L^-T with Y^T Y = L L^T
            Lt = np.swapaxes(np.linalg.inv(np.linalg.cholesky(np.matmul(np.swapaxes(Y, -1, -2), Y))), -1, -2)
        except np.linalg.LinAlgError:  # pragma: no cover
            return None, None
        Qb = np.matmul(Y, Lt)
        C = np.matmul(np.swapaxes(Qb, -1, -2), np.matmul(G, Qb))           # Rayleigh-Ritz matrix
        w, Z = np.linalg.eigh((C + np.swapaxes(C, -1, -2)) * 0.5)
        self.theta4 = w[:, 0].copy()
        return w, np.matmul(Qb, Z)

    def needs_exact(self, w: np.ndarray, tie_tol: float, mask: np.ndarray | None = None,
                    size: np.ndarray | None = None) -> np.ndarray:
        """Runs to solve exactly at this step: the tied cluster does not fit the block with a margin
        (size >= b - 1), or the block did not end at a gap at the last exact solve."""
        if w.shape[-1] > self.b:
            return np.zeros(w.shape[0], bool)
        mask = GR.tie_mask(w, tie_tol) if mask is None else mask
        size = mask.sum(axis=-1) if size is None else size
        return (size >= self.b - 1) | self.sticky
