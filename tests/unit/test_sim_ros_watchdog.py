"""The simulator node's watchdog: discovery timeout, lockstep step timeout, realtime silence; the alarm names
the drones and bounds the detection delay."""
import numpy as np

from bearing_as_sim.ros.scheduler import FIRST_STEP_TIMEOUT_S, StepSchedule
from bearing_as_sim.ros.watchdog import EXIT_AGENT_DEAD, EXIT_DISCOVERY, Watchdog


def _dog(lockstep=True, now=0.0):
    return Watchdog(4, lockstep, step_timeout=1.5, liveness_timeout=1.5, discovery_timeout=60.0, now=now)


def test_discovery_timeout_names_the_drones_not_ready():
    dog = _dog(now=100.0)
    ready = [True, False, True, False]
    assert dog.step(160.0, ready) is None
    alarm = dog.step(160.1, ready)
    assert alarm.status == "discovery_failed" and alarm.code == EXIT_DISCOVERY and alarm.fault is None
    assert alarm.error == "drone(s) 1, 3 not ready after 60 s"


def test_lockstep_step_timeout_names_who_did_not_answer():
    dog = _dog()
    s = StepSchedule(4, np.zeros((4, 3)), step_timeout=1.5)
    dog.start(10.0)
    s.begin(5, now=10.0)
    for i in (0, 2):
        s.answer(i, 5, [0, 0, 0], [0, 0, 0], 1.0, 0)
        dog.heard(i, 10.2)
    dog.heard(3, 10.4)           # drone 3 talks (e.g. a late answer) but has not answered step 5
    assert dog.step(11.5, [True] * 4, s) is None
    alarm = dog.step(11.6, [True] * 4, s)
    assert alarm.status == "agent_dead" and alarm.code == EXIT_AGENT_DEAD
    assert alarm.error == "drone(s) 1, 3 did not answer step 5 within 1.5 s (agent dead?)"
    assert alarm.fault["drones"] == [1, 3] and abs(alarm.fault["silent_s"] - 1.2) < 1e-9


def test_step_0_gets_the_first_step_timeout_and_later_steps_the_step_timeout():
    dog = _dog()
    s = StepSchedule(2, np.zeros((2, 3)), step_timeout=1.5)
    dog.start(0.0)
    s.begin(0, now=0.0)
    assert dog.step(1.6, [True] * 2, s) is None                  # 1.5 s would have called them dead
    alarm = dog.step(FIRST_STEP_TIMEOUT_S + 0.1, [True] * 2, s)
    assert alarm.error == f"drone(s) 0, 1 did not answer step 0 within {FIRST_STEP_TIMEOUT_S:g} s (agent dead?)"
    for i in (0, 1):
        s.answer(i, 0, [0, 0, 0], [0, 0, 0], 1.0, 0)
    s.begin(1, now=20.0)
    assert dog.step(21.4, [True] * 2, s) is None
    assert dog.step(21.6, [True] * 2, s).error.endswith("step 1 within 1.5 s (agent dead?)")


def test_realtime_silence():
    dog = _dog(lockstep=False)
    s = StepSchedule(4, np.zeros((4, 3)), step_timeout=1.5)
    dog.start(0.0)
    for i in (0, 1, 3):
        dog.heard(i, 1.0)
    assert dog.step(1.5, [True] * 4, s) is None
    alarm = dog.step(1.6, [True] * 4, s)
    assert alarm.error == "drone(s) 2 silent for more than 1.5 s (agent dead?)"
    assert alarm.fault == {"drones": [2], "silent_s": 1.6}
