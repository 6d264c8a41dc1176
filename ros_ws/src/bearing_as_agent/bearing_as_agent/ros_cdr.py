"""Hand decoders of the serialized (CDR) form of the hot-path messages: Bearings, Proximity,
NeighborState, StepDone, nav_msgs/Odometry and StepBatch (several drones' messages of a step in one).

Why: turning a received message into a rosidl Python object costs 60-80 us in rclpy (measured:
`deserialize_message` of a Bearings 78 us, of a NeighborState 59 us), and an agent receives 4 messages per step,
the simulator N. Subscribing with `raw=True` and reading the few numbers with struct/numpy costs ~5-10 us.
tests/unit/test_agent_ros_cdr.py checks every decoder against rclpy's own deserialization on random messages
(sequence lengths and frame ids of every alignment).

Format (what rmw_fastrtps_cpp writes): a 4-byte encapsulation header (0x00 0x01 = plain CDR, little endian;
0x00 0x00 = big endian), then the fields in order, each aligned to its own size (8 for 64-bit numbers)
relative to the end of the header; strings and sequences are a uint32 length followed by the elements.
A malformed buffer raises ValueError (the receiver rejects and counts it).
"""
from __future__ import annotations

import struct
from types import SimpleNamespace

import numpy as np

_HDR = 4


class _Reader:
    __slots__ = ("buf", "pos", "end", "le")

    def __init__(self, buf: bytes):
        if len(buf) < _HDR + 12 or buf[0] != 0 or buf[1] not in (0, 1):
            raise ValueError("not a plain-CDR message")
        self.buf, self.pos, self.le = buf, _HDR, buf[1] == 1

    def _align(self, n: int) -> None:
        r = (self.pos - _HDR) % n
        if r:
            self.pos += n - r

    def _take(self, fmt: str, size: int):
        self._align(size)
        p = self.pos
        self.pos = p + size
        if self.pos > len(self.buf):
            raise ValueError("message truncated")
        return struct.unpack_from(("<" if self.le else ">") + fmt, self.buf, p)[0]

    def u8(self) -> int:
        return self._take("B", 1)

    def u32(self) -> int:
        return self._take("I", 4)

    def i32(self) -> int:
        return self._take("i", 4)

    def u64(self) -> int:
        return self._take("Q", 8)

    def f64(self) -> float:
        return self._take("d", 8)

    def string(self) -> str:
        n = self.u32()
        p = self.pos
        self.pos = p + n
        if n == 0 or self.pos > len(self.buf):
            raise ValueError("bad string")
        return self.buf[p:p + n - 1].decode("utf-8", errors="replace")

    def f64_array(self, n: int) -> np.ndarray:
        if n:
            self._align(8)
        p = self.pos
        self.pos = p + 8 * n
        if self.pos > len(self.buf):
            raise ValueError("message truncated")
        return np.frombuffer(self.buf, dtype="<f8" if self.le else ">f8", count=n, offset=p).astype(np.float64)

    def f64_seq(self) -> np.ndarray:
        n = self.u32()
        if n > (len(self.buf) - self.pos) // 8:
            raise ValueError("sequence longer than the message")
        return self.f64_array(n)

    def u32_seq(self) -> list:
        n = self.u32()
        if n > (len(self.buf) - self.pos) // 4:
            raise ValueError("sequence longer than the message")
        p = self.pos
        self.pos = p + 4 * n
        return list(struct.unpack_from(("<" if self.le else ">") + f"{n}I", self.buf, p))

    def u8_seq(self) -> bytes:
        n = self.u32()
        p = self.pos
        self.pos = p + n
        if self.pos > len(self.buf):
            raise ValueError("sequence longer than the message")
        return bytes(self.buf[p:p + n])

    def header(self) -> SimpleNamespace:
        sec, nanosec = self.i32(), self.u32()
        return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec), frame_id=self.string())


def _bytes(raw) -> bytes:
    return raw if isinstance(raw, (bytes, bytearray)) else bytes(raw)


# --- fast paths (little endian, the only byte order rmw_fastrtps writes here): arithmetic offsets, one
# unpack per group of fields; anything unusual falls back to the general _Reader above.
_U32 = struct.Struct("<I")
_Q = struct.Struct("<Q")
_F8 = np.dtype("<f8")


def _al(p: int, n: int) -> int:
    return p + (-(p - _HDR)) % n


def _fast_header(buf: bytes):
    """(header, position after it) or raise ValueError."""
    if len(buf) < 20 or buf[0] != 0 or buf[1] != 1:
        raise ValueError("not little-endian plain CDR")
    sec, nanosec, n = struct.unpack_from("<iII", buf, 4)
    p = 16 + n
    if n == 0 or p > len(buf):
        raise ValueError("bad header")
    frame = buf[16:p - 1].decode("utf-8", errors="replace")
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec), frame_id=frame), p


def _f8(buf: bytes, p: int, n: int) -> tuple:
    """n float64 at the 8-aligned position >= p -> (tuple of floats, position after). A tuple, not an array:
    the receivers iterate and sum these few numbers in Python (messages.Inbox.reason: ~3x cheaper on a tuple
    than on a numpy array's scalars), and the in-process network hands the Agent tuples too."""
    if not n:
        return (), p
    p = _al(p, 8)
    q = p + 8 * n
    if q > len(buf):
        raise ValueError("message truncated")
    return struct.unpack_from(f"<{n}d", buf, p), q


def _u32(buf: bytes, p: int) -> tuple:
    p = _al(p, 4)
    if p + 4 > len(buf):
        raise ValueError("message truncated")
    return _U32.unpack_from(buf, p)[0], p + 4


def _seq_len(buf: bytes, p: int, elem: int) -> tuple:
    n, p = _u32(buf, p)
    if n > (len(buf) - p) // elem:
        raise ValueError("sequence longer than the message")
    return n, p


def _u32_seq(buf: bytes, p: int) -> tuple:
    """A sequence<uint32> at p -> (list, position after)."""
    n, p = _seq_len(buf, p, 4)
    return list(struct.unpack_from(f"<{n}I", buf, p)), p + 4 * n


def _f8_seq(buf: bytes, p: int) -> tuple:
    """A sequence<float64> at p -> (tuple, position after)."""
    n, p = _seq_len(buf, p, 8)
    return _f8(buf, p, n)


# uint32 id, uint64 step and the length of the uint32 sequence after them (what Bearings and Proximity begin
# with after the header), by where id falls on the 8-byte grid: one unpack instead of three
_ID_STEP_LEN = {0: struct.Struct("<I4xQI"), 4: struct.Struct("<IQI")}


def _head_ids(buf: bytes) -> tuple:
    """Header, id, step and the uint32 sequence of a Bearings or Proximity -> (header, id, step, ids, position
    after the sequence)."""
    h, p = _fast_header(buf)
    p = _al(p, 4)
    s = _ID_STEP_LEN[(p - _HDR) % 8]
    if p + s.size > len(buf):
        raise ValueError("message truncated")
    i, step, k = s.unpack_from(buf, p)
    p += s.size
    if k > (len(buf) - p) // 4:
        raise ValueError("sequence longer than the message")
    return h, i, step, list(struct.unpack_from(f"<{k}I", buf, p)), p + 4 * k


def bearings(raw) -> SimpleNamespace:
    buf = _bytes(raw)
    h, i, step, ids, p = _head_ids(buf)
    b, p = _f8_seq(buf, p)
    w, p = _f8_seq(buf, p)
    psi, p = _f8(buf, p, 1)
    return SimpleNamespace(header=h, id=i, step=step, neighbor_ids=ids, bearings=b, weights=w, heading=psi[0])


def proximity(raw) -> SimpleNamespace:
    buf = _bytes(raw)
    h, i, step, ids, p = _head_ids(buf)
    rel, p = _f8_seq(buf, p)
    rel_v, p = _f8_seq(buf, p)
    return SimpleNamespace(header=h, id=i, step=step, ids=ids, rel_positions=rel, rel_velocities=rel_v)


# nav_msgs/Odometry after its two strings: pose (position 3, orientation 4, covariance 36), twist (linear 3,
# angular 3, covariance 36), all float64.
_ODOM_F8 = 3 + 4 + 36 + 3 + 3 + 36


def _string(buf: bytes, p: int) -> tuple:
    n, p = _u32(buf, p)
    q = p + n
    if n == 0 or q > len(buf):
        raise ValueError("bad string")
    return buf[p:q - 1].decode("utf-8", errors="replace"), q


def _vec(f: np.ndarray, k: int, names: str = "xyz") -> SimpleNamespace:
    return SimpleNamespace(**{c: float(f[k + n]) for n, c in enumerate(names)})


def _odometry(h, child: str, f: np.ndarray) -> SimpleNamespace:
    """The field names of the rosidl message (pose.pose.position.x, ...); the covariances are not read."""
    pose = SimpleNamespace(position=_vec(f, 0), orientation=_vec(f, 3, "xyzw"))
    twist = SimpleNamespace(linear=_vec(f, 43), angular=_vec(f, 46))
    return SimpleNamespace(header=h, child_frame_id=child, pose=SimpleNamespace(pose=pose),
                           twist=SimpleNamespace(twist=twist))


# the 13 numbers read: position, orientation, (the pose's covariance skipped), linear, angular
_ODOM_READ = struct.Struct("<7d288x6d")


def odometry(raw) -> SimpleNamespace:
    """nav_msgs/Odometry: header, child_frame_id, pose.pose (position, orientation) and twist.twist (linear,
    angular)."""
    buf = _bytes(raw)
    h, p = _fast_header(buf)
    child, p = _string(buf, p)
    p = _al(p, 8)
    if p + 8 * _ODOM_F8 > len(buf):
        raise ValueError("message truncated")
    px, py, pz, qx, qy, qz, qw, lx, ly, lz, ax, ay, az = _ODOM_READ.unpack_from(buf, p)
    pose = SimpleNamespace(position=SimpleNamespace(x=px, y=py, z=pz),
                           orientation=SimpleNamespace(x=qx, y=qy, z=qz, w=qw))
    twist = SimpleNamespace(linear=SimpleNamespace(x=lx, y=ly, z=lz), angular=SimpleNamespace(x=ax, y=ay, z=az))
    return SimpleNamespace(header=h, child_frame_id=child, pose=SimpleNamespace(pose=pose),
                           twist=SimpleNamespace(twist=twist))


# --- encoders (the simulator publishes its measurements pre-serialized: rclpy's conversion of a Python
# message to its C form costs more than building the same bytes here; measured in docs/performance.md).
# The bytes equal rclpy.serialization.serialize_message of the same message (tests/unit/test_agent_ros_cdr.py).
def _pad(out: bytearray, n: int) -> None:
    out += bytes((-(len(out) - _HDR)) % n)


def _encode_head(sec: int, nanosec: int, frame: str, i: int, step: int, ids) -> bytearray:
    """Encapsulation, Header, uint32 id, uint64 step and a sequence<uint32> (what Bearings and Proximity
    begin with)."""
    f = frame.encode("utf-8") + b"\0"
    out = bytearray(b"\x00\x01\x00\x00")
    out += struct.pack("<iII", sec, nanosec, len(f))
    out += f
    _pad(out, 4)
    out += _U32.pack(i)
    _pad(out, 8)
    out += _Q.pack(step)
    out += struct.pack(f"<I{len(ids)}I", len(ids), *ids)  # 4-aligned after the uint64
    return out


def _encode_f8(out: bytearray, values, sequence: bool) -> None:
    a = np.ascontiguousarray(values, dtype=_F8).reshape(-1)
    if sequence:
        _pad(out, 4)
        out += _U32.pack(a.size)
    if a.size:
        _pad(out, 8)
        out += a.tobytes()


def encode_bearings(sec: int, nanosec: int, frame: str, i: int, step: int, neighbor_ids, bearings,
                    weights=(), heading: float = 0.0) -> bytes:
    out = _encode_head(sec, nanosec, frame, i, step, neighbor_ids)
    _encode_f8(out, bearings, True)
    _encode_f8(out, weights, True)
    _encode_f8(out, [heading], False)
    return bytes(out)


def encode_proximity(sec: int, nanosec: int, frame: str, i: int, step: int, ids, rel_positions,
                     rel_velocities=()) -> bytes:
    out = _encode_head(sec, nanosec, frame, i, step, ids)
    _encode_f8(out, rel_positions, True)
    _encode_f8(out, rel_velocities, True)
    return bytes(out)


def encode_odometry(sec: int, nanosec: int, frame: str, child: str, position, orientation, linear,
                    angular) -> bytes:
    """nav_msgs/Odometry with zero covariances (the simulator's odometry is exact)."""
    f = frame.encode("utf-8") + b"\0"
    c = child.encode("utf-8") + b"\0"
    out = bytearray(b"\x00\x01\x00\x00")
    out += struct.pack("<iII", sec, nanosec, len(f))
    out += f
    _pad(out, 4)
    out += _U32.pack(len(c))
    out += c
    values = np.zeros(_ODOM_F8)
    values[0:3], values[3:7], values[43:46], values[46:49] = position, orientation, linear, angular
    _encode_f8(out, values, False)
    return bytes(out)


# --- fast encoders: one struct.pack per message, from a format built once per layout (the sequence lengths
# and the frame id) and cached. The same bytes as the encoders above (which append field by field and stay as
# the plain form beside these), tested byte for byte in tests/unit/test_agent_ros_cdr_encode.py. Why: the
# simulator publishes 3N messages per step and an agent 3, and the plain form's dozen small appends, numpy
# conversions and pads cost more than rclpy's publish of the bytes (measured in docs/performance.md).
_ENCAP = b"\x00\x01\x00\x00"
_PACKERS: dict = {}


def _packer(key, items) -> struct.Struct:
    """The Struct of a message whose fields `items()` are (struct code, count, alignment) in order, positions
    relative to the end of the encapsulation (CDR's origin); an empty float64 sequence's elements take no
    alignment (what _encode_f8 writes and rclpy reads); code "x" is n zero bytes (a zero covariance).
    Cached under `key`; `items` is called only when the key is new (building the list at every message cost
    more than the rest of the lookup)."""
    s = _PACKERS.get(key)
    if s is None:
        fmt, pos = ["<"], 0
        for code, n, size in items():
            if n == 0:
                continue
            pad = (-pos) % size
            if pad:
                fmt.append(f"{pad}x")
            fmt.append(f"{n}{code}")
            pos += pad + (n if code in "sx" else n * size)
        s = _PACKERS[key] = struct.Struct("".join(fmt))
    return s


def _head_items(frame_len: int) -> list:
    return [("i", 1, 4), ("I", 1, 4), ("I", 1, 4), ("s", frame_len, 1)]


_FRAMES: dict = {}


def _frame(frame: str) -> bytes:
    """A frame id as CDR string bytes (NUL-terminated), cached: a run has a few dozen."""
    f = _FRAMES.get(frame)
    if f is None:
        f = _FRAMES[frame] = frame.encode("utf-8") + b"\0"
    return f


def _flat(v):
    """A numpy array, or a list of rows (K lists of 3), as a flat list of floats (unpacking a list into pack is
    ~3x cheaper than an array's scalars); a flat sequence as given."""
    if isinstance(v, np.ndarray):
        return v.ravel().tolist()
    if v and isinstance(v[0], (list, tuple)):
        return [c for row in v for c in row]
    return v


def pack_neighbor_state(sec: int, nanosec: int, frame: str, sender: int, step: int, rnd: int, p_hat, x,
                        consensus, heading: float, seen_ids=(), seen_weights=(), seen_bearings=()) -> bytes:
    """bearing_as_msgs/NeighborState, serialized (fields in the order of the .msg)."""
    f = _frame(frame)
    nx, nc, ns, nw, nb = len(x), len(consensus), len(seen_ids), len(seen_weights), len(seen_bearings)
    s = _packer(("NeighborState", len(f), nx, nc, ns, nw, nb), lambda: _head_items(len(f)) + [
        ("I", 1, 4), ("Q", 1, 8), ("I", 1, 4), ("d", 3, 8), ("I", 1, 4), ("d", nx, 8), ("I", 1, 4), ("d", nc, 8),
        ("d", 1, 8), ("I", 1, 4), ("I", ns, 4), ("I", 1, 4), ("d", nw, 8), ("I", 1, 4), ("d", nb, 8)])
    return _ENCAP + s.pack(sec, nanosec, len(f), f, sender, step, rnd, *_flat(p_hat), nx, *_flat(x), nc,
                           *_flat(consensus), heading, ns, *_flat(seen_ids), nw, *_flat(seen_weights), nb,
                           *_flat(seen_bearings))


def pack_step_done(sec: int, nanosec: int, frame: str, i: int, step: int, status: int, velocity, p_hat,
                   lambda4_hat: float, rejected: int, omega: float, odometry_missing: int) -> bytes:
    """bearing_as_msgs/StepDone, serialized."""
    f = _frame(frame)
    s = _packer(("StepDone", len(f)), lambda: _head_items(len(f)) + [
        ("I", 1, 4), ("Q", 1, 8), ("B", 1, 1), ("d", 3, 8), ("d", 3, 8), ("d", 1, 8), ("I", 1, 4), ("d", 1, 8),
        ("I", 1, 4)])
    return _ENCAP + s.pack(sec, nanosec, len(f), f, i, step, status, *_flat(velocity), *_flat(p_hat), lambda4_hat,
                           rejected, omega, odometry_missing)


def pack_twist_stamped(sec: int, nanosec: int, frame: str, linear, angular) -> bytes:
    """geometry_msgs/TwistStamped, serialized."""
    f = _frame(frame)
    s = _packer(("TwistStamped", len(f)), lambda: _head_items(len(f)) + [("d", 3, 8), ("d", 3, 8)])
    return _ENCAP + s.pack(sec, nanosec, len(f), f, *linear, *angular)


def pack_pose_array(sec: int, nanosec: int, frame: str, points, quaternions) -> bytes:
    """geometry_msgs/PoseArray: N poses, `points` (N, 3) and `quaternions` (N, 4) (x, y, z, w), serialized."""
    f = _frame(frame)
    pts, qs = _flat(points), _flat(quaternions)
    n = len(pts) // 3
    if len(qs) != 4 * n:
        raise ValueError(f"{n} points and {len(qs) // 4} orientations")
    flat = [v for k in range(n) for v in (*pts[3 * k:3 * k + 3], *qs[4 * k:4 * k + 4])]
    s = _packer(("PoseArray", len(f), n), lambda: _head_items(len(f)) + [("I", 1, 4), ("d", 7 * n, 8)])
    return _ENCAP + s.pack(sec, nanosec, len(f), f, n, *flat)


def pack_bearings(sec: int, nanosec: int, frame: str, i: int, step: int, neighbor_ids, bearings, weights,
                  heading: float) -> bytes:
    """encode_bearings in one pack: `bearings` a flat sequence of 3K floats (or anything .ravel() flattens)."""
    f = _frame(frame)
    b, weights = _flat(bearings), _flat(weights)
    k, nb, nw = len(neighbor_ids), len(b), len(weights)
    s = _packer(("Bearings", len(f), k, nb, nw), lambda: _head_items(len(f)) + [
        ("I", 1, 4), ("Q", 1, 8), ("I", 1, 4), ("I", k, 4), ("I", 1, 4), ("d", nb, 8), ("I", 1, 4), ("d", nw, 8),
        ("d", 1, 8)])
    return _ENCAP + s.pack(sec, nanosec, len(f), f, i, step, k, *neighbor_ids, nb, *b, nw, *weights, heading)


def pack_proximity(sec: int, nanosec: int, frame: str, i: int, step: int, ids, rel_positions,
                   rel_velocities=()) -> bytes:
    """encode_proximity in one pack (flat or (P, 3) arrays)."""
    f = _frame(frame)
    r, v = _flat(rel_positions), _flat(rel_velocities)
    k, nr, nv = len(ids), len(r), len(v)
    s = _packer(("Proximity", len(f), k, nr, nv), lambda: _head_items(len(f)) + [
        ("I", 1, 4), ("Q", 1, 8), ("I", 1, 4), ("I", k, 4), ("I", 1, 4), ("d", nr, 8), ("I", 1, 4), ("d", nv, 8)])
    return _ENCAP + s.pack(sec, nanosec, len(f), f, i, step, k, *ids, nr, *r, nv, *v)


def pack_odometry(sec: int, nanosec: int, frame: str, child: str, position, orientation, linear,
                  angular) -> bytes:
    """encode_odometry in one pack (zero covariances)."""
    f, c = _frame(frame), _frame(child)
    s = _packer(("Odometry", len(f), len(c)), lambda: _head_items(len(f)) + [
        ("I", 1, 4), ("s", len(c), 1), ("d", 7, 8), ("x", 36 * 8, 8), ("d", 6, 8), ("x", 36 * 8, 8)])
    return _ENCAP + s.pack(sec, nanosec, len(f), f, len(c), c, *_flat(position), *orientation, *_flat(linear),
                           *_flat(angular))


# NeighborState from sender_id to the length of x: (uint32 sender, uint64 step, uint32 round, float64[3] p_hat,
# uint32 len(x)), by where sender_id falls relative to the 8-byte grid
_STATE_HEAD = {0: struct.Struct("<I4xQI4x3dI"), 4: struct.Struct("<IQI4x3dI")}


def neighbor_state(raw) -> SimpleNamespace:
    buf = _bytes(raw)
    h, p = _fast_header(buf)
    p = _al(p, 4)
    head = _STATE_HEAD[(p - _HDR) % 8]
    if p + head.size > len(buf):
        raise ValueError("message truncated")
    sender, step, rnd, p0, p1, p2, nx = head.unpack_from(buf, p)
    p += head.size
    if nx > (len(buf) - p) // 8:
        raise ValueError("sequence longer than the message")
    x, p = _f8(buf, p, nx)
    cons, p = _f8_seq(buf, p)
    psi, p = _f8(buf, p, 1)
    seen, p = _u32_seq(buf, p)
    sw, p = _f8_seq(buf, p)
    sb, p = _f8_seq(buf, p)
    return SimpleNamespace(header=h, sender_id=sender, step=step, round=rnd, p_hat=(p0, p1, p2), x=x,
                           consensus=cons, heading=psi[0], seen_ids=seen, seen_weights=sw, seen_bearings=sb)


def pack_step_batch(sec: int, nanosec: int, frame: str, step: int, ids, kinds, parts) -> bytes:
    """bearing_as_msgs/StepBatch, serialized: part k (bytes: a complete serialized message) of drone ids[k]
    and kind kinds[k]; the sizes are the parts' lengths."""
    f = _frame(frame)
    n = len(parts)
    if len(ids) != n or len(kinds) != n:
        raise ValueError(f"{len(ids)} ids and {len(kinds)} kinds for {n} parts")
    sizes = [len(b) for b in parts]
    s = _packer(("StepBatch", len(f), n), lambda: _head_items(len(f)) + [
        ("Q", 1, 8), ("I", 1, 4), ("I", n, 4), ("I", 1, 4), ("B", n, 1), ("I", 1, 4), ("I", n, 4), ("I", 1, 4)])
    return b"".join((_ENCAP, s.pack(sec, nanosec, len(f), f, step, n, *ids, n, *kinds, n, *sizes, sum(sizes)),
                     *parts))


def _u8_seq(buf: bytes, p: int) -> tuple:
    n, p = _seq_len(buf, p, 1)
    return buf[p:p + n], p + n


def step_batch(raw) -> SimpleNamespace:
    """StepBatch: header, step, ids, kinds, sizes (lists) and data (the parts' bytes concatenated); the
    parts are cut and checked by bearing_as_agent.batching.parts."""
    buf = _bytes(raw)
    h, p = _fast_header(buf)
    p = _al(p, 8)
    if p + 8 > len(buf):
        raise ValueError("message truncated")
    step = _Q.unpack_from(buf, p)[0]
    ids, p = _u32_seq(buf, p + 8)
    kinds, p = _u8_seq(buf, p)
    sizes, p = _u32_seq(buf, p)
    data, p = _u8_seq(buf, p)
    return SimpleNamespace(header=h, step=step, ids=ids, kinds=list(kinds), sizes=sizes, data=data)


READY, DONE = 0, 1
# StepDone after its header: uint32 id, uint64 step, uint8 status, float64 velocity[3], p_hat[3], lambda4_hat,
# uint32 rejected_messages, float64 omega, uint32 odometry_missing, by where id falls on the 8-byte grid
_DONE_BODY = {0: struct.Struct("<I4xQB7x7dI4xdI"), 4: struct.Struct("<IQB7x7dI4xdI")}


def step_done(raw) -> SimpleNamespace:
    buf = _bytes(raw)
    h, p = _fast_header(buf)
    p = _al(p, 4)
    body = _DONE_BODY[(p - _HDR) % 8]
    if p + body.size > len(buf):
        raise ValueError("message truncated")
    i, step, status, v0, v1, v2, q0, q1, q2, lam, rej, om, odo = body.unpack_from(buf, p)
    return SimpleNamespace(header=h, id=i, step=step, status=status, velocity=(v0, v1, v2), p_hat=(q0, q1, q2),
                           lambda4_hat=lam, rejected_messages=rej, omega=om, odometry_missing=odo, READY=READY,
                           DONE=DONE)


def _general(kind):
    def decode(raw):
        buf = _bytes(raw)
        r = _Reader(buf)
        h = r.header()
        if kind == "Bearings":
            return SimpleNamespace(header=h, id=r.u32(), step=r.u64(), neighbor_ids=r.u32_seq(),
                                   bearings=r.f64_seq(), weights=r.f64_seq(), heading=r.f64())
        if kind == "Proximity":
            return SimpleNamespace(header=h, id=r.u32(), step=r.u64(), ids=r.u32_seq(), rel_positions=r.f64_seq(),
                                   rel_velocities=r.f64_seq())
        if kind == "Odometry":
            child = r.string()
            return _odometry(h, child, r.f64_array(_ODOM_F8))
        if kind == "StepBatch":
            step, ids = r.u64(), r.u32_seq()
            kinds = list(r.u8_seq())
            sizes = r.u32_seq()
            return SimpleNamespace(header=h, step=step, ids=ids, kinds=kinds, sizes=sizes, data=r.u8_seq())
        if kind == "NeighborState":
            return SimpleNamespace(header=h, sender_id=r.u32(), step=r.u64(), round=r.u32(), p_hat=r.f64_array(3),
                                   x=r.f64_seq(), consensus=r.f64_seq(), heading=r.f64(), seen_ids=r.u32_seq(),
                                   seen_weights=r.f64_seq(), seen_bearings=r.f64_seq())
        return SimpleNamespace(header=h, id=r.u32(), step=r.u64(), status=r.u8(), velocity=r.f64_array(3),
                               p_hat=r.f64_array(3), lambda4_hat=r.f64(), rejected_messages=r.u32(),
                               omega=r.f64(), odometry_missing=r.u32(), READY=READY, DONE=DONE)
    return decode


FAST = {"Bearings": bearings, "Proximity": proximity, "NeighborState": neighbor_state, "StepDone": step_done,
        "Odometry": odometry, "StepBatch": step_batch}
GENERAL = {k: _general(k) for k in FAST}


def decoder(kind: str):
    """The decoder of `kind`: the fast path for little-endian buffers, the general reader otherwise."""
    fast, general = FAST[kind], GENERAL[kind]

    def decode(raw):
        buf = _bytes(raw)
        return fast(buf) if len(buf) > 1 and buf[1] == 1 else general(buf)
    return decode


DECODERS = {k: decoder(k) for k in FAST}
