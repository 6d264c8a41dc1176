"""Standard visualisation messages of the simulator: PoseArray of positions (orientation: the heading, a
rotation about z), MarkerArray for RViz (true drones as spheres, estimates as small cubes, graph edges as a
line list, and with a limited camera each drone's field of view as a LINE_LIST cone), all in the `world`
frame."""
from __future__ import annotations

import numpy as np

from bearing_as_agent import ros_transport as rt


# Length [m] of the FoV cone drawn when the camera has no range limit.
FOV_DRAW_LENGTH = 1.0
FOV_ARC_SEGMENTS = 8


def yaw_quaternion(psi: float) -> tuple:
    """(x, y, z, w) of the rotation by psi about z."""
    return 0.0, 0.0, float(np.sin(psi / 2.0)), float(np.cos(psi / 2.0))


def pose_array(points: np.ndarray, t: float, psi=None):
    """Poses at `points` (N, 3); orientation the heading psi (N,) about z, identity if None."""
    from geometry_msgs.msg import Pose, PoseArray

    msg = PoseArray(header=rt.header(t))
    for k, q in enumerate(np.asarray(points, dtype=float)):
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = float(q[0]), float(q[1]), float(q[2])
        if psi is None:
            pose.orientation.w = 1.0
        else:
            o = pose.orientation
            o.x, o.y, o.z, o.w = yaw_quaternion(float(psi[k]))
        msg.poses.append(pose)
    return msg


def pose_array_bytes(points: np.ndarray, t: float, psi=None) -> bytes:
    """pose_array(points, t, psi), serialized (ros_cdr.pack_pose_array: the simulator publishes two of these
    at up to 10 Hz, and building N Pose objects costs milliseconds at N = 40); tested equal to pose_array."""
    from bearing_as_agent import ros_cdr

    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    q = [(0.0, 0.0, 0.0, 1.0)] * len(pts) if psi is None else [yaw_quaternion(float(a)) for a in psi]
    sec, nanosec = rt.stamp_parts(t)
    return ros_cdr.pack_pose_array(sec, nanosec, rt.WORLD_FRAME, pts, q)


def fov_segments(p: np.ndarray, psi: np.ndarray, fov: float, length: float) -> np.ndarray:
    """LINE_LIST points (2 per segment) of each drone's horizontal FoV wedge: two edges from the drone at
    psi +- F/2 and an arc of radius `length` between them. (S, 3)."""
    half = np.radians(fov / 2.0)
    ang = np.linspace(-half, half, FOV_ARC_SEGMENTS + 1)
    out = []
    for q, a0 in zip(np.asarray(p, dtype=float), np.asarray(psi, dtype=float)):
        rim = q + length * np.stack([np.cos(a0 + ang), np.sin(a0 + ang), np.zeros_like(ang)], axis=1)
        out += [q, rim[0], q, rim[-1]]
        for k in range(FOV_ARC_SEGMENTS):
            out += [rim[k], rim[k + 1]]
    return np.array(out).reshape(-1, 3)


def _points_marker(ns: str, mid: int, mtype: int, points, scale: float, rgba, t: float):
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker

    m = Marker(header=rt.header(t), ns=ns, id=mid, type=mtype, action=Marker.ADD)
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = float(scale)
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    m.points = [Point(x=float(q[0]), y=float(q[1]), z=float(q[2])) for q in points]
    return m


def markers(p: np.ndarray, p_hat: np.ndarray, edges: np.ndarray, t: float, psi=None, camera=None):
    """The markers above; `camera` (core.sensing.Camera, or None) with fov < 360 adds the FoV wedges at the
    headings psi (drawn to the sensing range, or FOV_DRAW_LENGTH without one)."""
    from visualization_msgs.msg import Marker, MarkerArray

    p = np.asarray(p, dtype=float)
    segs = [p[k] for e in np.asarray(edges) for k in e]
    arr = MarkerArray()
    arr.markers.append(_points_marker("drones", 0, Marker.SPHERE_LIST, p, 0.2, (0.1, 0.4, 1.0, 1.0), t))
    arr.markers.append(_points_marker("estimates", 1, Marker.CUBE_LIST, np.asarray(p_hat, dtype=float), 0.12,
                                      (1.0, 0.5, 0.0, 0.9), t))
    lines = _points_marker("edges", 2, Marker.LINE_LIST, segs, 0.02, (0.6, 0.6, 0.6, 0.8), t)
    arr.markers.append(lines)
    if camera is not None and psi is not None and camera.fov < 360.0:
        length = camera.sensing_range if camera.sensing_range > 0 else FOV_DRAW_LENGTH
        arr.markers.append(_points_marker("fov", 3, Marker.LINE_LIST, fov_segments(p, psi, camera.fov, length),
                                          0.01, (0.2, 0.8, 0.2, 0.6), t))
    return arr
