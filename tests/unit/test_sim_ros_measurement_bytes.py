"""The simulator node's fast path -- World.measurement_lists, serialized by ros_cdr.pack_* -- gives the bytes of
the plain path (World.measurements -> measurement_arrays -> ros_cdr.encode_*), byte for byte, for the paper's
sensor, the limited camera (a subset of the neighbours, weights, headings) and the lag vehicle (relative
velocities); the PoseArrays it publishes as bytes read back as visuals.pose_array's messages."""
import numpy as np
import pytest

from bearing_as_agent import ros_cdr
from bearing_as_agent import ros_transport as rt
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.engines.world import World


@pytest.mark.parametrize("fields", [{}, {"fov": 120.0, "sensing_range": 5.0}, {"vehicle": "lag"}])
def test_fast_measurement_bytes_equal_the_plain_ones(fields):
    n = 12
    world = World(make_graph("rigid", n), Params(n=n, dt=0.02, duration=1.0, **fields), 3)
    rng = np.random.default_rng(0)
    for step in range(4):
        t = step * 0.02
        sec, nsec = rt.stamp_parts(t)
        for i in range(n):
            ids, b, pids, prel, prel_v, w, psi = rt.measurement_arrays(world.measurements(i))
            plain = (ros_cdr.encode_bearings(sec, nsec, rt.WORLD_FRAME, i, step, list(ids), b, w, psi),
                     ros_cdr.encode_proximity(sec, nsec, rt.WORLD_FRAME, i, step, list(pids), prel,
                                              () if prel_v is None else prel_v))
            ids, b, pids, prel, prel_v, w, psi = world.measurement_lists(i)
            fast = (rt.bearings_bytes(i, step, t, ids, b, w, psi), rt.proximity_bytes(i, step, t, pids, prel, prel_v))
            assert fast == plain, (fields, step, i)
        world.step(rng.normal(scale=0.3, size=(n, 3)), rng.normal(scale=0.2, size=n) if fields.get("fov") else None)
    if "vehicle" in fields:
        assert any(len(world.measurement_lists(i)[4]) for i in range(n))   # relative velocities were sent


def test_pose_array_bytes_read_back_as_the_message():
    from geometry_msgs.msg import PoseArray
    from rclpy.serialization import deserialize_message

    from bearing_as_sim.ros import visuals

    rng = np.random.default_rng(1)
    for n in (0, 1, 7, 40):
        p, psi = rng.normal(size=(n, 3)), rng.uniform(-3, 3, n)
        for heading in (None, psi):
            raw = visuals.pose_array_bytes(p, 1.23, heading)
            assert deserialize_message(raw, PoseArray) == visuals.pose_array(p, 1.23, heading), (n, heading is None)
