"""The ROS 2 transport of bearing-as: topic names, QoS profiles, executor choice, process lifetime, and the
conversions between bearing_as_msgs messages and the ROS-free dataclasses of the distributed Agent.

The agent and simulator nodes are wiring around `Agent` and `World`; everything they share about *how*
messages move lives here, so that both ends agree by construction.

Topics (all drone topics under `/drone_<i>/`; see docs/ros.md, "Topics", for the table):
  /drone_<i>/bearings   Bearings        sim -> agent i
  /drone_<i>/proximity  Proximity       sim -> agent i
  /drone_<i>/state      NeighborState   agent i -> its graph neighbours (R per step in lockstep)
  /drone_<i>/step_done  StepDone        agent i -> sim (command + estimate; READY before the first step)
  /drone_<i>/cmd_vel    TwistStamped    agent i -> anyone (the command at every step, frame world, ENU)
  /drone_<i>/estimate   PointStamped    agent i -> anyone (p_hat_i, standard type)
  /sim/metrics, /sim/ground_truth, /sim/estimates, /sim/markers, /clock    sim -> anyone
"""
from __future__ import annotations

import ctypes
import math
import os
import signal
import sys
from struct import error as struct_error
from typing import Any, Callable

import numpy as np

WORLD_FRAME = "world"


def topic(i: int, leaf: str) -> str:
    """Name of drone i's topic `leaf` (bearings, proximity, state, step_done, cmd_vel, estimate)."""
    return f"/drone_{int(i)}/{leaf}"


# ------------------------------------------------------------------------------------------------ QoS
def qos_lockstep(depth: int = 100):
    """Reliable, keep-last `depth`, volatile: in lockstep no message may be lost (determinism), and a
    receiver may hold up to R rounds of each neighbour while it waits for the slowest one."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=int(depth), durability=DurabilityPolicy.VOLATILE)


def qos_realtime():
    """Best effort, depth 1: in realtime only the latest value matters and a late one is worthless."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST,
                      depth=1, durability=DurabilityPolicy.VOLATILE)


def qos_for(mode: str, depth: int = 100):
    return qos_lockstep(depth) if mode == "lockstep" else qos_realtime()


def qos_visual():
    """Visualisation and metrics topics: reliable depth 10 (RViz and `inspect` subscribe with defaults)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, depth=10)


# ------------------------------------------------------------------------------------------- executor
def make_executor(context=None):
    """The EventsExecutor where present (measured ~5x cheaper per message than the default one,
    docs/performance.md); the SingleThreadedExecutor otherwise. Returns (executor, name)."""
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context), "EventsExecutor"
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context), "SingleThreadedExecutor"


# ----------------------------------------------------------------------------------- process lifetime
PR_SET_PDEATHSIG = 1


def set_parent_death_signal(sig: int = signal.SIGTERM, check_parent: bool = True) -> bool:
    """Ask Linux to send `sig` to this process when its parent dies (prctl PR_SET_PDEATHSIG), so that a
    node whose bringup was SIGKILLed does not live on. The signal reaches run_nodes' stop handler, which
    shuts down cleanly (and removes the shared-memory files). Returns False where prctl is unavailable."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(sig), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        return False
    # If the parent died before prctl took effect we were re-parented already: honour it now.
    expected = os.environ.get("BEARING_AS_PARENT_PID") if check_parent else None
    if expected and expected.isdigit() and os.getppid() != int(expected):
        os.kill(os.getpid(), sig)
    return True


def orphaned(expected_parent: str | None = None) -> bool:
    """Whether the process that started this one (BEARING_AS_PARENT_PID) is gone: we were re-parented. The
    parent-death signal normally ends the node first; this is the spin loop's second line of defence."""
    expected = os.environ.get("BEARING_AS_PARENT_PID") if expected_parent is None else expected_parent
    return bool(expected) and expected.isdigit() and os.getppid() != int(expected)


# A node whose clean-up (destroying DDS entities, flushing results) has not ended after this long is killed by
# the kernel (SIGALRM's default action): a stuck shutdown must not leave a stray process behind.
CLEANUP_TIMEOUT_S = 30


def run_node(make_node: Callable[[], Any], args=None) -> int:
    """Process lifetime of one node: run_nodes with a list of one."""
    return run_nodes(lambda: [make_node()], args)


def run_nodes(make_nodes: Callable[[], list], args=None) -> int:
    """Process lifetime of one or more nodes (STYLE.md): init, spin them all on one executor (the fastest),
    clean exit.

    Exit codes: 0 after a normal end (a node called `request_exit(0)`), a node's own code if it set one
    (e.g. the simulator after a dead agent; the first node to set one ends the process), 0 on SIGINT/SIGTERM
    (an ordered stop by the bringup), 2 on bad parameters (one line on stderr). A node may define `finish()`,
    called once before shutdown whatever the reason, to flush results. The spin loop also ends when the
    starting process is gone (`orphaned`), and a clean-up longer than CLEANUP_TIMEOUT_S ends the process.

    SIGINT and SIGTERM only note the stop; the loop ends within one spin (0.2 s) and this thread shuts the
    context down after it. Why not rclpy's handlers: they shut the context down from their own thread while a
    callback runs (its publish then raises, the executor logs the error and the process exits 1 with a
    traceback), and SIGINT also raises KeyboardInterrupt wherever the main thread is -- inside the
    executor's C++ frames or in the middle of the clean-up below, where it aborts the process or leaves
    it half torn down (measured with a second SIGINT 0-80 ms after the first: 13 of 15 agent processes
    ended by SIGABRT or an uncaught KeyboardInterrupt instead of exit 0)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    set_parent_death_signal()
    stop: list = []  # the signals received; never raises, so no frame is left half done

    def on_stop(signum, _frame):
        stop.append(signum)

    signal.signal(signal.SIGINT, on_stop)
    signal.signal(signal.SIGTERM, on_stop)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list = []
    code = 0

    def exit_code():
        codes = [c for c in (getattr(n, "exit_code", None) for n in nodes) if c is not None]
        return codes[0] if codes else None

    try:
        try:
            for node in make_nodes():  # a generator or list: nodes made so far are cleaned up on an error
                nodes.append(node)
        except ValueError as exc:  # ParamError / GraphError / bad ROS parameter: one line, exit 2
            print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
            return 2
        executor, _ = make_executor()
        for node in nodes:
            executor.add_node(node)
        if not os.environ.get("BEARING_AS_NO_GC_FREEZE"):
            # Everything allocated so far (rclpy, numpy, the nodes) lives as long as the process: move it out
            # of the collector's reach so that a full collection during the run is short (a long pause is
            # a missed deadline in realtime mode).
            import gc

            gc.collect()
            gc.freeze()
        prof_dir = os.environ.get("BEARING_AS_PROFILE_DIR")  # developer aid: cProfile of the spin loop
        prof = None
        if prof_dir:
            import cProfile

            prof = cProfile.Profile()
            prof.enable()
        try:
            parent = os.environ.get("BEARING_AS_PARENT_PID")
            while not stop and rclpy.ok() and exit_code() is None and not orphaned(parent):
                executor.spin_once(timeout_sec=0.2)
            if not stop and orphaned(parent):
                print("error: the process that started this node is gone; stopping", file=sys.stderr)
        finally:
            if prof is not None:
                prof.disable()
                name = nodes[0].get_namespace().strip("/").replace("/", "_") + "_" + nodes[0].get_name()
                prof.dump_stats(os.path.join(prof_dir, f"{name.strip('_')}_{os.getpid()}.prof"))
        code = int(exit_code() or 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        code = int(exit_code() or 0)
    finally:
        signal.signal(signal.SIGALRM, signal.SIG_DFL)
        signal.alarm(CLEANUP_TIMEOUT_S)
        for node in nodes:
            finish = getattr(node, "finish", None)
            if finish is not None:
                try:
                    finish()
                except Exception as exc:  # noqa: BLE001 - flushing must not hide the exit
                    print(f"error: while flushing results: {exc}", file=sys.stderr)
        for node in nodes:
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001 - context may already be shut down
                pass
        if rclpy.ok():
            rclpy.shutdown()
        signal.alarm(0)
    return code


# --------------------------------------------------------------------------------------------- stamps
def stamp_from_seconds(t: float):
    from builtin_interfaces.msg import Time

    stamp = Time()
    set_stamp(stamp, t)
    return stamp


def set_stamp(stamp, t: float) -> None:
    stamp.sec, stamp.nanosec = stamp_parts(t)


def stamp_parts(t: float) -> tuple[int, int]:
    """t [s] -> (sec, nanosec) of a builtin_interfaces/Time."""
    sec = math.floor(t)
    return int(sec), int(round((t - sec) * 1e9)) % 1_000_000_000


def seconds_from_stamp(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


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


def bearings_msg(i: int, step: int, t: float, neighbor_ids, bearings, applied_velocity, msg=None, weights=None,
                 heading: float = 0.0):
    """Bearings of the sensed neighbours (weights None: 1 each) and the heading."""
    from bearing_as_msgs.msg import Bearings

    m = msg if msg is not None else _new(Bearings)
    set_stamp(m.header.stamp, t)
    m.id = int(i)
    m.step = int(step)
    if list(m.neighbor_ids) != list(neighbor_ids):  # fixed by the graph unless the cameras lose some
        m.neighbor_ids = [int(j) for j in neighbor_ids]
    m.weights = (np.ones(len(neighbor_ids)) if weights is None
                 else np.ascontiguousarray(weights, dtype=np.float64).reshape(-1))
    m.heading = float(heading)
    m.bearings = np.ascontiguousarray(bearings, dtype=np.float64).reshape(-1)
    m.applied_velocity = np.ascontiguousarray(applied_velocity, dtype=np.float64).reshape(3)
    return m


def proximity_msg(i: int, step: int, t: float, ids, rel_positions, msg=None):
    from bearing_as_msgs.msg import Proximity

    m = msg if msg is not None else _new(Proximity)
    set_stamp(m.header.stamp, t)
    m.id = int(i)
    m.step = int(step)
    m.ids = [int(j) for j in ids]
    m.rel_positions = np.ascontiguousarray(rel_positions, dtype=np.float64).reshape(-1)
    return m


def bearings_bytes(i: int, step: int, t: float, neighbor_ids, bearings, applied_velocity, weights=None,
                   heading: float = 0.0) -> bytes:
    """The serialized Bearings message that bearings_msg would fill (for publisher.publish: ~2x cheaper than
    filling and converting a Python message)."""
    from . import ros_cdr

    sec, nanosec = stamp_parts(t)
    return ros_cdr.encode_bearings(sec, nanosec, WORLD_FRAME, int(i), int(step), [int(j) for j in neighbor_ids],
                                   bearings, applied_velocity,
                                   np.ones(len(neighbor_ids)) if weights is None else weights, float(heading))


def proximity_bytes(i: int, step: int, t: float, ids, rel_positions) -> bytes:
    """The serialized Proximity message that proximity_msg would fill."""
    from . import ros_cdr

    sec, nanosec = stamp_parts(t)
    return ros_cdr.encode_proximity(sec, nanosec, WORLD_FRAME, int(i), int(step), [int(j) for j in ids],
                                    rel_positions)


def check_measurement(msg, own_id: int, neighbor_ids) -> str | None:
    """Why a Bearings/Proximity message for drone `own_id` is unusable, or None. The simulator is trusted
    less than it seems: a wrong id, wrong size or NaN must never reach the observer."""
    if int(msg.id) != int(own_id):
        return f"measurement for drone {msg.id} on drone {own_id}'s topic"
    if hasattr(msg, "bearings"):
        ids = [int(j) for j in msg.neighbor_ids]
        # the sensing model delivers only the neighbours seen (w_ij > 0): a sorted subset of the graph's
        if ids != sorted(set(ids)) or not set(ids) <= set(int(j) for j in neighbor_ids):
            return f"bearings for neighbours {ids}, expected a sorted subset of {list(neighbor_ids)}"
        if len(msg.bearings) != 3 * len(ids) or len(msg.weights) != len(ids):
            return (f"{len(msg.bearings)} bearing numbers and {len(msg.weights)} weights for {len(ids)} "
                    f"neighbours")
        if not (finite(msg.bearings) and finite(msg.applied_velocity) and finite(msg.weights)
                and finite([msg.heading])):
            return "non-finite bearing, weight, heading or velocity"
    else:
        if len(msg.rel_positions) != 3 * len(msg.ids):
            return f"{len(msg.rel_positions)} proximity numbers for {len(msg.ids)} drones"
        if not finite(msg.rel_positions):
            return "non-finite proximity"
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
    m.x[:] = message.x
    m.consensus = [float(v) for v in message.consensus]
    m.heading = float(message.heading)
    m.seen_ids = [int(j) for j in message.seen_ids]
    m.seen_weights = [float(v) for v in message.seen_weights]
    m.seen_bearings = [float(v) for v in message.seen_bearings]
    return m


def message_from_state(msg):
    """NeighborState -> NeighborMessage (copies: rclpy reuses the msg's arrays)."""
    from bearing_as_agent.distributed.messages import NeighborMessage

    return NeighborMessage(sender=int(msg.sender_id), step=int(msg.step), round=int(msg.round),
                           p_hat=np.array(msg.p_hat, dtype=np.float64),
                           x=np.array(msg.x, dtype=np.float64),
                           consensus=np.array(msg.consensus, dtype=np.float64), heading=float(msg.heading),
                           seen_ids=tuple(int(j) for j in msg.seen_ids),
                           seen_weights=np.array(msg.seen_weights, dtype=np.float64),
                           seen_bearings=np.array(msg.seen_bearings, dtype=np.float64))


def measurement_arrays(meas):
    """Measurements (distributed.messages) -> (neighbor_ids, bearings (K,3), applied_velocity (3,),
    prox_ids, prox_rel (P,3), weights (K,), heading): what Bearings and Proximity carry."""
    w = np.ones(len(meas.neighbor_ids)) if meas.weights is None else meas.weights
    return (meas.neighbor_ids, meas.bearings, meas.applied_velocity, meas.prox_ids, meas.prox_rel, w, meas.heading)


def measurements_from_msgs(bearings, proximity):
    """Bearings (+ Proximity of the same step, or None: nothing sensed) -> Measurements."""
    from bearing_as_agent.distributed.messages import Measurements

    if proximity is not None:
        prox_ids = tuple(int(j) for j in proximity.ids)
        prox_rel = np.array(proximity.rel_positions, dtype=np.float64).reshape(-1, 3)
    else:
        prox_ids, prox_rel = (), np.zeros((0, 3))
    return Measurements(drone=int(bearings.id), step=int(bearings.step),
                        neighbor_ids=tuple(int(j) for j in bearings.neighbor_ids),
                        bearings=np.array(bearings.bearings, dtype=np.float64).reshape(-1, 3),
                        applied_velocity=np.array(bearings.applied_velocity, dtype=np.float64),
                        prox_ids=prox_ids, prox_rel=prox_rel,
                        weights=np.array(bearings.weights, dtype=np.float64), heading=float(bearings.heading))


def subscribe(node, cls, topic_name: str, callback, qos, raw: bool = True, on_malformed=None):
    """create_subscription for the hot-path types; with `raw`, the message arrives serialized and is read by
    ros_cdr (3x cheaper than rclpy's conversion to a Python message; same field names). A buffer that does
    not decode goes to `on_malformed(reason)` instead of `callback`."""
    from . import ros_cdr

    if not raw or os.environ.get("BEARING_AS_RAW_DECODE") == "0":  # env: developer aid for A/B measurements
        return node.create_subscription(cls, topic_name, callback, qos)
    decode = ros_cdr.DECODERS[cls.__name__]

    def on_raw(buf):
        try:
            msg = decode(buf)
        except (ValueError, struct_error) as exc:
            if on_malformed is not None:
                on_malformed(f"undecodable {cls.__name__}: {exc}")
            return
        callback(msg)

    return node.create_subscription(cls, topic_name, on_raw, qos, raw=True)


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
    from dataclasses import fields

    from bearing_as_agent.core.params import Params
    from bearing_as_agent.distributed.config import DistParams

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


def declare(node, name: str, default):
    """Declare a parameter that accepts any type (a YAML `60` for a float default is fine); the value is
    checked by Params.from_mapping / the caller, which give one-line errors."""
    from rcl_interfaces.msg import ParameterDescriptor

    return node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True)).value
