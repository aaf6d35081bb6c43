"""Decision logic of the nodes, driven by a fake clock (no rclpy, no sleeping)."""

from __future__ import annotations

import math

import pytest

from omni_base.control import ControllerConfig, PoseController
from omni_base.kinematics import BaseGeometry, Pose2D, Velocity2D
from omni_base.simulation import IdealPlant
from omni_base.supervision import (
    CommandWatchdog,
    ControllerSupervisor,
    Decision,
    Mode,
    StampGuard,
    SupervisorConfig,
)
from omni_base.trajectory import LineTrajectory

GEOMETRY = BaseGeometry()
NS = 1_000_000_000
ZEROS = (0.0, 0.0, 0.0)


def supervisor(**config) -> ControllerSupervisor:
    return ControllerSupervisor(
        PoseController(GEOMETRY, ControllerConfig()), SupervisorConfig(**config)
    )


def test_goal_waits_for_odometry_then_drives_and_latches_reached_once():
    sup = supervisor()
    d = sup.on_goal(Pose2D(0.5, 0.0, 0.0), now_s=0.0)
    assert d.goal_reached is False and "no odometry" in d.warning
    assert sup.on_watchdog(0.1).wheel_speeds_rad_s == ZEROS  # goal but no odometry: zeros
    plant, dt = IdealPlant(GEOMETRY), 0.02
    reached_changes = []
    for k in range(1, 500):
        t = k * dt
        d = sup.on_odometry(round(t * NS), plant.pose, now_s=t)
        assert d.wheel_speeds_rad_s is not None
        if d.goal_reached is not None:
            reached_changes.append((t, d.goal_reached))
        plant.step(d.wheel_speeds_rad_s, dt)
    assert len(reached_changes) == 1 and reached_changes[0][1] is True
    assert math.hypot(plant.pose.x - 0.5, plant.pose.y) < 0.01  # within the 1 cm tolerance


def test_new_goal_resets_reached_and_cmd_vel_overrides_goal():
    sup = supervisor()
    sup.on_odometry(1 * NS, Pose2D(0, 0, 0), now_s=1.0)
    sup.on_goal(Pose2D(0.0, 0.0, 0.0), now_s=1.0)
    assert sup.on_odometry(2 * NS, Pose2D(0, 0, 0), now_s=1.02).goal_reached is True
    assert sup.on_goal(Pose2D(1.0, 0.0, 0.0), now_s=1.03).goal_reached is False
    # A second goal while not reached is acknowledged with false again.
    assert sup.on_goal(Pose2D(2.0, 0.0, 0.0), now_s=1.035).goal_reached is False
    d = sup.on_cmd_vel(Velocity2D(0.1, 0.0, 0.0), now_s=1.04)
    assert sup.mode is Mode.VELOCITY
    assert d.wheel_speeds_rad_s == pytest.approx(GEOMETRY.wheel_speeds_from_body(0.1, 0, 0))
    # In cmd_vel mode odometry does not command the wheels.
    assert sup.on_odometry(3 * NS, Pose2D(0, 0, 0), now_s=1.05).wheel_speeds_rad_s is None
    # A goal replaces cmd_vel again.
    sup.on_goal(Pose2D(1.0, 0.0, 0.0), now_s=1.06)
    assert sup.mode is Mode.GOAL
    assert sup.on_odometry(4 * NS, Pose2D(0, 0, 0), now_s=1.07).wheel_speeds_rad_s != ZEROS


def test_cmd_vel_is_repeated_then_stops_after_its_timeout():
    sup = supervisor(cmd_vel_timeout_s=0.5)
    sup.on_cmd_vel(Velocity2D(0.0, 0.0, 1.0), now_s=10.0)
    held = sup.on_watchdog(10.4).wheel_speeds_rad_s
    assert held == pytest.approx(GEOMETRY.wheel_speeds_from_body(0, 0, 1.0))
    d = sup.on_watchdog(10.51)
    assert d.wheel_speeds_rad_s == ZEROS and "cmd_vel silent" in d.warning
    assert sup.mode is Mode.IDLE
    assert sup.on_watchdog(10.6).wheel_speeds_rad_s is None  # idle: silence, the driver stops


def test_cmd_vel_respects_the_wheel_speed_limit_with_one_factor():
    sup = ControllerSupervisor(
        PoseController(GEOMETRY, ControllerConfig(max_wheel_speed_rad_s=2.0))
    )
    speeds = sup.on_cmd_vel(Velocity2D(1.0, 0.5, 0.0), now_s=0.0).wheel_speeds_rad_s
    raw = GEOMETRY.wheel_speeds_from_body(1.0, 0.5, 0.0)
    assert max(abs(s) for s in speeds) == pytest.approx(2.0, abs=1e-12)
    ratios = [s / r for s, r in zip(speeds, raw) if abs(r) > 1e-9]
    assert max(ratios) - min(ratios) < 1e-12  # same factor on every wheel (errata 8)


def test_stale_odometry_zeroes_wheels_logs_once_and_recovers_without_integral_jump():
    sup = supervisor(odom_timeout_s=0.5)
    sup.on_odometry(1 * NS, Pose2D(0, 0, 0), now_s=1.0)
    sup.on_goal(Pose2D(1.0, 0.0, 0.0), now_s=1.0)
    first = sup.on_odometry(round(1.02 * NS), Pose2D(0, 0, 0), now_s=1.02).wheel_speeds_rad_s
    assert sup.on_watchdog(1.5).wheel_speeds_rad_s is None  # 0.48 s old: still fresh
    d = sup.on_watchdog(1.6)
    assert d.wheel_speeds_rad_s == ZEROS and "odometry is 0.58 s old" in d.warning
    d = sup.on_watchdog(1.7)
    assert d.wheel_speeds_rad_s == ZEROS and d.warning is None  # logged once
    # Odometry returns 10 s later at the same pose: same command as before the gap (re-armed).
    after = sup.on_odometry(round(11.0 * NS), Pose2D(0, 0, 0), now_s=11.0).wheel_speeds_rad_s
    assert after == pytest.approx(first, abs=1e-12)


def test_odometry_backwards_rejected_and_duplicates_ignored():
    sup = supervisor()
    sup.on_goal(Pose2D(1.0, 0.0, 0.0), now_s=0.0)
    assert sup.on_odometry(2 * NS, Pose2D(0, 0, 0), now_s=0.0).wheel_speeds_rad_s is not None
    d = sup.on_odometry(1 * NS, Pose2D(0, 0, 0), now_s=0.01)
    assert d.wheel_speeds_rad_s is None and "older than the previous" in d.warning
    assert sup.on_odometry(2 * NS, Pose2D(0, 0, 0), now_s=0.02) == Decision()
    # A backwards stamp does not count as fresh odometry for the timeout.
    assert sup.on_watchdog(0.6).wheel_speeds_rad_s == ZEROS


def test_stamp_guard_compares_exact_nanoseconds():
    g = StampGuard()
    assert g.check(1_700_000_000 * NS + 1) is None
    assert g.check(1_700_000_000 * NS + 1) == "duplicate"
    assert g.check(1_700_000_000 * NS) == "backwards"
    assert g.check(1_700_000_000 * NS + 2) is None


def test_trajectory_is_sampled_at_the_odometry_stamp_not_the_receive_time():
    sup = supervisor()
    line = LineTrajectory(0.0, 0.0, 0.1, 0.0, 0.0)
    sup.on_trajectory(line, now_s=0.0)
    # Pose exactly on the reference at stamp 2 s, received late at 2.3 s: error is zero.
    d = sup.on_odometry(2 * NS, Pose2D(0.2, 0.0, 0.0), now_s=2.3)
    assert d.error == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    assert d.goal_reached is None  # trajectories never report goal_reached true


def test_cancel_stops_and_holds():
    sup = supervisor()
    sup.on_odometry(1 * NS, Pose2D(0, 0, 0), now_s=1.0)
    sup.on_goal(Pose2D(1.0, 0.0, 0.0), now_s=1.0)
    assert sup.on_cancel(now_s=1.01).wheel_speeds_rad_s == ZEROS
    assert sup.mode is Mode.IDLE
    assert sup.on_odometry(2 * NS, Pose2D(0, 0, 0), now_s=1.02).wheel_speeds_rad_s is None
    assert sup.on_watchdog(5.0).wheel_speeds_rad_s is None


def test_supervisor_config_validated():
    with pytest.raises(ValueError, match="odom_timeout_s"):
        SupervisorConfig(odom_timeout_s=0.0)
    with pytest.raises(ValueError, match="cmd_vel_timeout_s"):
        SupervisorConfig(cmd_vel_timeout_s=math.nan)


# --- sim driver command watchdog ---------------------------------------------------------------
def test_command_watchdog_holds_then_stops_once():
    w = CommandWatchdog(3, timeout_s=0.5)
    assert w.command(0.0) == (ZEROS, None)  # nothing received: still
    w.on_command((1.0, 2.0, 3.0), now_s=1.0)
    assert w.command(1.5) == ((1.0, 2.0, 3.0), None)
    speeds, warning = w.command(1.51)
    assert speeds == ZEROS and "command_timeout_s=0.50" in warning
    assert w.command(1.6) == (ZEROS, None)  # warned once
    w.on_command((0.5, 0.5, 0.5), now_s=2.0)
    assert w.command(2.1) == ((0.5, 0.5, 0.5), None)


def test_command_watchdog_zero_timeout_disables_and_bad_input_rejected():
    w = CommandWatchdog(3, timeout_s=0.0)
    w.on_command((1.0, 1.0, 1.0), now_s=0.0)
    assert w.command(1e6) == ((1.0, 1.0, 1.0), None)
    with pytest.raises(ValueError, match="expected 3"):
        w.on_command((1.0, 1.0), now_s=0.0)
    with pytest.raises(ValueError):
        w.set_timeout(-1.0)


def test_clock_stepping_back_expires_every_age():
    """A clock stepped back makes ages negative: that is a timeout, never a fresh input."""
    watchdog = CommandWatchdog(3, timeout_s=0.5)
    watchdog.on_command((5.0, 5.0, 5.0), now_s=3600.0)
    assert watchdog.command(3600.1) == ((5.0, 5.0, 5.0), None)
    speeds, warning = watchdog.command(0.2)  # an hour back, and no command since
    assert speeds == ZEROS and "stepped back" in warning
    assert watchdog.command(240.0)[0] == ZEROS
    # Even with the timeout disabled: a command from the "future" is not held.
    held = CommandWatchdog(3, timeout_s=0.0)
    held.on_command((5.0, 5.0, 5.0), now_s=3600.0)
    assert held.command(10_000.0) == ((5.0, 5.0, 5.0), None) and not held.timed_out
    assert held.command(0.2)[0] == ZEROS and held.timed_out

    sup = supervisor()
    sup.on_cmd_vel(Velocity2D(0.2, 0.0, 0.0), now_s=3600.0)
    d = sup.on_watchdog(10.0)
    assert d.wheel_speeds_rad_s == ZEROS and sup.mode is Mode.IDLE

    sup = supervisor()
    sup.on_goal(Pose2D(1.0, 0.0, 0.0), now_s=3600.0)
    sup.on_odometry(1 * NS, Pose2D(0, 0, 0), now_s=3600.0)
    d = sup.on_watchdog(10.0)
    assert d.wheel_speeds_rad_s == ZEROS and "stepped back" in d.warning


def test_odometry_time_restart_restarts_the_target_instead_of_freezing():
    sup = supervisor()
    sup.on_goal(Pose2D(1.0, 0.0, 0.0), now_s=0.0)
    for k in range(1, 50):
        sup.on_odometry(100 * NS + k * NS // 50, Pose2D(0.0, 0.0, 0.0), now_s=k / 50)
    # The simulator restarts at t = 0: a jump back of 101 s is a new timeline, not a stale msg.
    d = sup.on_odometry(NS // 50, Pose2D(0.0, 0.0, 0.0), now_s=1.0)
    assert "jumped back" in d.warning
    # Right after the restart the integral is empty again: u_x = K_p·1 m exactly.
    twist = GEOMETRY.world_velocity_from_wheels(0.0, d.wheel_speeds_rad_s)
    assert twist.x_dot == pytest.approx(5.0, abs=1e-9)
    d = sup.on_odometry(2 * NS // 50, Pose2D(0.0, 0.0, 0.0), now_s=1.02)
    assert d.wheel_speeds_rad_s is not None and d.warning is None
    # A small step back is still a reordered message: refused.
    assert "ignored" in sup.on_odometry(NS // 100, Pose2D(0, 0, 0), now_s=1.03).warning


def test_estop_cancels_the_target_so_release_moves_nothing():
    sup = supervisor()
    sup.on_goal(Pose2D(1.0, 0.0, 0.0), now_s=0.0)
    assert sup.on_odometry(1 * NS, Pose2D(0, 0, 0), now_s=1.0).wheel_speeds_rad_s != ZEROS
    d = sup.on_estop(True, now_s=1.01)
    assert d.wheel_speeds_rad_s == ZEROS and "cancelled" in d.warning
    assert sup.mode is Mode.IDLE
    assert sup.on_estop(False, now_s=2.0) == Decision()
    # After the release, odometry produces no command until a new target arrives.
    assert sup.on_odometry(3 * NS, Pose2D(0, 0, 0), now_s=3.0).wheel_speeds_rad_s is None
    assert sup.on_estop(True, now_s=4.0).warning is None  # already idle: nothing to report
