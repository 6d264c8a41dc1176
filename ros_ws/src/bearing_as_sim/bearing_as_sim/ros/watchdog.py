"""When the simulator node gives up (ROS-free): agents that never became ready (discovery timeout), an agent
that does not answer a lockstep step within `step_timeout`, or one silent for `liveness_timeout` in realtime.
The alarm names the drones; the node ends the run with the alarm's exit code."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EXIT_AGENT_DEAD = 3
EXIT_DISCOVERY = 4


@dataclass
class Alarm:
    status: str
    code: int
    error: str
    fault: dict | None = None   # {"drones": [...], "silent_s": s} for a dead agent


class Watchdog:
    def __init__(self, n: int, lockstep: bool, step_timeout: float, liveness_timeout: float,
                 discovery_timeout: float, now: float):
        self.lockstep = bool(lockstep)
        self.step_timeout = float(step_timeout)
        self.liveness_timeout = float(liveness_timeout)
        self.discovery_timeout = float(discovery_timeout)
        self.t_start = now
        self.last_heard = np.zeros(int(n))

    def heard(self, i: int, now: float) -> None:
        """Any message from drone i (even a malformed one: the agent is alive)."""
        self.last_heard[i] = now

    def start(self, now: float) -> None:
        """The run starts: every drone counts as just heard."""
        self.last_heard[:] = now

    def step(self, now: float, ready, schedule=None) -> Alarm | None:
        """Check at wall time `now`. `ready`: which drones announced READY; `schedule` (a StepSchedule) once
        the run is running, None while discovering."""
        if schedule is None:
            if now - self.t_start > self.discovery_timeout:
                missing = [i for i, r in enumerate(ready) if not r]
                return Alarm("discovery_failed", EXIT_DISCOVERY,
                             f"drone(s) {ids(missing)} not ready after {self.discovery_timeout:g} s")
            return None
        if self.lockstep:
            if schedule.overdue(now):
                missing = schedule.missing()
                return Alarm("agent_dead", EXIT_AGENT_DEAD,
                             f"drone(s) {ids(missing)} did not answer step {schedule.step} within "
                             f"{schedule.timeout:g} s (agent dead?)", self.fault(missing, now))
            return None
        silent = [i for i in range(len(self.last_heard)) if now - self.last_heard[i] > self.liveness_timeout]
        if silent:
            return Alarm("agent_dead", EXIT_AGENT_DEAD,
                         f"drone(s) {ids(silent)} silent for more than {self.liveness_timeout:g} s "
                         f"(agent dead?)", self.fault(silent, now))
        return None

    def fault(self, drones, now: float) -> dict:
        """Which drones and how long since the simulator last heard any of them (the detection delay's
        upper bound: a dead agent died after its last message)."""
        return {"drones": [int(i) for i in drones],
                "silent_s": float(now - max(self.last_heard[i] for i in drones))}


def ids(drones) -> str:
    return ", ".join(str(i) for i in drones)
