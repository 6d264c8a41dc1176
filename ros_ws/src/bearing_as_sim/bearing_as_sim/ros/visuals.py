"""Standard visualisation messages of the simulator: PoseArray of positions, MarkerArray for RViz (true
drones as spheres, estimates as small cubes, graph edges as a line list), all in the `world` frame."""
from __future__ import annotations

import numpy as np

from bearing_as_agent import ros_transport as rt


def pose_array(points: np.ndarray, t: float):
    from geometry_msgs.msg import Pose, PoseArray

    msg = PoseArray(header=rt.header(t))
    for q in np.asarray(points, dtype=float):
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = float(q[0]), float(q[1]), float(q[2])
        pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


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


def markers(p: np.ndarray, p_hat: np.ndarray, edges: np.ndarray, t: float):
    from visualization_msgs.msg import Marker, MarkerArray

    p = np.asarray(p, dtype=float)
    segs = [p[k] for e in np.asarray(edges) for k in e]
    arr = MarkerArray()
    arr.markers.append(_points_marker("drones", 0, Marker.SPHERE_LIST, p, 0.2, (0.1, 0.4, 1.0, 1.0), t))
    arr.markers.append(_points_marker("estimates", 1, Marker.CUBE_LIST, np.asarray(p_hat, dtype=float), 0.12,
                                      (1.0, 0.5, 0.0, 0.9), t))
    lines = _points_marker("edges", 2, Marker.LINE_LIST, segs, 0.02, (0.6, 0.6, 0.6, 0.8), t)
    arr.markers.append(lines)
    return arr
