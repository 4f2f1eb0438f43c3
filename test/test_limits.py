"""
Command limits: the speed limit is the hard envelope on both signs.

That is ros2_controllers' SpeedLimiter order (rate, then speed), and it holds also when a
limit is lowered at runtime while the robot moves.
"""

import dataclasses
import math

from hypothesis import example, given, strategies as st
import numpy as np
import pytest

from visual_tracking.core.limits import CommandLimits
from visual_tracking.paths import config_file
from visual_tracking.sim.live import run_live
from visual_tracking.sim.scenario import load_scenario

TS = 0.1


@pytest.mark.parametrize('start, expected', [(3.0, [1.0, 1.0, 1.0]),
                                             (-3.0, [-1.0, -1.0, -1.0])])
def test_a_lowered_speed_limit_holds_on_both_signs(start, expected):
    # The case: omega_max lowered to 1 rad/s with alpha_max 10 rad/s^2 while the
    # robot turns at +-3 rad/s and is asked to keep turning.
    limits = CommandLimits(max_angular_velocity=1.0, max_angular_acceleration=10.0)
    command, outputs = (0.0, start), []
    for _ in range(3):
        command = limits.apply(command, (0.0, start), TS)
        outputs.append(command[1])
    assert outputs == expected


@pytest.mark.parametrize('wanted', [(math.nan, 0.0), (0.0, math.nan), (math.inf, 0.0),
                                    (0.0, -math.inf)])
def test_a_non_finite_target_raises(wanted):
    with pytest.raises(ValueError, match='non-finite'):
        CommandLimits().apply((0.1, 0.2), wanted, TS)


def _plain_clamp(value, low, high):
    return low if value < low else high if value > high else value


limit_values = st.floats(1e-6, 50.0)
command_values = st.floats(-100.0, 100.0)


@given(limits=st.builds(CommandLimits, limit_values, limit_values, limit_values, limit_values),
       previous=st.tuples(command_values, command_values),
       wanted=st.tuples(command_values, command_values),
       sample_time=st.floats(1e-3, 1.0))
@example(limits=CommandLimits(0.5, 1e-6, 3.0, 1e-6), previous=(0.0, -0.611),
         wanted=(0.0, 0.0), sample_time=0.1)  # found by the node fuzz test: omega stayed
def test_apply_is_a_rate_clamp_then_a_speed_clamp(limits, previous, wanted, sample_time):
    result = limits.apply(previous, wanted, sample_time)
    for index, (speed, rate) in enumerate([
            (limits.max_linear_velocity, limits.max_linear_acceleration),
            (limits.max_angular_velocity, limits.max_angular_acceleration)]):
        step = rate * sample_time
        rated = _plain_clamp(wanted[index], previous[index] - step, previous[index] + step)
        assert result[index] == _plain_clamp(rated, -speed, speed)
        assert abs(result[index]) <= speed
        # The rate limit gives way only to the speed limit, and then towards zero.
        if abs(result[index] - previous[index]) > step * (1 + 1e-9) + 1e-12 * abs(previous[index]):
            assert abs(result[index]) == speed and abs(previous[index]) > speed


#: Each limit lowered at 14 s (below what the robot uses then), restored at 17 s.
LOWERED = {'max_linear_velocity': 0.25, 'max_angular_velocity': 0.4,
           'max_linear_acceleration': 0.1, 'max_angular_acceleration': 2.0}
LOWERED_FROM, RESTORED_AT = 14.0, 17.0


@pytest.fixture(scope='module')
def paper():
    return load_scenario(config_file('paper_scenario.yaml')).experiment


@pytest.mark.parametrize('name', sorted(LOWERED))
def test_a_limit_lowered_at_runtime_holds_from_the_next_command(paper, name):
    shipped = CommandLimits()
    lowered = dataclasses.replace(shipped, **{name: LOWERED[name]})

    def change_limits(now, supervisor):
        # What controller_node does on a parameter change (supervisor.reconfigure).
        wanted = lowered if LOWERED_FROM <= now < RESTORED_AT else shipped
        if supervisor.limits != wanted:
            supervisor.reconfigure(supervisor.config, wanted, supervisor.safety,
                                   supervisor.rejoin)

    run = run_live(paper, np.random.default_rng(3), limits=shipped, before_tick=change_limits)
    time, commands = np.array(run.time), run.commands()
    assert np.all(np.isfinite(commands))
    lowered_ticks = np.flatnonzero((time >= LOWERED_FROM) & (time < RESTORED_AT))
    # The robot was using more than the lowered limit allows when it came.
    before = commands[lowered_ticks[0] - 20:lowered_ticks[0]]
    used = {'max_linear_velocity': np.abs(before[:, 0]).max(),
            'max_angular_velocity': np.abs(before[:, 1]).max(),
            'max_linear_acceleration': np.abs(np.diff(before[:, 0])).max() / TS,
            'max_angular_acceleration': np.abs(np.diff(before[:, 1])).max() / TS}
    assert used[name] > LOWERED[name]
    for tick in lowered_ticks:
        previous, command = commands[tick - 1], commands[tick]
        assert abs(command[0]) <= lowered.max_linear_velocity
        assert abs(command[1]) <= lowered.max_angular_velocity
        for index, rate in enumerate((lowered.max_linear_acceleration,
                                      lowered.max_angular_acceleration)):
            speed = (lowered.max_linear_velocity, lowered.max_angular_velocity)[index]
            if abs(command[index] - previous[index]) > rate * TS * (1 + 1e-9):
                # Only the speed limit may break the rate limit: the command is at it.
                assert abs(command[index]) == pytest.approx(speed, abs=1e-12)
    # Back on its reference, against the robot's true image position.
    error = np.hypot(*(np.array(run.true_image) - np.array(run.reference)).T)
    settled = time > RESTORED_AT + 4.0
    assert error[settled].max() < 3.0
    assert error[settled].mean() < 1.5
