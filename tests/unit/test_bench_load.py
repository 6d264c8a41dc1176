"""The benches judge a figure against its target only when the machine was quiet at the start."""
import math

from bearing_as_sim.bench.load import QUIET_LOAD, load_average, verdict
from bearing_as_sim.bench.scale import judged_targets


def test_verdict_only_on_a_quiet_machine():
    assert verdict(True, 0.4) == "met" and verdict(False, QUIET_LOAD) == "missed"
    assert verdict(True, 2.01).startswith("not judged (load average 2.01")
    assert verdict(False, float("nan")).startswith("not judged")
    assert verdict(None, 0.1) == "not measured"
    assert math.isnan(load_average()) or load_average() >= 0


def test_scale_targets_are_judged_from_the_figures():
    res = {"inproc_agent_steps_per_s": [700.0, 35.0], "max_n_realtime_50hz": {"best": 40},
           "agent_cpu_fraction_50hz": {"best": 0.037}}
    quiet = judged_targets(res, [7, 112], 1.0)
    assert quiet[0].endswith("1.25 -> met")          # (700 x 7) / (35 x 112)
    assert quiet[1].endswith("-> met") and quiet[2].endswith("-> missed")
    loaded = judged_targets(res, [7, 112], 6.3)
    assert all("not judged (load average 6.30" in line for line in loaded)


def test_ros_targets_parse_their_bounds():
    from bearing_as_sim.bench.ros import TARGETS, target_met
    assert target_met(144.0, ">= 100") and not target_met(0.06, "<= 0.05") and target_met(None, ">= 20") is None
    assert all(target_met(1.0, t) is not None for t in TARGETS.values())


def test_settle_waits_until_the_load_is_quiet_or_the_time_is_up():
    from bearing_as_sim.bench.load import settle

    t = [0.0]
    said = []

    def fake(loads):
        it = iter(loads)
        return lambda: next(it)

    def sleep(s):
        t[0] += s

    clock = lambda: t[0]   # noqa: E731
    # quiet at once: no wait, nothing said
    assert settle(100, said.append, fake([1.5]), sleep, clock) == 1.5 and said == [] and t[0] == 0
    # falls below 2 on the third look: waited two polls
    assert settle(100, said.append, fake([3.0, 2.5, 1.9]), sleep, clock, poll_s=5) == 1.9
    assert t[0] == 10 and len(said) == 1 and "3.00" in said[0]
    # never quiet: gives up after max_s and returns the last load
    t[0] = 0.0
    assert settle(12, said.append, fake([4.0] * 10), sleep, clock, poll_s=5) == 4.0 and t[0] == 12
    # 0: never waits
    assert settle(0, said.append, fake([9.0]), sleep, clock) == 9.0
