"""The ROS-free bag writer of `bringup --record` (bearing_as_sim.ros.recorder): types, hashes, refusal of a
non-empty directory, and a disk that fills up (injected ENOSPC): the bag is closed and stays readable."""
from __future__ import annotations

import errno
import json

import pytest

rosbags = pytest.importorskip("rosbags")

from bearing_as_sim.ros import recorder as rec  # noqa: E402

QOS = {"history": "keep_last", "depth": 100, "reliability": "reliable", "durability": "volatile"}


def clock_cdr(sec: int, nanosec: int) -> bytes:
    """rosgraph_msgs/Clock serialized by the store (little-endian CDR), as a publisher would send it."""
    store = rec.typestore()
    Clock = store.types["rosgraph_msgs/msg/Clock"]
    Time = store.types["builtin_interfaces/msg/Time"]
    return bytes(store.serialize_cdr(Clock(clock=Time(sec=sec, nanosec=nanosec)), "rosgraph_msgs/msg/Clock"))


def test_typestore_hashes_equal_rosidl():
    store = rec.typestore()
    for msgtype in ("bearing_as_msgs/msg/Metrics", "bearing_as_msgs/msg/StepDone", "geometry_msgs/msg/TwistStamped"):
        pkg, _, name = msgtype.split("/")
        doc = json.loads((rec.msg_dir(pkg) / f"{name}.json").read_text())
        want = next(h["hash_string"] for h in doc["type_hashes"] if h["type_name"] == msgtype)
        assert store.hash_rihs01(msgtype) == want


def test_refuses_non_empty_directory(tmp_path):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "x").write_text("keep me")
    with pytest.raises(rec.RecordError, match="not empty"):
        rec.BagWriter(str(tmp_path / "bag"))
    assert (tmp_path / "bag" / "x").read_text() == "keep me"


def test_enospc_closes_a_readable_bag(tmp_path, monkeypatch):
    from rosbags.highlevel import AnyReader

    w = rec.BagWriter(str(tmp_path / "bag"), min_free_mb=0)
    w.add("/clock", "rosgraph_msgs/msg/Clock", [QOS])
    for k in range(5):
        assert w.write("/clock", 1000 + k, clock_cdr(k, 0))
    real = w.writer.write

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(w.writer, "write", full)
    assert not w.write("/clock", 2000, clock_cdr(9, 0))
    assert "disk full" in w.error
    monkeypatch.setattr(w.writer, "write", real)
    assert not w.write("/clock", 3000, clock_cdr(10, 0))  # stopped for good
    w.close()
    with AnyReader([tmp_path / "bag"]) as reader:
        got = [reader.deserialize(raw, c.msgtype).clock.sec for c, _, raw in reader.messages()]
    assert got == [0, 1, 2, 3, 4]
    assert w.counts == {"/clock": 5}


def test_low_free_space_stops_before_writing(tmp_path, monkeypatch):
    w = rec.BagWriter(str(tmp_path / "bag"), min_free_mb=10)
    w.add("/clock", "rosgraph_msgs/msg/Clock", [QOS])
    monkeypatch.setattr(w, "free_bytes", lambda: 5_000_000)
    assert not w.write("/clock", 1, clock_cdr(0, 0))
    assert "below --record-min-free-mb 10" in w.error
    w.close()
    assert (tmp_path / "bag" / "metadata.yaml").exists()


def test_parse_topics():
    assert rec.parse_topics("sim/metrics, /clock") == ["/sim/metrics", "/clock"]
    with pytest.raises(rec.RecordError):
        rec.parse_topics(" , ")
    assert len(rec.run_topics(3)) == 3 * 7 + 5
