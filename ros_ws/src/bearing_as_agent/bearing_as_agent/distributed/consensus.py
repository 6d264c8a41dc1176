"""Dynamic average consensus, one drone's update (method.md, "Distributed pieces").

Each drone i has a time-varying input r_i (a vector of K numbers) and keeps an estimate z_i of the network
average avg(r) = (1/N) sum_i r_i. We use the first-order dynamic average consensus with input feed-through
(Zhu & Martinez 2010; Kia et al., IEEE CSM 2019, "Tutorial on dynamic average consensus", first-order
algorithm), with a leakage term that makes it forget lost messages:

    y_i    = z_i + (r_i(k) - r_i(k-1)) + sum_{j in N_i} w_ij (z_j - z_i)
    z_i(k) = y_i - alpha (y_i - r_i(k)),                  z_i(0) = r_i(0).

Why this law:
- With symmetric weights and every message delivered, sum_i z_i = sum_i r_i holds exactly at every round
  (the feed-through carries the change of the input, the mixing term cancels pairwise, and the leakage is
  applied to y whose sum already equals sum r). So the *average* of the estimates has no lag at all; only the
  disagreement z_i - avg(r) has one, of about |change of r_i per round| / (w mu2(L)).
- A lost message (the receiver holds the sender's last value) breaks sum z = sum r. Without leakage that error
  would stay forever and accumulate as a random walk; with alpha > 0 it decays like (1 - alpha)^rounds. The
  price is a bias of the disagreement: for constant inputs z = alpha (I - (1-alpha)(I - L_w))^-1 r, i.e. about
  alpha / (w mu2) times the spread of the inputs (w mu2 ~ 0.07 on the 7-line with Metropolis weights, so
  alpha = 1e-3 costs ~1.5% of the spread; the mean stays exact). docs/readme/distributed.md measures both.
- Weights: Metropolis w_ij = eps / (1 + max(deg_i, deg_j)), symmetric and local (a drone needs its
  neighbours' degrees, fixed by the graph). For eps <= 1 the matrix I - L_w is doubly stochastic with a
  diagonal >= 1/(1 + deg_i) > 0, hence its spectrum lies in (-1, 1]: the mixing is a contraction on the
  disagreement for any graph. eps > 1 may diverge and is refused (DistParams.validate).

Plain float lists, no numpy: these are vectors of 2..7 numbers updated thousands of times per second, where
numpy's per-call overhead dominates (bench_distributed.py measures it).
"""
from __future__ import annotations

from typing import Sequence


def metropolis_weights(deg_i: int, neighbor_degrees: Sequence[int], eps: float = 1.0) -> list[float]:
    """Edge weights w_ij = eps / (1 + max(deg_i, deg_j)) for drone i's neighbours (same order as given)."""
    return [eps / (1.0 + max(deg_i, d)) for d in neighbor_degrees]


def consensus_round(z_i: Sequence[float], r_new: Sequence[float], r_old: Sequence[float],
                    z_neighbors: Sequence[Sequence[float]], weights: Sequence[float],
                    leak: float) -> list[float]:
    """One round of the leaky first-order dynamic average consensus (module docstring) for drone i.

    z_i: its current estimates (K); r_new, r_old: its input now and at the previous round (K);
    z_neighbors: the neighbours' estimates of the previous round, in sorted-id order (each K), and
    weights their Metropolis weights. The sum over neighbours runs in the given (sorted-id) order so that
    every backend produces the same floating-point result."""
    out = []
    keep = 1.0 - leak
    for c in range(len(z_i)):
        zc = z_i[c]
        mix = 0.0
        for w, zj in zip(weights, z_neighbors):
            mix += w * (zj[c] - zc)
        y = zc + (r_new[c] - r_old[c]) + mix
        out.append(keep * y + leak * r_new[c])
    return out
