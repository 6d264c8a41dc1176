"""ROS 2 simulator node: stands in for the physical drones. Wiring around `bearing_as_sim.engines.world.World`.

It publishes each drone's measurements (/drone_<i>/bearings, /drone_<i>/proximity) and odometry
(/drone_<i>/odom, nav_msgs/Odometry: the position, heading and velocity the World's vehicle flew, at every
step), collects the agents' answers (/drone_<i>/step_done: command + estimate) and flies the World's vehicle
(Params.vehicle: integrator, lag or rotorpy) with them; it publishes /clock,
the ground truth and the estimates (PoseArray), RViz markers and the exact metrics (/sim/metrics).

Modes (parameter `mode`):
- lockstep: step t is published, and the world advances only when every agent answered step t. No message
  may be lost (reliable QoS), so the run is deterministic and equals the in-process backend. An agent that
  does not answer within `step_timeout` s is named and the run stops (exit code 3).
- realtime: a wall-clock timer at 1/`dt` Hz advances the world with the latest command of each drone; an
  answer that has not arrived by the next tick is a missed deadline (the previous command is held). Once
  every drone has answered step t, the step is closed at once and step t+1's messages are built, and its
  tick only publishes them (close_step: why the numbers are the same). An agent silent for
  `liveness_timeout` s is named and the run stops (exit code 3).

Realtime with composed agent processes (parameter `agents_per_process` K > 1, the bringup's): each process
gets its drones' measurements in one StepBatch per step on /agents/drones_<a>_to_<b>/measurements and answers
on .../answers (bearing_as_agent/batching.py); those drones' own topics carry their READY, and their
measurements only while a tool reads them. In realtime /clock, /sim/* and such per-drone copies go out only
while someone reads them (bearing_as_agent/demand.py).

Sensing model (fov < 360 or a sensing range): each drone's Bearings hold only the neighbours it sees (w > 0)
with their weights, and its heading; the headings advance with the omega of the StepDone answers (held like
the command when an answer is missed) and appear as the orientations of /sim/ground_truth; /sim/markers add
each camera's field of view.

At the end (duration reached, a fault, or SIGINT/SIGTERM) `finish()` writes `<out_dir>/series.npz` and
`<out_dir>/sim_result.json` with what was simulated so far; the bringup turns them into summary.json.

The node is wiring: the step schedule and realtime ticker (scheduler.py), the watchdog (watchdog.py), the
latency statistics (latency.py) and the result files (results.py) are ROS-free objects it calls.
"""
from __future__ import annotations

import sys
import time
from struct import error as struct_error

from bearing_as_msgs.msg import Bearings, Metrics, Proximity, StepBatch, StepDone
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry
from rclpy import clock as rcl_clock
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Int64
from visualization_msgs.msg import MarkerArray

from bearing_as_agent import batching, ros_cdr
from bearing_as_agent import ros_transport as rt
from bearing_as_agent.core.params import METHODS
from bearing_as_agent.demand import Demand
from bearing_as_agent.distributed.messages import REJECT_REASONS
from bearing_as_agent.keystore import SIM, drone
from bearing_as_agent.node_lifetime import run_node
from bearing_as_agent.process_layout import groups
from bearing_as_sim.engines.record import Recorder
from bearing_as_sim.engines.world import World
from bearing_as_sim.ros import visuals as ros_visuals
from bearing_as_sim.ros.latency import Latency
from bearing_as_sim.ros.results import Results, sim_result
from bearing_as_sim.ros.scheduler import StepSchedule, Ticker
from bearing_as_sim.ros.watchdog import EXIT_AGENT_DEAD, EXIT_DISCOVERY, Watchdog

__all__ = ["EXIT_AGENT_DEAD", "EXIT_DISCOVERY", "SimNode", "main"]

LATE_WINDOW = 6  # realtime: late answers to the last 6 closed steps still count for the latency
# lockstep with a recorder: step t+1 is published only once the recorder has stored every answer of step
# t + 1 - RECORD_WINDOW. The publishers keep the last 10 (/clock) to 100 samples per topic for a reader that
# has not acknowledged them; a window of a few steps keeps the recorder's backlog far below that (lossless).
RECORD_WINDOW = 4


class SimNode(Node):
    def __init__(self):
        super().__init__("sim")
        self.params, self.dist = rt.declare_method_parameters(self)
        p = self.params
        self.method = str(rt.declare(self, "method", "as"))
        self.mode = str(rt.declare(self, "mode", "lockstep"))
        self.out_dir = str(rt.declare(self, "out_dir", ""))
        step_timeout = float(rt.declare(self, "step_timeout", 1.5))
        liveness_timeout = float(rt.declare(self, "liveness_timeout", 1.5))
        discovery_timeout = float(rt.declare(self, "discovery_timeout", 60.0))
        record_every = int(rt.declare(self, "record_every", 1))
        # the agent processes' layout (the bringup's --agents-per-process): which of them take batches
        agents_per_process = int(rt.declare(self, "agents_per_process", 1))
        self.viz_period = float(rt.declare(self, "viz_period", 0.1))  # wall seconds between RViz updates
        self.progress_period = float(rt.declare(self, "progress_period", 1.0))
        # the progress line shows the task's own formation error (yaw-free: after the best turn about z)
        self.formation_key = "formation_error_yawfree" if p.yaw_free else "formation_error"
        # topics a recorder (ros/recorder_node.py) stores: each of our publishers on one of them waits for
        # its reader, and lockstep steps wait for its progress (RECORD_WINDOW)
        self.recorded = set(t for t in str(rt.declare(self, "record_topics", "")).split(",") if t)
        if self.mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be lockstep or realtime, got {self.mode!r}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if record_every < 1 or step_timeout <= 0:
            raise ValueError("record_every and step_timeout must be positive")
        graph = rt.declare_graph(self, p.n)
        self.graph = graph
        self.n = p.n
        self.dt = p.dt  # the control period is the Euler step
        self.steps_total = p.steps
        self.world = World(graph, p, p.seed)
        now = time.monotonic()
        self.schedule = StepSchedule(self.n, self.world.p_hat0, step_timeout)
        self.watchdog = Watchdog(self.n, self.mode == "lockstep", step_timeout, liveness_timeout,
                                 discovery_timeout, now)
        self.latency = Latency(LATE_WINDOW if self.mode == "realtime" else 0)
        self.results = Results(Recorder(self.n, record_every, self.world.sensing), self.steps_total, self.dt)
        self.ticker = None
        self.prepared = None   # realtime: (step, its messages) built before its tick (close_step: why)
        self.omega = [0.0] * self.n  # heading rates of the latest used answers (sensing model)
        self.rejected = dict.fromkeys(REJECT_REASONS, 0)  # StepDone messages this node rejected, by reason
        self.warnings = rt.Warnings(self.get_logger())   # rejections: counted always, logged 1/s

        qos = rt.qos_for(self.mode)
        # batched processes (batching.py): one StepBatch per step each way; their drones' own topics carry
        # READY, and the measurements only while a tool reads them
        self.batched = [g for g in groups(self.n, agents_per_process) if batching.batches(g, self.mode)]
        self.batch_of = {i: b for b, g in enumerate(self.batched) for i in g}
        # realtime: a topic only tools read goes out (and is encoded) only while someone reads it (demand.py)
        self.demand = Demand()
        self.watched: dict = {}   # topic -> publisher

        def publisher(cls, name, q, watched):
            ev = rt.matched_events(self.demand, name) if watched and self.mode == "realtime" else None
            pub = self.create_publisher(cls, name, q, event_callbacks=ev)
            if ev is not None:
                self.watched[name] = pub
                self.demand.watch(name)
            return pub

        self.pub_bearings = [publisher(Bearings, rt.topic(i, "bearings"), qos, i in self.batch_of)
                             for i in range(self.n)]
        self.pub_prox = [publisher(Proximity, rt.topic(i, "proximity"), qos, i in self.batch_of) for i in range(self.n)]
        self.pub_odom = [publisher(Odometry, rt.topic(i, "odom"), qos, i in self.batch_of) for i in range(self.n)]
        # the names, kept: rclpy's topic_name asks the C library each time
        self.topic_of = {p: p.topic_name for p in self.pub_bearings + self.pub_prox + self.pub_odom}
        self.pub_batch = [self.create_publisher(StepBatch, rt.group_topic(g, "measurements"), qos)
                          for g in self.batched]
        raw = bool(rt.declare(self, "raw_decode", True))
        # --auth: the simulator's signing key and everyone's public keys (signing.py); answers must verify
        auth = rt.declare_auth(self, self.n, [SIM])
        self.signer = auth.signers[SIM] if auth else None
        self.verified = auth.verifier.accepted if auth else None
        self.answer_of = []   # drone -> what its step_done's raw message goes through (verify, decode, use)
        for i in range(self.n):
            # default argument binds i: one closure per drone, so the callback knows the topic's drone
            name = rt.topic(i, "step_done")
            malformed = lambda why, i=i: self.warnings.warn("malformed", f"drone {i}: {why}")  # noqa: E731 - as below
            verify = rt.verifier(auth, drone(i), self.schedule.in_window,
                                 lambda why, i=i: self.reject(i, why, "signature check")) if auth else None
            done_qos = rt.qos_lockstep() if self.mode == "lockstep" else qos
            if i in self.batch_of:
                self.answer_of.append(rt.raw_handler("StepDone", name, lambda msg, i=i: self.on_step_done(i, msg),
                                                     malformed, verify))
                self.create_subscription(StepDone, name, lambda buf, i=i: self.on_own_topic_done(i, buf), done_qos,
                                         raw=True)
            else:
                self.answer_of.append(None)
                rt.subscribe(self, StepDone, name, lambda msg, i=i: self.on_step_done(i, msg), done_qos, raw,
                             malformed, verify)
        self.sub_batch = [self.create_subscription(StepBatch, rt.group_topic(g, "answers"),
                                                   lambda buf, b=b: self.on_answers(b, buf), rt.qos_answers(len(g)),
                                                   raw=True)
                          for b, g in enumerate(self.batched)]
        self.msg_clock = Clock()
        self.pub_clock = publisher(Clock, "/clock", 10, True)
        self.pub_metrics = publisher(Metrics, "/sim/metrics", rt.qos_visual(), True)
        self.pub_truth = publisher(PoseArray, "/sim/ground_truth", rt.qos_visual(), True)
        self.pub_est = publisher(PoseArray, "/sim/estimates", rt.qos_visual(), True)
        self.pub_markers = publisher(MarkerArray, "/sim/markers", rt.qos_visual(), True)
        self.published: dict = {}  # messages per publisher, for summary.json's "record"
        self.recorder_step = None  # last step the recorder has stored completely (-1: ready, none yet)
        self.recorder_wait = None  # (step to begin, wall time the wait started) while waiting for it
        if self.recorded:
            self.create_subscription(Int64, "/recorder/progress", self.on_recorder_progress, rt.qos_visual())

        # run state
        self.exit_code = None
        self.status = "discovering"
        self.error = ""
        self.fault = None
        self.ready = [False] * self.n
        self.t_run_wall = None
        self.t_last_progress = 0.0
        self.t_last_viz = 0.0
        self.finished = False
        self.create_timer(0.1, self.on_watchdog)
        self.get_logger().info(f"sim: n={self.n} graph={graph.name} method={self.method} mode={self.mode} "
                               f"rate={1.0 / self.dt:g} Hz steps={self.steps_total}")

    # --------------------------------------------------------------------------------- publishing
    def send(self, messages, step: int) -> None:
        """Publish step `step`'s (publisher, message, step to sign or None); then its latency clock starts."""
        for pub, msg, signed_step in messages:
            self.publish(pub, msg, signed_step)
        self.latency.sent(step, time.monotonic())

    def measurement_messages(self, step: int):
        """Step `step`'s messages, in publishing order: (publisher, message, step to sign it for or None). A
        generator: a composed process's batch is yielded as soon as its last drone is encoded, so that, sent as
        they come, the process starts while the next ones are encoded."""
        t = step * self.dt
        wanted = self.demand.wanted
        outboxes = [batching.Outbox() for _ in self.batched]
        for i in range(self.n):
            # the World's lists as they are (measurement_lists: the numbers of measurements(i), no arrays)
            ids, bearings, prox_ids, prox_rel, prox_rel_v, w, psi = self.world.measurement_lists(i)
            p_i, v_i, psi_i, yaw_rate_i = self.world.odometry(i)
            # pre-serialized: 3N messages per step, each ~2x cheaper as bytes than as a Python message; the
            # odometry first: a realtime agent answers on its bearings, with the odometry if it is already here
            msgs = ((self.pub_odom[i], batching.ODOMETRY, rt.odometry_bytes(i, t, p_i, v_i, psi_i, yaw_rate_i)),
                    (self.pub_bearings[i], batching.BEARINGS, rt.bearings_bytes(i, step, t, ids, bearings, w, psi)),
                    (self.pub_prox[i], batching.PROXIMITY,
                     rt.proximity_bytes(i, step, t, prox_ids, prox_rel, prox_rel_v)))
            b = self.batch_of.get(i)
            for pub, kind, raw in msgs:
                if b is None:
                    yield pub, raw, step
                    continue
                if self.signer is not None:   # signed for the drone's own topic: the part is that message
                    raw = rt.signed(self.signer, self.topic_of[pub], raw, step)
                outboxes[b].add(i, kind, raw)
                if wanted(self.topic_of[pub]):
                    yield pub, raw, None
            if b is not None and i == self.batched[b][-1]:   # its process can start while we encode the next
                yield self.pub_batch[b], rt.step_batch_bytes(step, t, *outboxes[b].take()), None
        if wanted("/clock"):
            rt.set_stamp(self.msg_clock.clock, t)
            yield self.pub_clock, self.msg_clock, None

    def publish(self, pub, msg, step: int | None = None) -> None:
        """Publish `msg`; with --auth, a drone's input of `step` goes out signed."""
        if self.signer is not None and step is not None:
            msg = rt.signed(self.signer, pub.topic_name, msg, step)
        pub.publish(msg)
        self.published[pub] = self.published.get(pub, 0) + 1

    def publish_visuals(self, step: int, m: dict) -> None:
        t = step * self.dt
        rejected, missed = int(self.schedule.rejected.sum()), int(self.schedule.missed.sum())
        wanted = self.demand.wanted
        if wanted("/sim/metrics"):
            msg = Metrics(header=rt.header(t), step=int(step), lambda4=float(m["lambda4"]),
                          lambda5=float(m["lambda5"]), estimation_error=float(m["estimation_error"]),
                          formation_error=float(m["formation_error"]),
                          peak_speed=float(self.results.record.peak_speed), rejected_messages=rejected,
                          missed_steps=missed)
            self.publish(self.pub_metrics, msg)
        now = time.monotonic()
        if now - self.t_last_viz >= self.viz_period:
            self.t_last_viz = now
            p_hat = self.schedule.p_hat
            if wanted("/sim/ground_truth"):
                self.publish(self.pub_truth, ros_visuals.pose_array_bytes(self.world.p, t, self.world.psi))
            if wanted("/sim/estimates"):
                self.publish(self.pub_est, ros_visuals.pose_array_bytes(p_hat, t))
            if wanted("/sim/markers"):
                cam = self.world.camera if self.world.sensing else None
                self.publish(self.pub_markers, ros_visuals.markers(self.world.p, p_hat, self.graph.edges, t,
                                                                   psi=self.world.psi, camera=cam))
        if now - self.t_last_progress >= self.progress_period:
            self.t_last_progress = now
            print(f"progress t={t:.2f}/{self.steps_total * self.dt:.2f} s lambda4={m['lambda4']:.4g} "
                  f"est_err={m['estimation_error']:.4g} form_err={m[self.formation_key]:.4g} "
                  f"rejected={rejected} missed={missed}", flush=True)

    # ---------------------------------------------------------------------------------- stepping
    def start(self) -> None:
        self.status = "running"
        for name, pub in self.watched.items():   # the readers matched so far (demand.py: why also here)
            self.demand.matched(name, pub.get_subscription_count())
        self.t_run_wall = time.monotonic()
        self.get_logger().info("all agents ready: starting")
        print("all agents ready: starting", flush=True)
        self.watchdog.start(time.monotonic())
        self.begin_step(0)
        if self.mode == "realtime":
            # a fine timer polls the ticker's absolute schedule near each tick, a coarse one starts it
            # (scheduler.Ticker: why); on the steady clock (the node's clock is the system's, which may be stepped)
            steady = rcl_clock.Clock(clock_type=rcl_clock.ClockType.STEADY_TIME)
            self.ticker = Ticker(self.dt, time.monotonic())
            self.poll_fine = self.create_timer(self.dt / Ticker.POLLS_PER_STEP, self.on_tick, clock=steady)
            self.poll_window = self.create_timer(self.dt * (1.0 - Ticker.POLL_WINDOW), self.on_poll_window,
                                                 clock=steady)
            self.poll_window.cancel()

    def begin_step(self, step: int, messages=None) -> None:
        """Step `step` begins: its messages go out (`messages`: built ahead by close_step's `prepare`)."""
        self.schedule.begin(step, time.monotonic())
        self.send(self.measurement_messages(step) if messages is None else messages, step)

    def close_step(self, prepare: bool = False) -> None:
        """Step t is answered (lockstep) or its period is over (realtime): record the metrics at t (p(t),
        p_hat(t), |u(t)|, the order of engines.distributed), then integrate to t+1 unless t = T.

        `prepare` (realtime, every drone answered before the tick): the same, but step t+1's messages are
        only built (self.prepared), and the tick publishes them. Nothing that closing step t reads can change
        between the last answer and the tick (later answers to step t are repeats, and step t+1 is not out),
        so the run's numbers are those of closing at the tick; the World's step, the metrics and the encoding
        move off the agents' critical path, into the wait for the tick."""
        t = self.schedule.step
        self.latency.closed(t)
        m = self.results.step(t, self.schedule.cmds, self.world, self.schedule.p_hat, self.schedule.lambda4_hat)
        if m is not None:
            self.publish_visuals(t, m)
        cmds = self.schedule.advance()
        if t >= self.steps_total:
            self.end("completed", 0)
            return
        self.world.step(cmds, self.omega if self.world.sensing else None)
        if prepare:
            self.prepared = (t + 1, list(self.measurement_messages(t + 1)))
            return
        if self.mode == "lockstep" and self.recorded and not self.recorder_keeps_up(t + 1):
            self.recorder_wait = (t + 1, time.monotonic())
            self.schedule.deadline = None  # waiting for the recorder, not for the agents
            return
        self.begin_step(t + 1)

    def recorder_keeps_up(self, step: int) -> bool:
        return self.recorder_step is None or self.recorder_step >= step - RECORD_WINDOW

    def on_recorder_progress(self, msg) -> None:
        self.recorder_step = max(int(msg.data), self.recorder_step if self.recorder_step is not None else -1)
        if self.recorder_wait is not None and self.recorder_keeps_up(self.recorder_wait[0]) and not self.finished:
            step, self.recorder_wait = self.recorder_wait[0], None
            self.begin_step(step)

    def reject(self, i: int, why: str, what: str) -> None:
        self.rejected[why] += 1
        self.warnings.warn("reject", f"rejected StepDone on drone {i}'s topic: {why} ({what})")

    def on_own_topic_done(self, i: int, buf) -> None:
        """A batched drone's own step_done: its READY counts; its answers come in the batch (a copy here is a
        tool's; it is not verified, so that the batch's copy is not taken for a replay of it)."""
        try:
            status = ros_cdr.DECODERS["StepDone"](buf).status
        except (ValueError, struct_error):
            status = None   # malformed: the verifying handler counts it
        if status in (None, StepDone.READY):
            self.answer_of[i](buf)

    def on_answers(self, b: int, buf) -> None:
        """A batched process's answers: each part goes through its drone's step_done handler (verify, decode,
        on_step_done), as it would on the drone's own topic."""
        if self.finished:
            return
        try:
            received = batching.parts(ros_cdr.DECODERS["StepBatch"](buf))
        except (ValueError, struct_error) as exc:
            self.warnings.warn("malformed", f"process {self.batched[b][0]}-{self.batched[b][-1]}: undecodable "
                                            f"answers: {exc}")
            return
        for i, kind, part in received:
            if kind != batching.STEP_DONE or self.batch_of.get(i) != b:
                self.reject(i if 0 <= i < self.n else 0, "non_neighbor",
                            f"a part of kind {kind} in the answers of drones {self.batched[b]}")
                continue
            self.answer_of[i](part)

    def on_step_done(self, i: int, msg) -> None:
        if self.finished:
            return
        now = time.monotonic()
        if not self.schedule.in_window(int(msg.step)):
            # a step from the future is no sign of life, and must not overwrite the drone's reported counts
            return self.reject(i, "out_of_window", f"step {int(msg.step)} while at step {self.schedule.step}")
        self.watchdog.heard(i, now)
        if int(msg.id) != i or not (rt.finite(msg.velocity) and rt.finite(msg.p_hat)):
            return self.reject(i, "non_neighbor" if int(msg.id) != i else "non_finite", f"id {int(msg.id)}")
        if msg.status == msg.READY:
            if self.status == "discovering" and not self.ready[i]:
                self.ready[i] = True
                if all(self.ready) and self.all_matched():
                    self.start()
            return
        if self.status != "running":
            return
        step = int(msg.step)
        due = self.schedule.step
        used = self.schedule.answer(i, step, msg.velocity, msg.p_hat, msg.lambda4_hat, msg.rejected_messages,
                                    msg.odometry_missing)
        if used:
            self.omega[i] = float(msg.omega) if rt.finite([msg.omega]) else 0.0
        self.latency.step(step, now, due, used)
        if used and self.schedule.complete:
            if self.mode == "lockstep":
                self.close_step()
            elif self.schedule.step < self.steps_total and self.ticker.time_left(now) > Ticker.PREPARE_MIN_S:
                self.close_step(prepare=True)   # realtime: step t+1 waits for its tick, built

    def on_tick(self) -> None:
        """Realtime: when the period of step t is over, a drone that has not answered step t missed its
        deadline: its previous command is held (and its previous estimate kept)."""
        if self.finished or not self.ticker.step(time.monotonic()):
            return
        self.poll_fine.cancel()      # until shortly before the next tick
        self.poll_window.reset()
        self.schedule.expire()
        if self.prepared is None:
            self.close_step()
            return
        step, messages = self.prepared
        self.prepared = None
        self.begin_step(step, messages)

    def on_poll_window(self) -> None:
        """Realtime: the next tick is near: poll it finely."""
        self.poll_window.cancel()
        self.poll_fine.reset()

    def all_matched(self) -> bool:
        """Every agent's measurement topics matched; with a recorder, also its reader on each recorded topic
        we publish, and its progress heard (it has subscribed to every recorded topic)."""
        measured = self.pub_bearings + self.pub_prox + self.pub_odom
        own = [p for k, p in enumerate(measured) if k % self.n not in self.batch_of]   # the agents read these
        if not all(pub.get_subscription_count() >= 1 for pub in own + self.pub_batch):
            return False
        if not all(sub.get_publisher_count() >= 1 for sub in self.sub_batch):
            return False
        if not self.recorded:
            return True
        pubs = measured + [self.pub_clock, self.pub_metrics, self.pub_truth, self.pub_est, self.pub_markers]
        agent_side = {p.topic_name for p in own}
        return self.recorder_step is not None and all(
            p.get_subscription_count() >= (p.topic_name in agent_side) + 1 for p in pubs if p.topic_name in self.recorded)

    def on_watchdog(self) -> None:
        if self.finished:
            return
        discovering = self.status == "discovering"
        if discovering and all(self.ready) and self.all_matched():
            self.start()
            return
        if self.recorder_wait is not None and time.monotonic() - self.recorder_wait[1] > self.schedule.step_timeout:
            # the recorder is stuck or dead: the run goes on (the bag will miss messages, summary.json says so)
            self.get_logger().error(f"recorder silent for {self.schedule.step_timeout:g} s: not waiting for it")
            step, self.recorder_wait, self.recorded = self.recorder_wait[0], None, set()
            self.begin_step(step)
        alarm = self.watchdog.step(time.monotonic(), self.ready, None if discovering else self.schedule)
        if alarm is not None:
            self.fault = alarm.fault
            self.end(alarm.status, alarm.code, alarm.error)

    # ---------------------------------------------------------------------------------- the end
    def end(self, status: str, code: int, error: str = "") -> None:
        if self.finished:
            return
        self.status, self.error = status, error
        if error:
            self.get_logger().error(error)
            print(f"error: {error}", file=sys.stderr, flush=True)
        self.finish()
        self.exit_code = code

    def finish(self) -> None:
        """Write what was simulated so far (also on SIGINT/SIGTERM)."""
        if self.finished:
            return
        self.finished = True
        if self.status in ("running", "discovering"):
            self.status = "interrupted"
        wall = time.monotonic() - (self.t_run_wall or time.monotonic())
        if not self.out_dir:
            return
        s, ticker = self.schedule, self.ticker
        run = {"status": self.status, "error": self.error, "fault": self.fault, "mode": self.mode,
               "method": self.method, "n": self.n, "graph": self.graph.name, "edges": self.graph.edge_list(),
               "rate_hz": 1.0 / self.dt, "dt": self.dt, "rounds": self.dist.rounds}
        result = sim_result(run=run, step=s.step, steps_total=self.steps_total, dt=self.dt, wall=wall,
                            final=self.results.final(self.world, s.p_hat), rejected=s.rejected, missed=s.missed,
                            odometry_missing=s.odometry_missing,
                            missed_steps=s.missed_steps, latency_s=self.latency.samples,
                            tick_late_s=ticker.lateness if ticker else [],
                            sim_overruns=ticker.overruns if ticker else 0, lambda4_hat=s.lambda4_hat)
        result["published"] = {pub.topic_name: k for pub, k in self.published.items()}
        result["sim_rejected_by_reason"] = dict(self.rejected)
        if self.verified is not None:   # --auth: the answers that verified, by topic
            result["sim_accepted"] = dict(self.verified)
        self.results.write(self.out_dir, result)


def main(args=None) -> int:
    return run_node(SimNode, args)
