"""The sensing framework in a bringup's files (docs/recording.md): the sensing_edges / sensing_rigid series, their
means in summary.json (sensing_edges_mean, rigid_fraction), the run.png panel, the headings and camera in
trajectory.npz, and the animation's FoV wedges."""
import json

import numpy as np
import pytest

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.cli import animate, bringup
from bearing_as_sim.engines.record import Recorder
from bearing_as_sim.engines.world import World
from bearing_as_sim.ros.results import Results, sim_result


def _inproc(out, *flags):
    assert bringup.main(["--transport", "inproc", "--n", "5", "--out", str(out), *flags]) == 0
    s = json.loads((out / "summary.json").read_text())
    with np.load(out / "series.npz") as z:
        series = {k: z[k] for k in z.files}
    return s, series


def _png_width(path):
    from PIL import Image

    with Image.open(path) as im:
        return im.size[0]


def test_limited_camera_summary_series_and_panel(tmp_path):
    s, series = _inproc(tmp_path / "o", "--fov", "120", "--sensing-range", "5", "--duration", "2")
    m = len(make_graph("cycle", 5).edges)
    assert 0 < s["sensing_edges_mean"] <= m and 0.0 <= s["rigid_fraction"] <= 1.0
    assert s["sensing_edges_mean"] == pytest.approx(float(np.mean(series["sensing_edges"])), abs=1e-12)
    assert s["rigid_fraction"] == pytest.approx(float(np.mean(series["sensing_rigid"])), abs=1e-12)
    assert np.all(np.isin(series["sensing_rigid"], (0.0, 1.0))) and series["sensing_edges"].size == series["t"].size
    assert _png_width(tmp_path / "o" / "run.png") == 1750   # five panels (the sensing edges added)


def test_default_sensor_sees_every_edge(tmp_path):
    s, series = _inproc(tmp_path / "o", "--graph", "rbr", "--duration", "0.5")
    assert s["sensing_edges_mean"] == len(make_graph("rbr", 5).edges)
    assert s["rigid_fraction"] == 1.0                      # rbr is IBR at the (generic) true positions
    assert "sensing_edges" not in series                   # inproc keeps the default path's series as they were
    assert _png_width(tmp_path / "o" / "run.png") == 1400  # no sensing panel
    s, _ = _inproc(tmp_path / "c", "--graph", "cycle", "--duration", "0.5")
    assert s["sensing_edges_mean"] == 5 and s["rigid_fraction"] == 0.0   # a 5-cycle is not IBR in 3-D


def _ros_free_run(out, fov=120.0, sensing_range=5.0):
    """A simulator-node result written by Results from a World whose cameras turn (omega = 0.8 rad/s)."""
    g = make_graph("cycle", 5)
    P = Params(n=5, duration=1.0, fov=fov, sensing_range=sensing_range)
    w = World(g, P, 0)
    res = Results(Recorder(5, 10, w.sensing), P.steps, P.dt)
    seen = []
    for t in range(P.steps + 1):
        m = res.step(t, np.zeros((5, 3)), w, w.p_hat0, np.zeros(5))
        if m is not None:
            seen.append((w.psi.copy(), m["sensing_edges"], m["sensing_rigid"]))
        if t < P.steps:
            w.step(np.tile([0.5, 0.0, 0.0], (5, 1)), np.full(5, 0.8))
    final = res.final(w, w.p_hat0)
    res.write(str(out), {"status": "completed", "sensing_edges_mean": final["sensing_edges_mean"],
                         "rigid_fraction": final["rigid_fraction"]})
    (out / "summary.json").write_text(json.dumps({"edges": g.edge_list()}))
    return seen, final


def test_default_sensor_series_keep_the_inproc_layout(tmp_path):
    """Without the sensing model series.npz holds the keys of the in-process backend (no sensing series), and
    the summary means are still computed from the recorded framework."""
    _, final = _ros_free_run(tmp_path, fov=360.0, sensing_range=0.0)
    with np.load(tmp_path / "series.npz") as z:
        assert "sensing_edges" not in z.files and "lambda4" in z.files
    assert final["sensing_edges_mean"] == 5.0 and final["rigid_fraction"] == 0.0


def test_results_record_headings_camera_and_sensing_series(tmp_path):
    seen, final = _ros_free_run(tmp_path)
    with np.load(tmp_path / "trajectory.npz") as z:
        assert float(z["fov"]) == 120.0 and float(z["sensing_range"]) == 5.0
        np.testing.assert_allclose(z["psi"], np.array([s[0] for s in seen]), atol=1e-6)
        assert np.ptp(z["psi"][:, 0]) > 0.5                 # the headings turned and were recorded
    with np.load(tmp_path / "series.npz") as z:
        assert list(z["sensing_edges"]) == [s[1] for s in seen]
        assert list(z["sensing_rigid"]) == [float(s[2]) for s in seen]
    assert final["sensing_edges_mean"] == np.mean([s[1] for s in seen])
    keys = sim_result(run={}, step=50, steps_total=50, dt=0.02, wall=1.0, final=final, rejected=[0] * 5,
                      missed=[0] * 5, missed_steps=[], latency_s=[], tick_late_s=[], sim_overruns=0,
                      lambda4_hat=[0.0] * 5, odometry_missing=[0] * 5)
    for key in ("sensing_edges_mean", "rigid_fraction"):
        assert keys[key] == final[key], key


def test_wedge_outline_and_the_marker_camera():
    q, psi = np.array([1.0, 2.0, 3.0]), 0.7
    w = animate.wedge(q, psi, 120.0, 2.0)
    assert np.allclose(w[0], q[:2]) and np.allclose(w[-1], q[:2])
    rel = w[1:-1] - q[:2]
    assert np.allclose(np.linalg.norm(rel, axis=1), 2.0)
    ang = np.arctan2(rel[:, 1], rel[:, 0]) - psi
    assert np.isclose(ang.min(), -np.pi / 3) and np.isclose(ang.max(), np.pi / 3)
    from bearing_as_sim.ros.visuals import fov_segments

    for fov in (60.0, 120.0, 270.0):   # the bag's wedge marker gives back the camera it was drawn with
        pts = fov_segments(q[None], np.array([psi]), fov, 3.0)
        assert np.allclose(animate.wedge_camera(pts[:4]), (fov, 3.0))


def test_animation_of_a_limited_camera_run_draws_the_wedges(tmp_path):
    _ros_free_run(tmp_path)
    track = animate.load_track(str(tmp_path))
    assert track.cameras and track.fov == 120.0 and track.psi.shape == track.p.shape[:2]
    scene = animate.Scene(track)
    try:
        assert len(scene.wedges2) == len(scene.heads3) == 5
        with_cams = scene.frame(0.5)
    finally:
        scene.close()
    track.psi = None                                        # the same run without its cameras
    scene = animate.Scene(track)
    try:
        assert not scene.wedges2 and not scene.heads3
        assert not np.array_equal(with_cams, scene.frame(0.5))
    finally:
        scene.close()
    r = animate.animate(str(tmp_path), str(tmp_path / "a.gif"), fps=5.0, progress=False)
    assert r["frames"] == 6 and (tmp_path / "a.gif").stat().st_size > 1000


def test_bag_track_reads_headings_and_camera(monkeypatch):
    """From a bag: the headings are the yaw of /sim/ground_truth, the camera the angle and length of the `fov`
    marker (the simulator node's messages, built by ros.visuals; the bag reader replaced by a list)."""
    from bearing_as_agent.core.sensing import Camera
    from bearing_as_sim.cli import bag as bag_io
    from bearing_as_sim.ros import visuals

    rng = np.random.default_rng(0)
    g = make_graph("cycle", 4)
    rows = []
    for t in (0.0, 0.1, 0.2):
        p, psi = rng.normal(size=(4, 3)), rng.uniform(-np.pi, np.pi, 4)
        rows.append((t, p, psi))
    data = {"/sim/markers": [(0, visuals.markers(p, p, g.edges, t, psi=psi, camera=Camera(90.0, 4.0)))
                             for t, p, psi in rows],
            "/sim/ground_truth": [(0, visuals.pose_array(p, t, psi)) for t, p, psi in rows],
            bag_io.METRICS: []}
    monkeypatch.setattr(bag_io, "read_bag", lambda bag, topics: {k: data[k] for k in topics})
    track = animate.track_from_bag("unused")
    assert track.cameras and np.isclose(track.fov, 90.0) and np.isclose(track.reach, 4.0)
    np.testing.assert_allclose(np.angle(np.exp(1j * (track.psi - np.array([r[2] for r in rows])))), 0.0,
                               atol=1e-9)
