"""Drone i's candidate links under the sensing model (core/sensing.py; docs/ros.md, "Sensing constraints in the distributed system").

Every graph link carries messages; drone i senses neighbour j at step t only if w_ij(t) > 0, and then the
simulator (or the camera) delivers the bearing with its weight. The edge's block is
1/2 (w_ij Pi_ij + w_ji Pi_ji) (core.sensing.weighted_blocks): half of it is the neighbour's measurement, so
each drone shares its measurements of step t (ids, weights, bearings) in its messages of step t, and both
ends of a link use the SAME PAIR (w_ij(s), w_ji(s)): s is the measurement step of the neighbour's latest
message, and the drone keeps its own measurements of the last HISTORY steps to match it. With one round
per step that pair is one step old (the neighbour's step-t values arrive with its message of step t, after
drone i integrated step t); with R >= 2 rounds in lockstep the partner's round-1 message of step t is
there before the integration (s = t); in realtime, whatever the latest message is.

Per edge (LinkBlock.weight, LinkBlock.bearing):
- weight W = 1/2 (w_ij(s) + w_ji(s)); before the neighbour's first measurement (its handshake), or if the
  drone no longer holds its own step-s values, W = w_ij(t) (the own half counted for both: both ends are 1 with
  the paper's sensor, so the blocks then equal Pi_ij bit for bit);
- the projector's bearing: the drone's own beta_ij(t) if it senses j now, else its own beta_ij(s), else the
  neighbour's -beta_ji(s) (W > 0 implies one of them exists; without noise all are the edge's bearing, and
  with the simulator's noise beta_ji = -beta_ij). W = 0: no block, bearing unused.
The gradient (core.sensing.gradient_i) takes the edges with a bearing now: the own beta_ij(t), else the
neighbour's latest -beta_ji; it recomputes the model's weights at the estimated distances itself.
"""
from __future__ import annotations

from typing import Sequence

HISTORY = 64          # own measurement steps kept to pair with a neighbour's (delay + rounds, realtime jitter)
ZERO3 = (0.0, 0.0, 0.0)


class SensingLinks:
    """Own measurements of drone `own_id` per step and the pairing rule (module docstring)."""

    def __init__(self, own_id: int, neighbors: Sequence[int]):
        self.own_id = int(own_id)
        self.nbrs = tuple(neighbors)
        self.index = {j: a for a, j in enumerate(self.nbrs)}
        self.history: dict[int, tuple] = {}
        self.step = -1
        self.w_now = [0.0] * len(self.nbrs)
        self.b_now = [None] * len(self.nbrs)
        self.fallbacks = 0     # blocks whose neighbour half was not available (handshake, history too short)

    def measure(self, step: int, ids, bearings, weights) -> None:
        """The measurements delivered at `step`: ids (sorted subset of the neighbours), bearings (K, 3) and
        weights (K,) as lists."""
        w = [0.0] * len(self.nbrs)
        b = [None] * len(self.nbrs)
        for j, bj, wj in zip(ids, bearings, weights):
            a = self.index[int(j)]
            w[a], b[a] = float(wj), (float(bj[0]), float(bj[1]), float(bj[2]))
        self.step, self.w_now, self.b_now = int(step), w, b
        self.history[self.step] = (w, b)
        self.history.pop(self.step - HISTORY, None)

    def shared(self) -> tuple:
        """(seen_ids, seen_weights, seen_bearings flat) of the current step, for the outgoing messages."""
        ids, ws, bs = [], [], []
        for j, w, b in zip(self.nbrs, self.w_now, self.b_now):
            if b is not None:
                ids.append(j)
                ws.append(w)
                bs.extend(b)
        return tuple(ids), tuple(ws), tuple(bs)

    def partner(self, msg) -> tuple:
        """(w_ji, beta_ji or None) from neighbour j's message: its measurement of this drone (0, None if it
        does not see it)."""
        for q, sid in enumerate(msg.seen_ids):
            if int(sid) == self.own_id:
                b = msg.seen_bearings
                return float(msg.seen_weights[q]), (float(b[3 * q]), float(b[3 * q + 1]), float(b[3 * q + 2]))
        return 0.0, None

    def gradient_bearing(self, a: int, msg):
        """The bearing beta_ij of link a for the gradient now: own, else the neighbour's latest reversed, or
        None (not sensed from either end)."""
        if self.b_now[a] is not None:
            return self.b_now[a]
        if msg.round >= 1:
            w, b = self.partner(msg)
            if w > 0.0:
                return (-b[0], -b[1], -b[2])
        return None

    def blocks(self, msgs) -> tuple:
        """(W list, bearing list) of the edge blocks W Pi(bearing) for the neighbours in sorted order, from
        their latest messages `msgs` (same order)."""
        Ws, bs = [], []
        for a, m in enumerate(msgs):
            own = self.history.get(int(m.step)) if m.round >= 1 else None
            if own is None:
                self.fallbacks += 1
                W = self.w_now[a]
                w_s = b_s = b_p = None
            else:
                w_p, b_p = self.partner(m)
                w_s, b_s = own[0][a], own[1][a]
                W = 0.5 * (w_s + w_p)
            if W > 0.0:
                b = self.b_now[a]
                if b is None:
                    b = b_s if b_s is not None else (-b_p[0], -b_p[1], -b_p[2])
            else:
                W, b = 0.0, ZERO3
            Ws.append(W)
            bs.append(b)
        return Ws, bs


def observer_rate_weighted_i_fast(p_hat_i, p_hat_nbrs, beta, W, u, k_e) -> tuple:
    """u_i - k_e sum_j W_ij Pi_ij (p_hat_i - p_hat_j) in plain floats: core.observer.observer_rate_i with the
    blocks W_ij Pi_ij (tests/unit/test_distributed_sensing.py). W_ij = 1 gives observer_rate_i_fast bit for bit."""
    s0 = s1 = s2 = 0.0
    for pj, b, w in zip(p_hat_nbrs, beta, W):
        d0, d1, d2 = p_hat_i[0] - pj[0], p_hat_i[1] - pj[1], p_hat_i[2] - pj[2]
        bd = b[0] * d0 + b[1] * d1 + b[2] * d2
        s0 += w * (d0 - b[0] * bd)
        s1 += w * (d1 - b[1] * bd)
        s2 += w * (d2 - b[2] * bd)
    return (u[0] - k_e * s0, u[1] - k_e * s1, u[2] - k_e * s2)


def blocks_step_weighted_i_fast(Wb, beta, W, rho: float, dt: float) -> list:
    """Euler step of (9) with the blocks W_k Pi_k: W_k <- (1 - rho dt) W_k + dt W_k (I3 - b b^T), sym6 floats as
    core.gramian.blocks_step_i_fast (W_k = 1 gives it bit for bit)."""
    keep = 1.0 - rho * dt
    out = []
    for Wk, (bx, by, bz), w in zip(Wb, beta, W):
        f = dt * w
        out.append([keep * Wk[0] + f * (1.0 - bx * bx), keep * Wk[1] - f * bx * by, keep * Wk[2] - f * bx * bz,
                    keep * Wk[3] + f * (1.0 - by * by), keep * Wk[4] - f * by * bz,
                    keep * Wk[5] + f * (1.0 - bz * bz)])
    return out
