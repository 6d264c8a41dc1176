"""Gains of the distributed estimators (consensus, power iteration) and their admissible ranges.

They are kept apart from `core.params.Params` (the method's own parameters) because only the distributed
backends use them. Every range below is a stability condition derived in the module that uses the gain;
a `DistParams` is valid by construction (and frozen): anything outside is refused with a one-line
`ParamError` where it is made, so no layer downstream checks it again.

- ``rounds``     communication rounds per control step (round r uses the neighbours' round r-1 values).
- ``cons_eps``   consensus mixing gain in (0, 1]: edge weight cons_eps / (1 + max(deg_i, deg_j))
                 (Metropolis weights; consensus.py shows cons_eps <= 1 keeps the iteration a contraction).
- ``cons_leak``  leakage alpha in [0, 0.1] of the consensus estimates towards the drone's own input. The
                 Agent's consensus (consensus.EdgeFlowConsensus) conserves sum z = sum r under any message
                 loss, so none is needed (default 0); alpha > 0 would add a bias of about
                 alpha / (cons_eps * mu2(L)) times the spread of the inputs, which feeds back into the power
                 iteration as a perturbation k1*alpha*L^+ competing with h*lambda4 ~ 1e-4.
- ``pi_step``    h * lambda_bar in (0, 1]: the power-iteration step h relative to the a-priori bound
                 lambda_bar(t) >= lambda_max(G) (power_iteration.py).
- ``pi_k1``      translation deflation gain in [0.01, 1) (the paper's k1 in iteration time); it must beat
                 the relative growth h*lambda4 of the translation mode (measured h*lambda4 <= 0.02 in the runs);
                 larger k1 slows the iteration (the consensus disagreement of avg(x) is fed back).
- ``pi_k3``      normalisation exponent in (0, 0.1] (geometric normalisation, power_iteration.py). Alone it
                 would be stable up to 0.5, but the normalisation feeds on consensus estimates whose
                 disagreement lags: measured, k3 = 0.2 diverges on the line and rbr graphs, 0.1 does not.
- ``s_den_eps``  floor of the consensus estimate of avg(a^T H^-1 a) in the QP ratio (docs/method.md).
- ``qp_filter``  time constant tau (rounds) of a first-order low-pass on each drone's own QP-sum inputs
                 before they enter the consensus; 0 = none. Why: den_i = a_i^T H_i^-1 a_i jumps by up to
                 1/eta = 100x when c_i turns relative to a_i; the other drones' estimates of the sum learn of
                 the jump only after the consensus mixing time (~15 rounds on the 7-line), and meanwhile their
                 ratio S_num/S_den is up to 100x too large. Measured with one round per step (line, AS,
                 30 s, 2 seeds): tau = 0 -> peak speed 293 m/s, consensus error 3.4 (relative); tau = 10 ->
                 5.7 m/s, 0.03 (centralized peak 3.2 m/s). Default 10.
- ``silent_steps`` a neighbour unheard for this many control steps is reported.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..core.params import ParamError


@dataclass(frozen=True)
class DistParams:
    rounds: int = 1
    cons_eps: float = 1.0
    cons_leak: float = 0.0
    pi_step: float = 1.0
    pi_k1: float = 0.1
    pi_k3: float = 0.05
    s_den_eps: float = 1e-9
    qp_filter: float = 10.0
    silent_steps: int = 50

    def replace(self, **changes) -> "DistParams":
        return dataclasses.replace(self, **changes)

    def __post_init__(self) -> None:
        def in_range(name, lo, hi, lo_open=True, hi_open=False):
            v = getattr(self, name)
            ok = v == v and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
            if not ok:
                lb, rb = ("(" if lo_open else "["), (")" if hi_open else "]")
                raise ParamError(f"{name} = {v!r} is outside the stable range {lb}{lo}, {hi}{rb}")
        if not isinstance(self.rounds, int) or isinstance(self.rounds, bool) or not 1 <= self.rounds <= 1000:
            raise ParamError(f"rounds must be an integer in [1, 1000], got {self.rounds!r}")
        in_range("cons_eps", 0.0, 1.0)
        in_range("cons_leak", 0.0, 0.1, lo_open=False)
        in_range("pi_step", 0.0, 1.0)
        in_range("pi_k1", 0.01, 1.0, lo_open=False, hi_open=True)
        in_range("pi_k3", 0.0, 0.1)
        in_range("s_den_eps", 0.0, 1.0)
        in_range("qp_filter", 0.0, 1000.0, lo_open=False)
        if not isinstance(self.silent_steps, int) or self.silent_steps < 1:
            raise ParamError(f"silent_steps must be a positive integer, got {self.silent_steps!r}")

