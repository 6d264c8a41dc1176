"""bringup --record: a short lockstep run recorded into a rosbag2 bag (MCAP), read back by two independent
readers (rosbags' AnyReader and mcap + mcap-ros2-support), checked against what was published, then replayed
and animated from the bag alone."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from ros_bringup_helpers import bringup_cmd

TOL = 1e-9
FINALS = ("lambda4_final", "lambda5_final", "estimation_error_final", "formation_error_final", "peak_speed")


def rosidl_rihs01(msgtype: str) -> str:
    """The RIHS01 hash rosidl generated for the type (share/<pkg>/msg/<Name>.json, next to the .msg)."""
    from bearing_as_sim.ros.recorder import msg_dir

    pkg, _, name = msgtype.split("/")
    path = msg_dir(pkg) / f"{name}.json"
    doc = json.loads(path.read_text())
    return next(h["hash_string"] for h in doc["type_hashes"] if h["type_name"] == msgtype)


@pytest.mark.ros
@pytest.mark.timeout(150)
def test_record_replay_animate(ros_env, spawn, tmp_path):
    pytest.importorskip("rosbags")
    pytest.importorskip("mcap_ros2")
    out = tmp_path / "run"
    args = ["--n", 4, "--graph", "cycle", "--mode", "lockstep", "--duration", 1.0, "--seed", 2, "--rounds", 2,
            "--record-every", 10, "--record"]
    p = spawn(bringup_cmd(out, *args), env=ros_env, name="rec")
    assert p.wait(timeout=120) == 0, p.stderr_text()
    summary = json.loads((out / "summary.json").read_text())
    bag = out / "bag"
    assert sorted(f.name for f in bag.iterdir()) == ["bag.mcap", "metadata.yaml"]
    assert summary["recording"]["error"] == ""

    # lossless: every topic's recorded count equals the publishers' own count (reliable and best effort)
    rec = summary["record"]
    assert len(rec) == 4 * 7 + 5
    for topic, c in rec.items():
        assert c["published"] is not None and c["published"] > 0, topic
        assert c["recorded"] == c["published"], (topic, c)
    assert rec["/drone_0/bearings"]["published"] == 101  # steps 0..T
    assert rec["/drone_0/cmd_vel"]["published"] == 101  # a TwistStamped at every step
    assert rec["/drone_3/odom"]["published"] == 101     # an Odometry at every step

    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    types = {}
    for entry in meta["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        types[tm["name"]] = tm["type"]
        assert entry["message_count"] == rec[tm["name"]]["recorded"]
        assert tm["type_description_hash"] == rosidl_rihs01(tm["type"]), tm["name"]
        assert tm["offered_qos_profiles"], tm["name"]
    assert types["/drone_1/cmd_vel"] == "geometry_msgs/msg/TwistStamped"
    assert types["/drone_1/odom"] == "nav_msgs/msg/Odometry"
    qos = {e["topic_metadata"]["name"]: e["topic_metadata"]["offered_qos_profiles"][0]
           for e in meta["topics_with_message_count"]}
    assert qos["/drone_0/bearings"]["reliability"] == "reliable"
    assert qos["/drone_0/cmd_vel"]["reliability"] == "best_effort"

    # reader 1: rosbags
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == "/sim/metrics"]
        m1 = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
        conns = [c for c in reader.connections if c.topic == "/drone_2/cmd_vel"]
        cmd = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
        conns = [c for c in reader.connections if c.topic == "/drone_2/odom"]
        odom = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages(connections=conns)]
    # reader 2: mcap + mcap-ros2-support (its own CDR decoder, from the schemas stored in the file)
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(bag / "bag.mcap", "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        m2 = [m for _, _, _, m in reader.iter_decoded_messages(topics=["/sim/metrics"])]
    series = np.load(out / "series.npz")
    assert len(m1) == len(m2) == series["t"].size == 11
    for msgs in (m1, m2):
        t = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in msgs])
        np.testing.assert_allclose(t, series["t"], rtol=0, atol=1e-9)
        for key in ("lambda4", "lambda5", "estimation_error", "formation_error"):
            np.testing.assert_array_equal([getattr(m, key) for m in msgs], series[key], err_msg=key)
        assert [int(m.step) for m in msgs] == list(range(0, 101, 10))
        assert msgs[-1].peak_speed == summary["peak_speed"]
    assert all(c.header.frame_id == "world" and c.twist.angular.z == 0.0 for c in cmd)
    assert max(abs(c.twist.linear.x) for c in cmd) > 0
    # the odometry is what the drone flew: with the integrator, the velocity of step t is the command of
    # step t-1 (0 at rest at t = 0), and the pose at T is the simulator's final position
    def xyz(v):
        return [v.x, v.y, v.z]

    assert len(odom) == len(cmd) == 101
    assert all(o.header.frame_id == "world" and o.child_frame_id == "drone_2" for o in odom)
    order = sorted(range(101), key=lambda k: odom[k].header.stamp.sec * 10**9 + odom[k].header.stamp.nanosec)
    odom = [odom[k] for k in order]
    cmd = sorted(cmd, key=lambda c: c.header.stamp.sec * 10**9 + c.header.stamp.nanosec)
    assert xyz(odom[0].twist.twist.linear) == [0.0, 0.0, 0.0]
    for k in range(1, 101):
        assert xyz(odom[k].twist.twist.linear) == xyz(cmd[k - 1].twist.linear), k
    assert xyz(odom[-1].pose.pose.position) == summary["p_final"][2]

    env = dict(ros_env)
    # replay: the live summary's numbers from the bag alone
    r = subprocess.run([sys.executable, "-m", "bearing_as_sim.replay", str(bag), "--out", str(tmp_path / "rp")],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    rp = json.loads((tmp_path / "rp" / "summary.json").read_text())
    assert rp["steps"] == summary["steps"] == 100
    for key in FINALS:
        assert abs(rp[key] - summary[key]) <= TOL * max(1.0, abs(summary[key])), key
    assert (tmp_path / "rp" / "run.png").stat().st_size > 1000

    # animate from the run folder (the real command) and from the bag (in this process: the same code, without
    # a second start-up of matplotlib)
    r = subprocess.run([sys.executable, "-m", "bearing_as_sim.animate", str(out), "--out",
                        str(tmp_path / "a.gif"), "--fps", "5", "--quiet"],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    from bearing_as_sim.cli import animate

    assert animate.main([str(bag), "--out", str(tmp_path / "b.gif"), "--fps", "5", "--quiet"]) == 0
    for name in ("a.gif", "b.gif"):
        assert (tmp_path / name).read_bytes()[:6] == b"GIF89a"

    # a truncated bag: one line, exit 2, how far it can be read
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "metadata.yaml").write_text((bag / "metadata.yaml").read_text())
    data = (bag / "bag.mcap").read_bytes()
    (cut / "bag.mcap").write_bytes(data[: len(data) // 2])
    for cmd_ in (["replay", str(cut), "--out", str(tmp_path / "x")], ["animate", str(cut), "--out",
                                                                     str(tmp_path / "x.gif")]):
        r = subprocess.run([sys.executable, "-m", f"bearing_as_sim.{cmd_[0]}", *cmd_[1:]], env=env,
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "truncated" in r.stderr, r.stderr

    # --record into the (now non-empty) bag directory: refused before anything starts, nothing touched
    before = (bag / "bag.mcap").stat().st_mtime_ns
    r = subprocess.run(bringup_cmd(out, *args[:-1], "--record", str(bag)), env=env, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "not empty" in r.stderr and r.stderr.count("\n") == 1, r.stderr
    assert (bag / "bag.mcap").stat().st_mtime_ns == before
    assert Path(out / "summary.json").exists()
