"""The ROS 2 transport of bearing-as: topic names, QoS profiles and the
conversions between bearing_as_msgs messages and the ROS-free dataclasses of the distributed Agent.

The agent and simulator nodes are wiring around `Agent` and `World`; everything they share about *how*
messages move lives here, so that both ends agree by construction.

Topics (all drone topics under `/drone_<i>/`; see docs/ros.md, "Topics", for the table):
  /drone_<i>/bearings   Bearings        sim -> agent i
  /drone_<i>/proximity  Proximity       sim -> agent i
  /drone_<i>/odom       Odometry        sim (or the vehicle) -> agent i (nav_msgs; pose and velocity, frame world)
  /drone_<i>/state      NeighborState   agent i -> its graph neighbours (R per step in lockstep)
  /drone_<i>/step_done  StepDone        agent i -> sim (command + estimate; READY before the first step)
  /drone_<i>/cmd_vel    TwistStamped    agent i -> anyone (the command at every step, frame world, ENU)
  /drone_<i>/estimate   PointStamped    agent i -> anyone (p_hat_i, standard type)
  /sim/metrics, /sim/ground_truth, /sim/estimates, /sim/markers, /clock    sim -> anyone
  /agents/drones_<a>_to_<b>/measurements  StepBatch  sim -> a composed agent process (realtime: batching.py)
  /agents/drones_<a>_to_<b>/answers       StepBatch  a composed agent process -> sim

With the ROS parameter `auth` (bringup --auth) the messages on the first six carry a signature (signing.py)
and receivers take only what verifies (`declare_auth`, `subscribe(..., verify=...)`, `signed`).
"""
from __future__ import annotations

import functools
import math
import os
import time
from dataclasses import fields
from struct import error as struct_error
from typing import Any

import numpy as np

from bearing_as_agent import ros_cdr
from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_agent.distributed.config import DistParams
from bearing_as_agent.distributed.messages import Measurements, NeighborMessage, all_finite

# rclpy and the message packages are imported where they are used: the conversions and checks here are
# tested, and used by ROS-free tools, without them

WORLD_FRAME = "world"


def topic(i: int, leaf: str) -> str:
    """Name of drone i's topic `leaf` (bearings, proximity, odom, state, step_done, cmd_vel, estimate)."""
    return f"/drone_{int(i)}/{leaf}"


def group_topic(ids, leaf: str) -> str:
    """The batch topic `leaf` (measurements, answers) of the agent process of drones `ids` (batching.py):
    /agents/drones_<first>_to_<last>/<leaf> (a topic name takes no '-')."""
    ids = [int(i) for i in ids]
    return f"/agents/drones_{ids[0]}_to_{ids[-1]}/{leaf}"


def body_frame(i: int) -> str:
    """Drone i's frame: the child_frame_id of its odometry."""
    return f"drone_{int(i)}"


# ------------------------------------------------------------------------------------------------ QoS
def qos_lockstep(depth: int = 100):
    """Reliable, keep-last `depth`, volatile: in lockstep no message may be lost (determinism), and a
    receiver may hold up to R rounds of each neighbour while it waits for the slowest one."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=int(depth), durability=DurabilityPolicy.VOLATILE)


def qos_realtime(depth: int = 1):
    """Best effort, depth 1: in realtime only the latest value matters and a late one is worthless. (A topic
    that carries several messages of one step, a process's answer batches, keeps `depth` of them.)"""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST,
                      depth=int(depth), durability=DurabilityPolicy.VOLATILE)


def qos_answers(k: int):
    """The answers topic of a process of k drones (batching.py): best effort, keeping two steps of its answer
    batches, since a step brings ceil(k / ANSWER_CHUNK) of them and the newest alone would drop the others."""
    from bearing_as_agent.batching import ANSWER_CHUNK

    return qos_realtime(2 * -(-int(k) // ANSWER_CHUNK))


def qos_for(mode: str, depth: int = 100):
    return qos_lockstep(depth) if mode == "lockstep" else qos_realtime()


def qos_visual():
    """Visualisation and metrics topics: reliable depth 10 (RViz and `inspect` subscribe with defaults)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, depth=10)


# --------------------------------------------------------------------------------------------- stamps
def stamp_from_seconds(t: float):
    from builtin_interfaces.msg import Time

    stamp = Time()
    set_stamp(stamp, t)
    return stamp


def set_stamp(stamp, t: float) -> None:
    stamp.sec, stamp.nanosec = stamp_parts(t)


@functools.lru_cache(maxsize=8)   # the simulator stamps its 3N messages of a step with the same t
def stamp_parts(t: float) -> tuple[int, int]:
    """t [s] -> (sec, nanosec) of a builtin_interfaces/Time."""
    sec = math.floor(t)
    return int(sec), int(round((t - sec) * 1e9)) % 1_000_000_000


def header(t: float):
    from std_msgs.msg import Header

    return Header(stamp=stamp_from_seconds(t), frame_id=WORLD_FRAME)


# ------------------------------------------------------------------------- message <-> dataclass
# Why the builders below fill a message object that the caller keeps and reuses: constructing a
# rosidl-generated Python message costs 20-150 us (field validation, nested Header/Time objects), filling
# an existing one 5-10 us (measured on these machines), and rclpy serializes synchronously in publish(), so
# reuse is safe. At 100 lockstep steps/s and N = 7 this is the difference between ~15% and ~1% of a core.
def finite(values) -> bool:
    """All numbers finite (a plain loop: ~10x cheaper than np.all(np.isfinite) on 3-20 numbers)."""
    isfinite = math.isfinite
    for v in values:
        if not isfinite(v):
            return False
    return True


def _new(cls):
    m = cls()
    m.header.frame_id = WORLD_FRAME
    return m


def bearings_bytes(i: int, step: int, t: float, neighbor_ids, bearings, weights=None,
                   heading: float = 0.0) -> bytes:
    """The serialized Bearings message of drone i's sensed neighbours (weights None: 1 each) and heading (for
    publisher.publish: ~2x cheaper than filling and converting a Python message; ros_cdr.pack_bearings, the
    one-pack form of encode_bearings)."""
    sec, nanosec = stamp_parts(t)
    return ros_cdr.pack_bearings(sec, nanosec, WORLD_FRAME, int(i), int(step), neighbor_ids, bearings,
                                 (1.0,) * len(neighbor_ids) if weights is None else weights, float(heading))


def proximity_bytes(i: int, step: int, t: float, ids, rel_positions, rel_velocities=None) -> bytes:
    """The serialized Proximity message: the drones within r_prox, their positions relative to drone i and,
    with a vehicle with dynamics, their relative velocities (None: not measured, an empty sequence)."""
    sec, nanosec = stamp_parts(t)
    return ros_cdr.pack_proximity(sec, nanosec, WORLD_FRAME, int(i), int(step), ids, rel_positions,
                                  () if rel_velocities is None else rel_velocities)


def odometry_bytes(i: int, t: float, position, velocity, heading: float, yaw_rate: float) -> bytes:
    """The serialized nav_msgs/Odometry of drone i at time t (docs/ros.md, "A real vehicle"): frame world,
    child frame drone_<i>; pose = position and the heading psi as a rotation about z; twist.linear = the
    velocity in the world frame, twist.angular.z = the yaw rate; covariances zero (exact)."""
    sec, nanosec = stamp_parts(t)
    half = 0.5 * float(heading)
    return ros_cdr.pack_odometry(sec, nanosec, WORLD_FRAME, body_frame(i), position,
                                 (0.0, 0.0, math.sin(half), math.cos(half)), velocity, (0.0, 0.0, float(yaw_rate)))


def state_bytes(message, t: float) -> bytes:
    """NeighborMessage (distributed.messages) -> the serialized NeighborState (what state_msg fills, as bytes:
    publish() then skips rclpy's conversion of a Python message, ~3x cheaper)."""
    sec, nanosec = stamp_parts(t)
    return ros_cdr.pack_neighbor_state(sec, nanosec, WORLD_FRAME, int(message.sender), int(message.step),
                                       int(message.round), message.p_hat, message.x, message.consensus,
                                       float(message.heading), message.seen_ids, message.seen_weights,
                                       message.seen_bearings)


def step_done_bytes(i: int, step: int, t: float, status: int, velocity, p_hat, lambda4_hat: float,
                    rejected: int, omega: float, odometry_missing: int) -> bytes:
    """The serialized StepDone: drone i's answer to `step` (status DONE) or its READY."""
    sec, nanosec = stamp_parts(t)
    return ros_cdr.pack_step_done(sec, nanosec, WORLD_FRAME, int(i), int(step), int(status), velocity, p_hat,
                                  float(lambda4_hat), int(rejected), float(omega), int(odometry_missing))


def twist_bytes(t: float, linear, yaw_rate: float) -> bytes:
    """The serialized geometry_msgs/TwistStamped of a command: frame world, twist.linear = u_i, angular.z =
    the yaw rate omega_i."""
    sec, nanosec = stamp_parts(t)
    return ros_cdr.pack_twist_stamped(sec, nanosec, WORLD_FRAME, linear, (0.0, 0.0, float(yaw_rate)))


def stamp_step(header, dt: float) -> int:
    """The control step a stamp belongs to: the nearest t = step * dt (stamps are set by stamp_parts)."""
    return int(round((int(header.stamp.sec) + 1e-9 * int(header.stamp.nanosec)) / dt))


def check_measurement(msg, own_id: int, neighbor_ids) -> str | None:
    """Why a Bearings/Proximity message for drone `own_id` is unusable, or None. The simulator is trusted
    less than it seems: a wrong id, wrong size or NaN must never reach the observer. `neighbor_ids`: the
    graph neighbours (a frozenset, which a receiver keeps, spares building one per message)."""
    if int(msg.id) != int(own_id):
        return f"measurement for drone {msg.id} on drone {own_id}'s topic"
    if hasattr(msg, "bearings"):
        ids = [int(j) for j in msg.neighbor_ids]
        nbrs = neighbor_ids if isinstance(neighbor_ids, frozenset) else frozenset(int(j) for j in neighbor_ids)
        # the sensing model delivers only the neighbours seen (w_ij > 0): a sorted subset of the graph's
        if any(a >= b for a, b in zip(ids, ids[1:])) or not nbrs.issuperset(ids):
            return f"bearings for neighbours {ids}, expected a sorted subset of {sorted(nbrs)}"
        if len(msg.bearings) != 3 * len(ids) or len(msg.weights) != len(ids):
            return (f"{len(msg.bearings)} bearing numbers and {len(msg.weights)} weights for {len(ids)} "
                    f"neighbours")
        if not (all_finite(msg.bearings) and all_finite(msg.weights) and math.isfinite(msg.heading)):
            return "non-finite bearing, weight or heading"
    else:
        if len(msg.rel_positions) != 3 * len(msg.ids):
            return f"{len(msg.rel_positions)} proximity numbers for {len(msg.ids)} drones"
        if len(msg.rel_velocities) not in (0, len(msg.rel_positions)):
            return f"{len(msg.rel_velocities)} relative velocity numbers for {len(msg.ids)} drones"
        if not (all_finite(msg.rel_positions) and all_finite(msg.rel_velocities)):
            return "non-finite proximity"
    return None


def check_odometry(msg, own_id: int) -> str | None:
    """Why an Odometry message on drone `own_id`'s topic is unusable, or None: frames other than world and
    drone_<own_id>, or a non-finite velocity."""
    if msg.header.frame_id != WORLD_FRAME or msg.child_frame_id != body_frame(own_id):
        return (f"odometry in frames {msg.header.frame_id!r} -> {msg.child_frame_id!r}, expected "
                f"{WORLD_FRAME!r} -> {body_frame(own_id)!r}")
    v = msg.twist.twist.linear
    if not finite((v.x, v.y, v.z)):
        return "non-finite odometry velocity"
    return None


def state_msg(message, t: float, msg=None):
    """NeighborMessage (distributed.messages) -> NeighborState (filled into `msg` if given)."""
    from bearing_as_msgs.msg import NeighborState

    m = msg if msg is not None else _new(NeighborState)
    set_stamp(m.header.stamp, t)
    m.sender_id = int(message.sender)
    m.step = int(message.step)
    m.round = int(message.round)
    m.p_hat[:] = message.p_hat
    m.x = [float(v) for v in message.x]
    m.consensus = [float(v) for v in message.consensus]
    m.heading = float(message.heading)
    m.seen_ids = [int(j) for j in message.seen_ids]
    m.seen_weights = [float(v) for v in message.seen_weights]
    m.seen_bearings = [float(v) for v in message.seen_bearings]
    return m


def message_from_state(msg):
    """NeighborState -> NeighborMessage, its numbers as tuples of floats (copies: rclpy reuses the msg's arrays;
    tuples: what the Agent's own messages and the in-process network carry, and ~3x cheaper for the receiver's
    audit to sum than numpy scalars; ros_cdr's decoders give tuples already)."""
    return NeighborMessage(sender=int(msg.sender_id), step=int(msg.step), round=int(msg.round),
                           p_hat=_floats(msg.p_hat), x=_floats(msg.x), consensus=_floats(msg.consensus),
                           heading=float(msg.heading), seen_ids=tuple(int(j) for j in msg.seen_ids),
                           seen_weights=_floats(msg.seen_weights), seen_bearings=_floats(msg.seen_bearings))


def _floats(values) -> tuple:
    """A tuple of Python floats (a tuple of floats, from ros_cdr, as it is)."""
    if type(values) is tuple:
        return values
    return tuple(np.asarray(values, dtype=np.float64).tolist())


def measurement_arrays(meas):
    """Measurements (distributed.messages) -> (neighbor_ids, bearings (K,3), prox_ids, prox_rel (P,3),
    prox_rel_v (P,3) or None, weights (K,), heading): what Bearings and Proximity carry (the velocity,
    meas.applied_velocity, goes out as odometry)."""
    w = np.ones(len(meas.neighbor_ids)) if meas.weights is None else meas.weights
    return (meas.neighbor_ids, meas.bearings, meas.prox_ids, meas.prox_rel, meas.prox_rel_v, w, meas.heading)


def measurements_from_msgs(bearings, proximity, odometry=None):
    """Bearings (+ Proximity of the same step, or None: nothing sensed; + the Odometry of the same step, or
    None: missing, which the Agent counts and does not integrate) -> Measurements."""
    prox_rel_v = None
    if proximity is not None:
        prox_ids = tuple(int(j) for j in proximity.ids)
        prox_rel = np.array(proximity.rel_positions, dtype=np.float64).reshape(-1, 3)
        if len(proximity.rel_velocities):
            prox_rel_v = np.array(proximity.rel_velocities, dtype=np.float64).reshape(-1, 3)
    else:
        prox_ids, prox_rel = (), np.zeros((0, 3))
    velocity = None
    if odometry is not None:
        v = odometry.twist.twist.linear
        velocity = np.array((v.x, v.y, v.z), dtype=np.float64)
    return Measurements(drone=int(bearings.id), step=int(bearings.step),
                        neighbor_ids=tuple(int(j) for j in bearings.neighbor_ids),
                        bearings=np.array(bearings.bearings, dtype=np.float64).reshape(-1, 3),
                        applied_velocity=velocity, prox_ids=prox_ids, prox_rel=prox_rel, prox_rel_v=prox_rel_v,
                        weights=np.array(bearings.weights, dtype=np.float64), heading=float(bearings.heading))


def subscribe(node, cls, topic_name: str, callback, qos, raw: bool = True, on_malformed=None, verify=None):
    """create_subscription for the hot-path types; with `raw`, the message arrives serialized and is read by
    ros_cdr (3x cheaper than rclpy's conversion to a Python message; same field names). A buffer that does
    not decode goes to `on_malformed(reason)` instead of `callback`. `verify(topic, buf)` (signed messages:
    `verifier`) returns the body to decode, or None for a rejected message; it needs the raw path."""
    if verify is None and (not raw or os.environ.get("BEARING_AS_RAW_DECODE") == "0"):  # env: A/B developer aid
        return node.create_subscription(cls, topic_name, callback, qos)
    return node.create_subscription(cls, topic_name, raw_handler(cls.__name__, topic_name, callback, on_malformed,
                                                                 verify), qos, raw=True)


def raw_handler(kind: str, topic_name: str, callback, on_malformed=None, verify=None):
    """What a raw subscription to `topic_name` does with a serialized message of type `kind` (ros_cdr): verify
    (signed messages), decode, then `callback(msg)`; also the handler of a batch's part of that topic
    (batching.py), so that a part is read and audited exactly as the topic's own message."""
    decode = ros_cdr.DECODERS[kind]

    def on_raw(buf):
        if verify is not None:
            buf = verify(topic_name, buf)
            if buf is None:
                return
        try:
            msg = decode(buf)
        except (ValueError, struct_error) as exc:
            if on_malformed is not None:
                on_malformed(f"undecodable {kind}: {exc}")
            return
        callback(msg)

    return on_raw


def matched_events(demand, key):
    """The event callbacks of a publisher whose matched readers `demand` (demand.Demand) tracks under `key`."""
    from rclpy.event_handler import PublisherEventCallbacks

    return PublisherEventCallbacks(matched=lambda info: demand.matched(key, info.current_count))


def step_batch_bytes(step: int, t: float, ids, kinds, parts) -> bytes:
    """The serialized StepBatch of `parts` (batching.py)."""
    sec, nanosec = stamp_parts(t)
    return ros_cdr.pack_step_batch(sec, nanosec, WORLD_FRAME, int(step), ids, kinds, parts)


class Warnings:
    """`warn(site, text)`: the node's warning `text`, at most once per `period` s for each `site`. Every
    rejected message is counted and warned of; rclpy's own throttle_duration_sec costs ~1 ms per call even
    when it drops the line (it inspects the caller's frame), so a steady stream of junk that a receiver rejects
    in microseconds would cost it a millisecond each: under load it then drains its reader queue slower than
    the junk comes, and the keep-last queue evicts real messages."""

    def __init__(self, logger, period: float = 1.0):
        self.logger, self.period = logger, float(period)
        self.last: dict[str, float] = {}

    def warn(self, site: str, text: str) -> None:
        now = time.monotonic()
        if now - self.last.get(site, -math.inf) >= self.period:
            self.last[site] = now
            self.logger.warn(text)


# ------------------------------------------------------------------------------------ signed messages
def declare_auth(node, n: int, own):
    """Declare `auth`, `auth_keystore`, `auth_run` and, with `auth` true, load this process's keys (the
    participants `own`, keystore identities) and every public key: a signing.Auth, or None with auth off.
    Raises KeystoreError (one line); with auth on there is no unsigned fallback."""
    if not bool(declare(node, "auth", False)):
        return None
    from bearing_as_agent import keystore
    from bearing_as_agent.signing import Auth

    path = str(declare(node, "auth_keystore", ""))
    run = str(declare(node, "auth_run", ""))
    if not path:
        raise keystore.KeystoreError("parameter auth is true but auth_keystore is empty")
    try:
        run_id = bytes.fromhex(run)
    except ValueError:
        raise keystore.KeystoreError(f"parameter auth_run must be hex, got {run!r}") from None
    return Auth(keystore.load(path, n, own), keystore.identities(n), run_id)


def verifier(auth, owner: str, in_window, on_reject):
    """The `verify` of `subscribe` for a topic that `owner` (an identity) publishes: the checks of
    signing.Verifier against the receiver's window `in_window(step)`; a rejection goes to on_reject(reason)."""
    check, index = auth.verifier.check, auth.owner(owner)

    def verify(topic_name: str, buf):
        why, body = check(topic_name, index, buf, in_window)
        if why is not None:
            on_reject(why)
        return body

    return verify


def signed(signer, topic_name: str, msg, step: int, rnd: int = 0) -> bytes:
    """The serialized `msg` (a message, or its bytes) with `signer`'s trailer (signing.py), for publish()."""
    if not isinstance(msg, (bytes, bytearray)):
        from rclpy.serialization import serialize_message

        msg = serialize_message(msg)
    return signer.sign(topic_name, bytes(msg), step, rnd)


# ----------------------------------------------------------------------------- generic msg -> dict
def msg_to_dict(msg) -> Any:
    """Any ROS message -> plain Python (dicts, lists, numbers, strings), from its field types; what
    rosidl_runtime_py.message_to_ordereddict would give (that package is not on PyPI)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {name: msg_to_dict(getattr(msg, name)) for name in msg.get_fields_and_field_types()}
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    if isinstance(msg, (list, tuple)):
        return [msg_to_dict(v) for v in msg]
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    if isinstance(msg, float) and not math.isfinite(msg):
        return str(msg)
    return msg


# ------------------------------------------------------------------------------------- ROS parameters
def declare_method_parameters(node) -> tuple:
    """Declare one ROS parameter per `Params` and `DistParams` field (same names as the CLI flags and the
    YAML keys) and return the validated (Params, DistParams). Raises ParamError (one line)."""
    out = []
    for cls in (Params, DistParams):
        defaults = cls()
        values = {}
        for f in fields(cls):
            values[f.name] = declare(node, f.name, getattr(defaults, f.name))
        if cls is Params:
            out.append(Params.from_mapping(values))
        else:
            out.append(DistParams(**values))
    return tuple(out)


def declare_graph(node, n: int):
    """Declare `graph` and `edges` and build the run's graph of n drones (core.graphs.make_graph): `custom`
    with the edge list when `edges` is not empty, the named graph otherwise. Raises GraphError (one line)."""
    name = str(declare(node, "graph", "cycle"))
    edges = str(declare(node, "edges", ""))
    return make_graph("custom" if edges else name, n, edges or None)


def declare(node, name: str, default):
    """Declare a parameter that accepts any type (a YAML `60` for a float default is fine); the value is
    checked by Params.from_mapping / the caller, which give one-line errors."""
    from rcl_interfaces.msg import ParameterDescriptor

    return node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True)).value
