"""Which control step the simulator node waits for, who answered it, and when its time is up (ROS-free).

`StepSchedule` holds the step t being answered and the latest answer of each drone (command, estimate
p_hat(t+1), lambda4_hat, rejected-message count). A drone that has not answered step t keeps its previous
command and estimate (realtime: a missed deadline; lockstep: the step waits, until `step_timeout`).
`Ticker` is the realtime wall-clock schedule: it says when the period of the current step is over.
"""
from __future__ import annotations

import numpy as np

from bearing_as_agent.distributed.messages import WINDOW_STEPS

# Step 0 pays every agent's first-call costs (lazy imports of scipy's solvers, numba's cache, the first DDS
# match of each publisher): seconds on a loaded machine, where a 1.5 s step timeout called healthy drones dead.
# Its answers get at least this long; every later step gets `step_timeout`.
FIRST_STEP_TIMEOUT_S = 10.0


class StepSchedule:
    def __init__(self, n: int, p_hat0, step_timeout: float):
        self.n = int(n)
        self.step_timeout = float(step_timeout)
        self.step = 0
        self.answered = np.zeros(self.n, dtype=bool)
        self.deadline = None                               # lockstep: wall time by which step t is answered
        self.timeout = self.step_timeout                   # lockstep: the time step t is given
        self.cmds = np.zeros((self.n, 3))
        self.p_hat = np.array(p_hat0, dtype=float)          # p_hat(t): the estimates at the current step
        self.p_hat_next = self.p_hat.copy()                 # p_hat(t+1), from the answers to step t
        self.lambda4_hat = np.full(self.n, np.nan)
        self.rejected = np.zeros(self.n, dtype=np.int64)    # as last reported by each drone
        self.odometry_missing = np.zeros(self.n, dtype=np.int64)   # likewise: steps it had no odometry
        self.missed = np.zeros(self.n, dtype=np.int64)      # realtime: missed deadlines per drone
        self.missed_steps: list[int] = []                   # realtime: steps with at least one missed answer

    def begin(self, step: int, now: float) -> None:
        """Step `step` is published at wall time `now`: nobody has answered it yet."""
        self.step = int(step)
        self.answered[:] = False
        self.timeout = self.step_timeout if self.step > 0 else max(self.step_timeout, FIRST_STEP_TIMEOUT_S)
        self.deadline = now + self.timeout

    def answer(self, i: int, step: int, velocity, p_hat, lambda4_hat: float, rejected: int,
               odometry_missing: int = 0) -> bool:
        """Drone i's answer to `step`. True if it is drone i's first answer to the step being waited for (it is
        then used); a late, early or repeated answer only updates the drone's counts (rejected messages, steps
        without odometry)."""
        self.rejected[i] = int(rejected)
        self.odometry_missing[i] = int(odometry_missing)
        if step != self.step or self.answered[i]:
            return False
        self.answered[i] = True
        self.cmds[i] = velocity
        self.p_hat_next[i] = p_hat
        self.lambda4_hat[i] = lambda4_hat
        return True

    def in_window(self, step: int) -> bool:
        """An answer to `step` may be looked at: not after the step being answered + WINDOW_STEPS (the agents'
        window rule, distributed.messages); older answers are late, not forged-looking."""
        return 0 <= step <= self.step + WINDOW_STEPS

    @property
    def complete(self) -> bool:
        return bool(self.answered.all())

    def missing(self) -> list[int]:
        return [i for i in range(self.n) if not self.answered[i]]

    def overdue(self, now: float) -> bool:
        """Lockstep: step t has not been answered by everyone within its time (`timeout`)."""
        return self.deadline is not None and now > self.deadline

    def expire(self) -> None:
        """Realtime: the period of step t is over; drones that have not answered it missed its deadline."""
        self.missed += ~self.answered
        if not self.complete:
            self.missed_steps.append(self.step)

    def advance(self) -> np.ndarray:
        """Step t is closed: the estimates move to p_hat(t+1). Returns the commands u(t) to integrate."""
        cmds = self.cmds.copy()
        self.p_hat = self.p_hat_next.copy()
        return cmds


class Ticker:
    """Realtime: an absolute wall-clock schedule of step periods, polled by a fine timer.

    A timer at dt would not do: rcl timers fire a late period's callback immediately after the late one,
    which would close the next step before any agent could answer it (measured: bursts of missed deadlines
    with all latencies < 20 ms). Every step gets at least half a period to be answered; if the simulator
    itself fell behind, the schedule is re-synchronised and the overrun counted.

    The caller polls `step` finely from shortly before each tick (the last POLL_WINDOW of the period, every
    dt / POLLS_PER_STEP: 4 ms and 0.5 ms at 50 Hz) and not at all in between: a tick is closed at the first
    poll after it, so up to one fine period late, which the agents lose of their period, and a poll costs the
    simulator a wake-up (~20-30 us of CPU) taken from the agents' time in the middle of the period. A timer's
    phase cannot be set (at 5 polls per period they came 0.5-4 ms before the ticks they were meant to
    follow in some runs), so the window is started by a timer reset at each tick.

    `time_left(now)`: seconds until the current period ends; a fully answered step is closed and the next one
    built ahead of its tick only while more than PREPARE_MIN_S is left (the simulator's close_step).
    """

    POLLS_PER_STEP = 40
    POLL_WINDOW = 0.2
    # building step t+1 takes 2.6 ms at N = 40 (p50; 5.8 ms at p90, with the metrics of a recorded step), and
    # a tick that comes while it runs waits for it: the work would move onto the agents' time, not off it
    PREPARE_MIN_S = 0.006

    def __init__(self, dt: float, now: float):
        self.dt = float(dt)
        self.next_tick = now + self.dt
        self.grace = False
        self.overruns = 0                  # ticks at which the simulator itself was late
        self.lateness: list[float] = []    # seconds between each tick's due time and its poll

    def time_left(self, now: float) -> float:
        return self.next_tick - now

    def step(self, now: float) -> bool:
        """True if the period of the current step is over at wall time `now` (the caller closes it)."""
        if now < self.next_tick:
            return False
        if now - self.next_tick > 0.5 * self.dt and not self.grace:
            # The simulator itself stalled: answers that came meanwhile may still be queued behind this
            # timer event. Judge at the next poll, after they are processed (counted as a sim overrun).
            self.grace = True
            self.overruns += 1
            return False
        self.grace = False
        self.lateness.append(now - self.next_tick)
        self.next_tick += self.dt
        if self.next_tick < now + 0.5 * self.dt:
            self.next_tick = now + self.dt
        return True
