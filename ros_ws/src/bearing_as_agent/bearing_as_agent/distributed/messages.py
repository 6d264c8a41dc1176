"""What a drone receives (Measurements, from its sensors / the simulator) and what drones exchange
(NeighborMessage, mirrors bearing_as_msgs/NeighborState field for field), and the receiver's audit.

NeighborMessage <-> NeighborState:  sender <-> sender_id, step, round, p_hat[3], x (3K), consensus (flat float64),
heading, seen_ids, seen_weights, seen_bearings (the sender's measurements of `step`, shared with the measured
drones; empty in round 0 and without the sensing model: docs/ros.md, "Sensing constraints in the distributed system").
Round numbering: round 0 of step 0 is the initial message every agent sends once before the first control
step; the r-th exchange (r = 1..R) of control step t carries (step=t, round=r). A receiver only accepts a
message whose (step, round) is lexicographically newer than the last one it accepted from that sender, and
whose step lies in its window: at most WINDOW_STEPS after the receiver's own current step (`Inbox.at`). The
window is what keeps one message from the future (a forged step 2^62) from making every later real message
`not_newer` and from hiding a silent neighbour.
The lengths of `x` and of the `consensus` estimates come from the run's StateLayout (below; documented channel by
channel in agent.py), never from a constant: the paper's law carries K = 1 vector, the smooth law K = as_modes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from . import orthogonal_iteration as oi


@dataclass(frozen=True)
class StateLayout:
    """The layout of a NeighborState for a run: `modes` K eigenvectors iterated (1 with the paper's AS law and
    CLF-only, Params.as_modes with the smooth law) and whether the yaw-free task's sums ride along.

    x: 3K numbers, the sender's K iterates [x^1 (3) .. x^K (3)] (orthogonal_iteration.py; power_iteration.py for
    K = 1). consensus: n_consensus estimates, channel by channel
        [0 : pi]          the eigen-iteration's channels, orthogonal_iteration.n_channels(K) = 3K + K (K + 1)
        [qp], [qp + 1]    avg num_i, avg den_i (the QP sums)
        [yaw : yaw + 3]   avg A_i, avg B_i, avg S_i (yaw-free task only)
    then, per higher-id neighbour, [j, F (n_consensus)] (consensus.EdgeFlowConsensus). K = 1 is the paper's
    layout: x[3], 7 or 10 estimates."""
    modes: int = 1
    yaw_free: bool = False

    @property
    def x_len(self) -> int:
        return 3 * self.modes

    @property
    def qp(self) -> int:
        return oi.n_channels(self.modes)

    @property
    def yaw(self) -> int:
        return self.qp + 2

    @property
    def n_consensus(self) -> int:
        return self.yaw + (3 if self.yaw_free else 0)

    def names(self) -> tuple:
        """One name per consensus estimate, in order (K = 1: agent.CONSENSUS_LAYOUT)."""
        K = self.modes
        if K == 1:
            pi_names = ("mean_x0", "mean_x1", "mean_x2", "mean_sq", "rayleigh")
        else:
            pairs = oi.pairs(K)
            pi_names = (tuple(f"mean_x{a}_{c}" for a in range(K) for c in range(3))
                        + tuple(f"gram_{a}{b}" for a, b in pairs) + tuple(f"rayleigh_{a}{b}" for a, b in pairs))
        yaw = ("yaw_A", "yaw_B", "yaw_S") if self.yaw_free else ()
        return pi_names + ("qp_num", "qp_den") + yaw


@dataclass
class Measurements:
    """Drone i's sensor data at control step `step` (taken at p(step)).

    neighbor_ids: the graph neighbours it senses (all of them with the paper's sensor; with the sensing model
    those with w_ij > 0), sorted; bearings: (K, 3) unit vectors beta_ij in that order; weights (K,): w_ij;
    heading: psi_i [rad];
    applied_velocity: (3,) the drone's odometry: its measured velocity v_i(t) in the world frame at the step's
    measurement time, i.e. at the end of the previous step (0 at step 0, the drones start at rest; with the
    integrator the command of step t-1); None: no odometry for this step (the Agent counts it as missing and
    assumes it flew its command);
    prox_ids / prox_rel: the drones sensed within r_prox (any drone, not only neighbours), sorted by id,
    with their relative positions p_j - p_i (P, 3);
    prox_rel_v: (P, 3) their relative velocities v_j - v_i, which the safety filter of a vehicle with dynamics
    needs (core/vehicle_cbf.py); None with the integrator, whose filter does not use them."""
    drone: int
    step: int
    neighbor_ids: tuple
    bearings: np.ndarray
    applied_velocity: np.ndarray | None
    prox_ids: tuple = ()
    prox_rel: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    prox_rel_v: np.ndarray | None = None
    weights: np.ndarray | None = None      # None: 1 for every bearing
    heading: float = 0.0


@dataclass
class NeighborMessage:
    """One broadcast of drone `sender` to its graph neighbours (maps 1:1 onto NeighborState)."""
    sender: int
    step: int
    round: int
    p_hat: Sequence[float]
    x: Sequence[float]
    consensus: Sequence[float]
    heading: float = 0.0
    seen_ids: Sequence[int] = ()
    seen_weights: Sequence[float] = ()
    seen_bearings: Sequence[float] = ()

    @property
    def sender_id(self) -> int:
        return self.sender

    @property
    def tag(self) -> tuple:
        return (int(self.step), int(self.round))


# The reasons an Inbox counts; the last three are the signature checks of bearing_as_agent.auth, counted
# where the signed transport rejects a message (ros_transport), in the same dict.
REJECT_REASONS = ("non_neighbor", "size", "non_finite", "not_newer", "out_of_window", "bad_signature",
                  "unknown_key", "replayed")
# How many control steps past its own current step a receiver accepts: in lockstep no real message is ever
# ahead of the receiver's step (a neighbour's round of step t + 1 consumes this drone's last round of step t),
# in realtime the current step is the receiver's clock (protocol.Realtime.current_step), which a real message
# can lead by the rounding of that clock; 2 covers both with a step to spare.
WINDOW_STEPS = 2


def all_finite(values) -> bool:
    # A NaN or inf anywhere makes the sum non-finite; a finite sum therefore proves all are finite (one C
    # loop instead of a Python loop: this check runs on every message). A non-finite sum may also be an
    # overflow of finite numbers, so only then is every value checked.
    s = sum(values)
    return math.isfinite(s) or all(map(math.isfinite, values))


class Inbox:
    """The receiver side of one drone: validates incoming messages, keeps the latest accepted one per
    neighbour (held when a round brings nothing new) and counts what it rejects and what it misses.

    A message is rejected (counted by reason, never used) if its sender is not a graph neighbour, if a field
    has the wrong size, if a number is not finite, if its step is outside the window (after `step` +
    WINDOW_STEPS, `step` being what the owner last gave `at`, 0 until then) or if its (step, round) is not
    newer than the last accepted from that sender. A neighbour from which nothing was accepted for `silent_steps` control steps is
    reported by `silent(step)`."""

    def __init__(self, own_id: int, neighbors: Sequence[int], n_consensus: int, silent_steps: int, x_len: int = 3):
        self.own_id = int(own_id)
        self.x_len = int(x_len)          # StateLayout.x_len
        self.neighbors = tuple(sorted(int(j) for j in neighbors))
        self._nbr_set = frozenset(self.neighbors)
        self.n_consensus = int(n_consensus)
        self.silent_steps = int(silent_steps)
        self.latest: dict[int, NeighborMessage] = {}
        self.last_step_heard = {j: 0 for j in self.neighbors}
        self.rejected = dict.fromkeys(REJECT_REASONS, 0)
        self.stale_uses = 0          # a neighbour's value used that is not the previous round's (held)
        self.received = 0            # messages offered to `accept` (for the audit)
        self.senders_seen: set[int] = set()
        self.step = 0                # the receiver's current step (`at`): the window's origin

    def at(self, step: int) -> None:
        """The receiver is at control step `step` (lockstep: the step it computes; realtime: its clock's)."""
        self.step = int(step)

    def in_window(self, step: int) -> bool:
        """A message of control step `step` may be accepted: 0 <= step <= current step + WINDOW_STEPS."""
        return 0 <= step <= self.step + WINDOW_STEPS

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())

    def reason(self, msg) -> str | None:
        """Why `msg` must be rejected, or None if it is acceptable."""
        return self._check(msg)[0]

    def _check(self, msg) -> tuple:
        """(reason or None, sender, step): `reason`, with the sender and step it read, for `accept`. The checks
        and their order are the plain ones (int() of each id, the lengths, then the numbers); the ints that the
        Agent and the ROS decoder give skip the int() call."""
        try:
            sender = msg.sender
            if type(sender) is not int:
                sender = int(sender)
        except (AttributeError, TypeError, ValueError):
            return "non_neighbor", None, None
        if sender not in self._nbr_set:
            return "non_neighbor", None, None
        try:
            p_hat = msg.p_hat
            if len(p_hat) != 3:
                return "size", None, None
            x = msg.x
            if len(x) != self.x_len:
                return "size", None, None
            cons = msg.consensus
            if not self._consensus_shape_ok(sender, cons):
                return "size", None, None
            k = len(msg.seen_ids)
            sw, sb = msg.seen_weights, msg.seen_bearings
            if len(sw) != k or len(sb) != 3 * k:
                return "size", None, None
            step, rnd = msg.step, msg.round
            if type(step) is not int:
                step = int(step)
            if type(rnd) is not int:
                rnd = int(rnd)
            heading = msg.heading
            # one sum of every number first (finite proves all are finite: all_finite), each field only if not;
            # without seen measurements (k = 0) their sums are 0
            total = sum(cons, sum(x, sum(p_hat, heading)))
            if k:
                total += sum(sw) + sum(sb)
            if not math.isfinite(total) and not (
                    all_finite(p_hat) and all_finite(x) and all_finite(cons) and math.isfinite(heading)
                    and all_finite(sw) and all_finite(sb)):
                return "non_finite", None, None
        except (TypeError, ValueError, OverflowError):
            return "size", None, None
        why = self._order(sender, step, rnd)
        if why is not None:
            return why, None, None
        return None, sender, step

    def _order(self, sender: int, step: int, rnd: int) -> str | None:
        """The order rules: a step within the window, a (step, round) newer than the sender's last accepted."""
        if not self.in_window(step):
            return "out_of_window"
        last = self.latest.get(sender)
        if last is not None and not (step, rnd) > (last.step, last.round):
            return "not_newer"
        return None

    def order_reason(self, msg) -> str | None:
        """Only the order rules of `reason` (window, newer), for a message whose fields the receiver's Agent
        audits in full anyway; the sender must be a neighbour."""
        sender = int(msg.sender)
        if sender not in self._nbr_set:
            return "non_neighbor"
        return self._order(sender, int(msg.step), int(msg.round))

    def _consensus_shape_ok(self, sender: int, cons) -> bool:
        """K estimates, then blocks [j, F (K)] for the sender's higher-id neighbours (consensus.py); a lower-id
        sender must carry a block for this drone."""
        K = self.n_consensus
        extra = len(cons) - K
        if extra == 0:
            return sender > self.own_id
        if extra < 0 or extra % (K + 1):
            return False
        ids = cons[K::K + 1]
        for v in ids:
            if not (v > sender and float(v).is_integer()):
                return False
        return sender > self.own_id or self.own_id in ids

    def accept(self, messages) -> None:
        """Validate and store a batch of messages (any order; the newest valid one per sender wins)."""
        check, rejected, latest, heard = self._check, self.rejected, self.latest, self.last_step_heard
        for msg in messages:
            self.received += 1
            why, sender, step = check(msg)
            if why is not None:
                rejected[why] += 1
                continue
            self.senders_seen.add(sender)
            latest[sender] = msg
            heard[sender] = step

    def silent(self, step: int) -> list[int]:
        """Neighbours unheard for more than `silent_steps` control steps at control step `step`."""
        return [j for j in self.neighbors if step - self.last_step_heard[j] > self.silent_steps]
