"""The simulator node's step schedule (who answered step t, what is held, lockstep deadline, realtime missed
deadlines) and the realtime ticker (a period closes once, late polls get a grace poll, re-synchronisation)."""
import numpy as np

from bearing_as_sim.ros.scheduler import FIRST_STEP_TIMEOUT_S, StepSchedule, Ticker


def _schedule(n=3):
    return StepSchedule(n, np.arange(3 * n, dtype=float).reshape(n, 3), step_timeout=1.5)


def test_first_answer_to_the_due_step_is_used_others_only_report_rejections():
    s = _schedule()
    s.begin(4, now=10.0)
    assert not s.answer(0, 3, [9, 9, 9], [9, 9, 9], 9.0, rejected=2)     # late
    assert not s.answer(0, 5, [9, 9, 9], [9, 9, 9], 9.0, rejected=3, odometry_missing=1)     # early
    assert s.rejected[0] == 3 and s.odometry_missing[0] == 1 and not s.answered.any()
    assert s.answer(0, 4, [1, 0, 0], [0.5, 0.5, 0.5], 0.7, rejected=3)
    assert not s.answer(0, 4, [7, 7, 7], [7, 7, 7], 7.0, rejected=3)     # repeated: the first one stays
    np.testing.assert_array_equal(s.cmds[0], [1, 0, 0])
    assert s.lambda4_hat[0] == 0.7 and np.isnan(s.lambda4_hat[1])
    assert s.missing() == [1, 2] and not s.complete


def test_complete_step_advances_estimates_and_returns_the_commands():
    s = _schedule(2)
    p0 = s.p_hat.copy()
    s.begin(0, now=0.0)
    s.answer(0, 0, [1, 2, 3], [10, 10, 10], 0.5, 0)
    s.answer(1, 0, [4, 5, 6], [20, 20, 20], 0.6, 0)
    assert s.complete and s.missing() == []
    np.testing.assert_array_equal(s.p_hat, p0)          # p_hat(t) until the step is closed
    cmds = s.advance()
    np.testing.assert_array_equal(cmds, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(s.p_hat, [[10, 10, 10], [20, 20, 20]])
    cmds[0, 0] = 99.0                                   # a copy: the held commands stay
    assert s.cmds[0, 0] == 1.0
    s.begin(1, now=0.01)
    assert not s.answered.any() and s.cmds[0, 0] == 1.0  # held until answered again


def test_lockstep_deadline():
    s = _schedule()
    assert not s.overdue(1e9)                           # nothing published yet
    s.begin(3, now=100.0)
    assert not s.overdue(101.5) and s.overdue(101.6)
    s.begin(0, now=200.0)                               # step 0: the first-step time, not 1.5 s
    assert not s.overdue(200.0 + FIRST_STEP_TIMEOUT_S - 0.1) and s.overdue(200.0 + FIRST_STEP_TIMEOUT_S + 0.1)


def test_realtime_expiry_counts_missed_deadlines():
    s = _schedule()
    s.begin(7, now=0.0)
    s.answer(1, 7, [0, 0, 0], [0, 0, 0], 1.0, 0)
    s.expire()
    s.begin(8, now=0.02)
    for i in range(3):
        s.answer(i, 8, [0, 0, 0], [0, 0, 0], 1.0, 0)
    s.expire()
    np.testing.assert_array_equal(s.missed, [1, 0, 1])
    assert s.missed_steps == [7]


def test_ticker_closes_each_period_once_and_resynchronises():
    dt = 0.02
    tk = Ticker(dt, now=0.0)
    assert not tk.step(0.019)
    assert tk.step(0.021) and abs(tk.next_tick - 0.04) < 1e-12
    assert not tk.step(0.022)                           # the next period has not ended
    # the simulator stalled for 0.1 s: first poll is a grace poll (an overrun), the next one closes
    assert not tk.step(0.14) and tk.overruns == 1
    assert tk.step(0.141)
    assert abs(tk.next_tick - (0.141 + dt)) < 1e-12     # re-synchronised: a full period for the next step
    np.testing.assert_allclose(tk.lateness, [0.001, 0.101])


def test_ticker_time_left_counts_down_to_the_current_tick():
    tk = Ticker(0.02, now=1.0)
    assert abs(tk.time_left(1.005) - 0.015) < 1e-12
    assert tk.step(1.0205)
    assert abs(tk.time_left(1.0205) - 0.0195) < 1e-12     # the next period is measured from its own tick
