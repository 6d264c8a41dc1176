"""Python messages for the tests (the nodes publish pre-serialized bytes, ros_transport.bearings_bytes /
proximity_bytes / odometry_bytes): what those bytes must decode to, and a stamp read back in seconds."""
from __future__ import annotations

import numpy as np

from bearing_as_agent import ros_transport as rt


def _new(cls):
    m = cls()
    m.header.frame_id = rt.WORLD_FRAME
    return m


def bearings_msg(i: int, step: int, t: float, neighbor_ids, bearings, msg=None, weights=None,
                 heading: float = 0.0):
    """Bearings of the sensed neighbours (weights None: 1 each) and the heading."""
    from bearing_as_msgs.msg import Bearings

    m = msg if msg is not None else _new(Bearings)
    rt.set_stamp(m.header.stamp, t)
    m.id = int(i)
    m.step = int(step)
    m.neighbor_ids = [int(j) for j in neighbor_ids]
    m.weights = (np.ones(len(neighbor_ids)) if weights is None
                 else np.ascontiguousarray(weights, dtype=np.float64).reshape(-1))
    m.heading = float(heading)
    m.bearings = np.ascontiguousarray(bearings, dtype=np.float64).reshape(-1)
    return m


def proximity_msg(i: int, step: int, t: float, ids, rel_positions, msg=None, rel_velocities=()):
    from bearing_as_msgs.msg import Proximity

    m = msg if msg is not None else _new(Proximity)
    rt.set_stamp(m.header.stamp, t)
    m.id = int(i)
    m.step = int(step)
    m.ids = [int(j) for j in ids]
    m.rel_positions = np.ascontiguousarray(rel_positions, dtype=np.float64).reshape(-1)
    m.rel_velocities = np.ascontiguousarray(rel_velocities, dtype=np.float64).reshape(-1)
    return m


def odometry_msg(i: int, t: float, position, velocity, heading: float = 0.0, yaw_rate: float = 0.0):
    """nav_msgs/Odometry of drone i as ros_transport.odometry_bytes fills it."""
    import math

    from nav_msgs.msg import Odometry

    m = _new(Odometry)
    rt.set_stamp(m.header.stamp, t)
    m.child_frame_id = rt.body_frame(i)
    pose, twist = m.pose.pose, m.twist.twist
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    pose.orientation.z, pose.orientation.w = math.sin(0.5 * heading), math.cos(0.5 * heading)
    twist.linear.x, twist.linear.y, twist.linear.z = (float(v) for v in velocity)
    twist.angular.z = float(yaw_rate)
    return m


def seconds_from_stamp(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)
