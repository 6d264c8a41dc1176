"""Dynamic average consensus, one drone's update (docs/method.md, "Distributed pieces").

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
  alpha = 1e-3 costs ~1.5% of the spread; the mean stays exact). docs/results.md ("The distributed controller") measures both.
- Weights: Metropolis w_ij = eps / (1 + max(deg_i, deg_j)), symmetric and local (a drone needs its
  neighbours' degrees, fixed by the graph). For eps <= 1 the matrix I - L_w is doubly stochastic with a
  diagonal >= 1/(1 + deg_i) > 0, hence its spectrum lies in (-1, 1]: the mixing is a contraction on the
  disagreement for any graph. eps > 1 may diverge and is refused (where a DistParams is made).

The Agent runs this law through EdgeFlowConsensus (below), which computes the same mixing as edge flows
with cumulative totals so that lost or late messages cannot break sum z = sum r; `consensus_round` is the
textbook form, kept as the reference the tests compare against.

Plain float lists, no numpy: these are vectors of 2..7 numbers updated thousands of times per second, where
numpy's per-call overhead dominates (`python -m bearing_as_sim.bench distributed` measures it).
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


class EdgeFlowConsensus:
    """The same consensus law with loss-proof conservation (the default of the Agent): edge flows with
    cumulative sums, after the "running sums" idea of Hadjicostis, Vaidya & Dominguez-Garcia (IEEE TAC 2016).

    The mixing term sum_j w_ij (z_j - z_i) is a set of flows along edges that cancel pairwise. With the plain
    law both ends compute their half from what they heard, so a lost or late message makes the two halves
    differ and sum z = sum r drifts for good. Here each edge (i, j), i < j, is *owned* by its lower-id end i:
    i alone computes the flow f = w_ij (z_j - z_i) (with the last z_j it heard), applies it, and adds it to a
    cumulative total F_ij that it broadcasts. The higher end j applies -(F_ij received - F_ij already
    applied). A message that is lost only postpones j's share until the next one arrives (the totals are
    cumulative), so sum_i z_i + (flows in flight) = sum_i r_i holds exactly under any loss or delay, and no
    leakage is needed (leak = 0: no bias either). The price: j applies its half one round later, so a
    disagreement contracts like the roots of s^2 - (1 - w) s + w (|s| = sqrt(w) ~ 0.58 per round for
    w = 1/3) instead of (1 - 2w); measured tracking errors in tests/unit/test_distributed_consensus.py.

    Payload (the part of a message's `consensus` list this drone writes): its estimates z (K), then for each
    higher-id neighbour j in sorted order the block [j, F_ij (K)].
    """

    __slots__ = ("i", "K", "up", "down", "w_up", "z", "r", "F", "applied")

    def __init__(self, i: int, neighbors: Sequence[int], weights: Sequence[float], r0: Sequence[float]):
        self.i = int(i)
        self.K = len(r0)
        pairs = sorted(zip((int(j) for j in neighbors), weights))
        self.up = [j for j, _ in pairs if j > self.i]          # edges this drone owns
        self.w_up = [w for j, w in pairs if j > self.i]
        self.down = [j for j, _ in pairs if j < self.i]        # edges owned by the neighbour
        self.z = [float(v) for v in r0]
        self.r = list(self.z)
        self.F = {j: [0.0] * self.K for j in self.up}
        self.applied = {j: [0.0] * self.K for j in self.down}

    @staticmethod
    def payload_size(K: int, n_up: int) -> int:
        return K + n_up * (K + 1)

    def payload(self) -> list:
        out = list(self.z)
        for j in self.up:
            out.append(float(j))
            out.extend(self.F[j])
        return out

    def flow_from(self, payload: Sequence[float], sender: int):
        """The cumulative flow F_{sender, i} that a lower-id neighbour's payload carries for this drone."""
        K = self.K
        k = K
        while k + K < len(payload) + 0:
            if int(payload[k]) == self.i:
                return payload[k + 1:k + 1 + K]
            k += K + 1
        raise ValueError(f"drone {sender}'s message carries no flow for drone {self.i}")

    def round(self, r_new: Sequence[float], payloads: dict, leak: float = 0.0, ages: dict | None = None) -> list:
        """One round with this drone's new input and the latest payload of each neighbour ({j: payload}).
        `ages` ({j: rounds}) says how much older than the previous round each payload is (0 in lockstep);
        the owner then scales its flow by 1/(1 + age). Why: with late messages the two halves of a flow act
        at different times, and the delayed loop diverges for w = 1/3 as soon as messages are one round late
        (measured: errors 1e31 on the 7-line); 1/(1 + delay) keeps it stable (measured up to 10 rounds late,
        test_distributed_consensus.py). The owner may choose any flow: the other end applies exactly it."""
        K = self.K
        z = self.z
        y = [z[c] + (r_new[c] - self.r[c]) for c in range(K)]
        for j, w in zip(self.up, self.w_up):
            zj = payloads[j]
            if ages:
                w = w / (1.0 + ages.get(j, 0))
            F = self.F[j]
            for c in range(K):
                f = w * (zj[c] - z[c])
                F[c] += f
                y[c] += f
        for j in self.down:
            Fj = self.flow_from(payloads[j], j)
            A = self.applied[j]
            for c in range(K):
                y[c] -= Fj[c] - A[c]
                A[c] = Fj[c]
        if leak:
            y = [(1.0 - leak) * y[c] + leak * r_new[c] for c in range(K)]
        self.z = y
        self.r = list(r_new)
        return y
