"""Rover dynamics and navigation without any wire (STYLE: ArduPilot's `SimRover::update`).

`step(state, command, dt_s, limits)` is a pure unicycle model: the commanded speed and yaw
rate are reached through acceleration / deceleration and turn-rate limits. The controllers that
turn a mode into a command (AUTO's waypoint following, HOLD's braking, GUIDED's position target,
MANUAL's idle) are pure functions too; `sitl_mock.sim` wires them to the MAVLink endpoint.
All quantities are ENU: metres, seconds, yaw in radians counter-clockwise from east.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from sitl_mock.geodesy import wrap_pi


@dataclass(frozen=True)
class RoverLimits:
    """What the rover can do: top speed, acceleration, braking deceleration, turn rate."""

    max_speed_mps: float = 2.0
    accel_mps2: float = 1.0
    decel_mps2: float = 2.0
    max_turn_rate_rps: float = math.radians(120.0)
    turn_accel_rps2: float = math.radians(720.0)

    def braking_distance_m(self, speed_mps: float) -> float:
        """Distance travelled from speed_mps to a stop at full deceleration (v^2 / 2a)."""
        return speed_mps * speed_mps / (2.0 * self.decel_mps2)


@dataclass(frozen=True)
class RoverState:
    """Pose (x_m, y_m, yaw_rad) and motion (forward speed_mps, yaw_rate_rps) of the rover."""

    x_m: float
    y_m: float
    yaw_rad: float
    speed_mps: float = 0.0
    yaw_rate_rps: float = 0.0

    @property
    def velocity_mps(self) -> tuple[float, float]:
        """ENU velocity (vx east, vy north) in m/s."""
        return self.speed_mps * math.cos(self.yaw_rad), self.speed_mps * math.sin(self.yaw_rad)


@dataclass(frozen=True)
class Command:
    """Demanded forward speed (m/s, >= 0) and yaw rate (rad/s, counter-clockwise positive)."""

    speed_mps: float = 0.0
    yaw_rate_rps: float = 0.0


STOP = Command(0.0, 0.0)


def _approach(value: float, target: float, up: float, down: float) -> float:
    """Move `value` toward `target` by at most `up` (growing |value|) or `down` (shrinking)."""
    if target > value:
        limit = up if value >= 0 else down
        return min(target, value + limit)
    limit = down if value > 0 else up
    return max(target, value - limit)


def step(state: RoverState, command: Command, dt_s: float, limits: RoverLimits) -> RoverState:
    """Advance the unicycle by dt_s seconds toward `command`, within `limits`.

    Speed is clamped to [0, max_speed_mps] and changes at most accel_mps2 (speeding up) or
    decel_mps2 (braking) per second; yaw rate is clamped to max_turn_rate_rps. The pose is
    integrated with the mean speed and yaw rate over the step.
    """
    if dt_s <= 0:
        return state
    target_v = min(max(command.speed_mps, 0.0), limits.max_speed_mps)
    target_w = max(-limits.max_turn_rate_rps, min(limits.max_turn_rate_rps, command.yaw_rate_rps))
    v = _approach(state.speed_mps, target_v, limits.accel_mps2 * dt_s, limits.decel_mps2 * dt_s)
    w = _approach(state.yaw_rate_rps, target_w, limits.turn_accel_rps2 * dt_s,
                  limits.turn_accel_rps2 * dt_s)
    v_mean = 0.5 * (v + state.speed_mps)
    w_mean = 0.5 * (w + state.yaw_rate_rps)
    yaw_mid = state.yaw_rad + 0.5 * w_mean * dt_s
    return RoverState(x_m=state.x_m + v_mean * math.cos(yaw_mid) * dt_s,
                      y_m=state.y_m + v_mean * math.sin(yaw_mid) * dt_s,
                      yaw_rad=wrap_pi(state.yaw_rad + w_mean * dt_s),
                      speed_mps=v, yaw_rate_rps=w)


def stopped(state: RoverState) -> RoverState:
    """The same pose at rest (what a disarmed or rebooted rover does after braking)."""
    return replace(state, speed_mps=0.0, yaw_rate_rps=0.0)


# ------------------------------------------------------------------------------ controllers
@dataclass(frozen=True)
class NavParams:
    """Tuning of the waypoint follower (ArduPilot-like names in the parameter table).

    wp_radius_m: acceptance radius (WP_RADIUS); cruise_speed_mps: CRUISE_SPEED;
    lookahead_m: minimum pure-pursuit look-ahead; heading_gain: yaw rate per rad of error;
    pivot_angle_rad: heading error above which the rover turns in place (skid steering).
    """

    wp_radius_m: float = 0.3
    cruise_speed_mps: float = 1.0
    lookahead_m: float = 0.6
    heading_gain: float = 2.5
    pivot_angle_rad: float = math.radians(60.0)


def hold_command() -> Command:
    """HOLD: brake to a stop and keep the heading."""
    return STOP


def _steer(state: RoverState, aim_x: float, aim_y: float, speed_mps: float, params: NavParams,
           limits: RoverLimits) -> Command:
    """Yaw-rate command toward the aim point; slow (or pivot) when the heading error is large."""
    bearing = math.atan2(aim_y - state.y_m, aim_x - state.x_m)
    err = wrap_pi(bearing - state.yaw_rad)
    w = max(-limits.max_turn_rate_rps, min(limits.max_turn_rate_rps, params.heading_gain * err))
    if abs(err) > params.pivot_angle_rad:
        return Command(0.0, w)
    return Command(speed_mps * max(0.0, math.cos(err)), w)


def follow_segment(state: RoverState, start_xy: tuple[float, float], wp_xy: tuple[float, float],
                   params: NavParams, limits: RoverLimits, end_speed_mps: float | None = None,
                   speed_mps: float | None = None) -> Command:
    """Pure pursuit along the segment start -> wp: aim at a point one look-ahead down the line.

    `speed_mps` overrides the cruise speed. With `end_speed_mps` the speed is limited so that
    the rover can brake to that speed by the waypoint (0 for the last waypoint of a mission or a
    GUIDED target, a crawl before a sharp turn).
    """
    sx, sy = start_xy
    wx, wy = wp_xy
    dx, dy = wx - sx, wy - sy
    seg_len = math.hypot(dx, dy)
    dist_wp = math.hypot(wx - state.x_m, wy - state.y_m)
    lookahead = max(params.lookahead_m, 0.8 * state.speed_mps)
    if seg_len < 1e-6 or dist_wp <= lookahead:
        aim = (wx, wy)
    else:
        ux, uy = dx / seg_len, dy / seg_len
        along = (state.x_m - sx) * ux + (state.y_m - sy) * uy
        t = min(max(along + lookahead, 0.0), seg_len)
        aim = (sx + ux * t, sy + uy * t)
    v = params.cruise_speed_mps if speed_mps is None else speed_mps
    v = min(v, limits.max_speed_mps)
    if end_speed_mps is not None:
        v = min(v, math.sqrt(end_speed_mps ** 2 + 2.0 * limits.decel_mps2 * 0.8 * dist_wp))
    return _steer(state, aim[0], aim[1], v, params, limits)


def waypoint_reached(state: RoverState, start_xy: tuple[float, float], wp_xy: tuple[float, float],
                     wp_radius_m: float) -> bool:
    """True within wp_radius_m of the waypoint, or once past the line through it perpendicular
    to the segment (ArduPilot's "passed the waypoint" rule, so a dense route is not circled)."""
    wx, wy = wp_xy
    if math.hypot(wx - state.x_m, wy - state.y_m) <= wp_radius_m:
        return True
    dx, dy = wx - start_xy[0], wy - start_xy[1]
    if math.hypot(dx, dy) < 1e-6:
        return False
    return (state.x_m - wx) * dx + (state.y_m - wy) * dy > 0.0
