"""ROS 2 node of one drone: wiring around `bearing_as_agent.distributed.agent.Agent` (no maths here).

Node `agent` in namespace `/drone_<id>`: one OS process per drone, or several drones' nodes in one process
(agent_group.py, the bringup's --agents-per-process), which hand their states to each other in memory
(local_exchange.py: a co-hosted neighbour's /drone_<j>/state is not subscribed to; every state still goes out
on DDS). It subscribes only to its own
measurements (/drone_<id>/bearings, /drone_<id>/proximity), its odometry (/drone_<id>/odom, nav_msgs/Odometry:
the measured velocity that the observer (8) integrates) and its graph neighbours' /drone_<j>/state;
it publishes /drone_<id>/state (for the neighbours), /drone_<id>/step_done (command + estimate, for the
simulator), /drone_<id>/cmd_vel (geometry_msgs/TwistStamped, frame `world` (ENU), at every control step: the
velocity command a vehicle's flight stack takes; angular.z is the yaw rate omega_i of the sensing model, 0
with the paper's omnidirectional sensor) and /drone_<id>/estimate (PointStamped, ~10 Hz). In realtime, state,
cmd_vel and estimate go out only while someone reads them (demand.py), and in a composed process the
measurements and answers travel in one StepBatch per step and process (batching.py): the drone's own
measurement topics are then not subscribed to, and its step_done carries only READY (and the answers while a
tool reads it).

Parameters (ROS parameters, loadable from a ROS-format YAML, `/**: ros__parameters:`): `id`, `graph` /
`edges` (the graph fixes the neighbours, their degrees and the Laplacian bound the Agent needs), `neighbors`
(optional; checked against the graph), `method` as|clf, `mode` lockstep|realtime, `monitor_every` (steps
between estimate publications; default ~10 Hz), `record_topics` (topics a recorder stores: our publishers on
them wait for its reader before the first message), and every field of core.params.Params (`dt` is also the
control period) and distributed.config.DistParams (gains, rounds, ...). The desired formation is the default
one (core.scenario.desired_formation), the World's. The initial estimate is drone id's share of
core.scenario.initial_conditions(seed), as in every other backend.

lockstep: step t is computed when the measurements and the odometry of step t are here; round r (0..R-1) when
every neighbour's message of the previous round is here (round 0 of step t uses round R-1 of step t-1).
Messages that arrive early are kept (reliable QoS), so the agent's inputs do not depend on arrival order.
realtime: each measurement is answered at once with the neighbours' latest messages (one round per step) and
the odometry of the same step if it is here.
Both rules live in distributed/protocol.py (Lockstep, Realtime), shared with the in-process network.
Odometry belongs to the step of its stamp (t = step dt, ros_transport.stamp_step). An odometry message that is
unusable (wrong frames, non-finite velocity) is rejected and counted, and its step goes on without odometry:
the Agent counts the missing measurement (odometry_missing_steps) and never integrates an older velocity.

Every neighbour message is checked before the Agent sees it (sender, sizes, finiteness, a step within the
window of the drone's own current step, (step, round) newer than the last one accepted from that sender --
in lockstep, of a round still to run and not sent before: protocol.Lockstep.admit); measurements and odometry
of a step outside the window are rejected too (`out_of_window`). Rejections are counted by reason, logged
(once a second per kind: rt.Warnings), reported to the simulator in each StepDone, and printed by reason at
exit.
"""
from __future__ import annotations

if __name__ == "__main__":  # before the heavy imports below: a stop during start-up is a clean exit 0
    from bearing_as_agent.node_lifetime import catch_stop_signals

    catch_stop_signals()

import json
import sys
import time
from functools import partial

import numpy as np
from bearing_as_msgs.msg import Bearings, NeighborState, Proximity, StepDone
from geometry_msgs.msg import PointStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.parameter import Parameter

from bearing_as_agent import batching
from bearing_as_agent import ros_transport as rt
from bearing_as_agent.core import cbf
from bearing_as_agent.core.params import METHODS
from bearing_as_agent.core.scenario import initial_conditions
from bearing_as_agent.core.sensing import initial_headings
from bearing_as_agent.demand import Demand
from bearing_as_agent.distributed.agent import make_agent
from bearing_as_agent.distributed.messages import Inbox
from bearing_as_agent.distributed.protocol import Lockstep, Realtime
from bearing_as_agent.keystore import SIM, drone
from bearing_as_agent.node_lifetime import run_node


class AgentNode(Node):
    def __init__(self, namespace: str | None = None, local=None, batch=None):
        """`local`: the process's LocalExchange (agent_group.py), or None (every neighbour over DDS); `batch`:
        the process's batching.BatchPort (its measurements and answers travel in one StepBatch per step and
        process, realtime only), or None (the drone's own topics)."""
        super().__init__("agent", namespace=namespace)  # None: the process's `-r __ns:=` remap decides
        params, dist = rt.declare_method_parameters(self)
        self.id = int(rt.declare(self, "id", -1))
        n = params.n
        if not 0 <= self.id < n:
            raise ValueError(f"parameter id must be in 0..{n - 1}, got {self.id}")
        graph = rt.declare_graph(self, n)
        self.method = str(rt.declare(self, "method", "as"))
        self.mode = str(rt.declare(self, "mode", "lockstep"))
        # the estimate is for people and tools (the simulator gets it in step_done): ~10 Hz of steps is enough
        # (each publish costs ~30-50 us of CPU in rclpy); cmd_vel goes out at every step (a vehicle needs it)
        monitor_every = int(rt.declare(self, "monitor_every", 0))
        nb = self.declare_parameter("neighbors", Parameter.Type.INTEGER_ARRAY).value
        if self.mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be lockstep or realtime, got {self.mode!r}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        self.neighbors = list(graph.neighbors[self.id])
        self.neighbor_set = frozenset(self.neighbors)
        if nb is not None and sorted(int(j) for j in nb) != self.neighbors:
            raise ValueError(f"parameter neighbors {list(nb)} of drone {self.id} disagrees with graph "
                             f"{graph.name} (neighbours {self.neighbors})")
        _, p_hat0 = initial_conditions(params.seed, params)
        # the World's initial headings (the same rule, from the same initial estimates)
        psi0 = float(initial_headings(params.initial_heading, p_hat0, graph.edges)[self.id])
        self.rounds = dist.rounds if self.mode == "lockstep" else 1
        # make_agent adds what the graph fixes (neighbours' degrees, the Laplacian bound) to the contract
        self.agent = make_agent(graph, self.id, params, p_hat0[self.id], method=self.method,
                                dist=dist.replace(rounds=self.rounds), seed=params.seed, psi0=psi0)
        # Gate in front of the Agent: the same checks as its own Inbox, applied on arrival, so that the
        # lockstep buffer below only ever holds valid messages (and each rejection is counted once).
        self.gate = Inbox(self.id, self.neighbors, self.agent.n_consensus, dist.silent_steps,
                          self.agent.layout.x_len)
        self.dt = params.dt
        if params.cbf:
            cbf.warm_up()  # before READY: the LP solver's first call outlasts a lockstep step timeout
        self.monitor_every = monitor_every if monitor_every > 0 else max(1, int(round(0.1 / self.dt)))

        self.warnings = rt.Warnings(self.get_logger())   # rejections: counted always, logged 1/s per kind
        qos = rt.qos_for(self.mode, depth=max(100, 4 * self.rounds))
        i = self.id
        raw = bool(rt.declare(self, "raw_decode", True))  # read received messages with ros_cdr (cheaper)
        # --auth: this drone's signing key and everyone's public keys; every input must verify (signing.py)
        auth = rt.declare_auth(self, n, [drone(i)])
        self.signer = auth.signers[drone(i)] if auth else None
        self.verified = auth.verifier.accepted if auth else None

        def checked(owner):
            return rt.verifier(auth, owner, self.in_window, self.reject_signed) if auth else None

        inputs = ((Bearings, "bearings", self.on_bearings, batching.BEARINGS),
                  (Proximity, "proximity", self.on_proximity, batching.PROXIMITY),
                  (Odometry, "odom", self.on_odometry, batching.ODOMETRY))
        self.batch = batch if batch is not None and batching.batches(batch.ids, self.mode) else None
        if self.batch is not None:   # each part read and audited as its own topic's message would be
            self.batch.join(i, {kind: rt.raw_handler(cls.__name__, rt.topic(i, leaf), on, self.reject, checked(SIM))
                                for cls, leaf, on, kind in inputs})
        else:
            for cls, leaf, on, _ in inputs:
                rt.subscribe(self, cls, rt.topic(i, leaf), on, qos, raw, self.reject, checked(SIM))
        # co-hosted neighbours' states come in memory (local_exchange.py), the others' over DDS
        self.local = local if local is not None and local.hosts(i) else None
        self.local_nbrs = self.local.local(self.neighbors) if self.local else ()
        if self.local:
            self.local.join(i, self.on_local_message)
        self.state_subs = [rt.subscribe(self, NeighborState, rt.topic(j, "state"),
                                        lambda msg, j=j: self.on_state(j, msg), qos, raw, self.reject,
                                        checked(drone(j)))
                           for j in self.neighbors if j not in self.local_nbrs]
        # realtime: what only tools (or a remote neighbour) read goes out only while someone reads it
        # (demand.py); a batched answer's own topic has the simulator's reader, which takes the batch instead
        self.demand = Demand()
        ev = (lambda leaf: rt.matched_events(self.demand, leaf)) if self.mode == "realtime" else (lambda leaf: None)
        self.pub_state = self.create_publisher(NeighborState, rt.topic(i, "state"), qos, event_callbacks=ev("state"))
        self.pub_done = self.create_publisher(StepDone, rt.topic(i, "step_done"),
                                              rt.qos_lockstep() if self.mode == "lockstep" else qos,
                                              event_callbacks=ev("step_done"))
        self.pub_cmd = self.create_publisher(TwistStamped, rt.topic(i, "cmd_vel"), rt.qos_realtime(),
                                             event_callbacks=ev("cmd_vel"))
        self.pub_est = self.create_publisher(PointStamped, rt.topic(i, "estimate"), rt.qos_realtime(),
                                             event_callbacks=ev("estimate"))
        self.watched = {}   # demand key -> publisher
        if self.mode == "realtime":
            self.watched = {"state": self.pub_state, "cmd_vel": self.pub_cmd, "estimate": self.pub_est}
            if self.batch is not None:
                self.watched["step_done"] = self.pub_done
            for key in self.watched:
                self.demand.watch(key, 1 if key == "step_done" else 0)
        self.StepDone = StepDone
        # the state, the answer and the command go out pre-serialized (ros_transport.state_bytes: why); the
        # ~10 Hz estimate as one message object, refilled at every publication (ros_transport: why)
        self.msg_est = PointStamped()
        self.msg_est.header.frame_id = rt.WORLD_FRAME

        recorded = set(t for t in str(rt.declare(self, "record_topics", "")).split(",") if t)
        base = {self.pub_state: len(self.neighbors) - len(self.local_nbrs), self.pub_done: 1, self.pub_cmd: 0,
                self.pub_est: 0}
        # a recorder adds one reader on each recorded topic: wait for it, so that it stores every message
        self.readers_needed = {pub: k + (pub.topic_name in recorded) for pub, k in base.items()}
        self.published = dict.fromkeys(base, 0)  # messages per publisher, for summary.json's "record"
        self.exit_code = None
        self.protocol = (Lockstep(i, self.neighbors, self.rounds, kinds=("bearings", "proximity", "odom"))
                         if self.mode == "lockstep" else Realtime(optional=("odom",), dt=self.dt))
        self.initial_sent = False
        self.is_ready = False
        self.advancing = False
        self.ready_sent = False
        self.started = False
        self.ready_timer = self.create_timer(0.2, self.on_ready_timer)
        self.get_logger().info(f"drone {i}: neighbours {self.neighbors} (in memory: {list(self.local_nbrs)}), "
                               f"method {self.method}, mode "
                               f"{self.mode}, rounds {self.rounds}, signed messages {'on' if auth else 'off'}, "
                               f"batched {'on' if self.batch is not None else 'off'}")

    @property
    def rejected(self) -> int:
        return self.gate.rejected_total + self.agent.inbox.rejected_total

    # ----------------------------------------------------------------------------------- discovery
    def links_matched(self) -> bool:
        return (all(pub.get_subscription_count() >= k for pub, k in self.readers_needed.items())
                and all(s.get_publisher_count() >= 1 for s in self.state_subs)
                and (self.batch is None or self.batch.matched()))

    def publish(self, pub, msg, step: int | None = None, rnd: int = 0) -> None:
        """Publish `msg`; with --auth, a message of `step` / round `rnd` goes out signed. (Whether a topic is
        read at all, self.demand, the callers ask.)"""
        if self.signer is not None and step is not None:
            msg = rt.signed(self.signer, pub.topic_name, msg, step, rnd)
        pub.publish(msg)
        self.published[pub] += 1

    def answer(self, msg, step: int) -> None:
        """The StepDone of `step`: in the process's batch (and on the drone's topic only if a tool reads it),
        or on the drone's topic."""
        if self.batch is None:
            return self.publish(self.pub_done, msg, step, self.StepDone.DONE)
        if self.signer is not None:
            msg = rt.signed(self.signer, self.pub_done.topic_name, msg, step, self.StepDone.DONE)
        self.batch.answer(self.id, msg)
        if self.demand.wanted("step_done"):
            self.pub_done.publish(msg)
            self.published[self.pub_done] += 1

    def finish(self) -> None:
        """One line in the log with the messages published per topic (the bringup's record counts), one with
        the steps it had no odometry for."""
        print("published " + json.dumps({pub.topic_name: k for pub, k in self.published.items()}), flush=True)
        print(f"odometry missing {self.agent.odometry_missing_steps} steps", flush=True)
        print(f"rejected drone {self.id} " + json.dumps(self.rejected_by_reason()), flush=True)
        if self.verified is not None:   # --auth: the messages that verified, by topic
            print(f"accepted drone {self.id} " + json.dumps(self.verified), flush=True)

    def rejected_by_reason(self) -> dict:
        return {k: self.gate.rejected[k] + self.agent.inbox.rejected[k] for k in self.gate.rejected}

    def on_ready_timer(self) -> None:
        """Once every link is matched: send the initial message (step 0, round 0) -- once with reliable QoS,
        repeatedly with best effort -- and announce READY when every neighbour's initial message is here."""
        if self.started:
            self.ready_timer.cancel()
            return
        if not self.links_matched():
            return
        for key, pub in self.watched.items():   # the readers matched so far (demand.py: why also here)
            self.demand.matched(key, pub.get_subscription_count())
        if not self.initial_sent or self.protocol.repeats_initial:
            msg = self.agent.initial_message() if not self.initial_sent else self.initial
            self.initial = msg
            self.initial_sent = True
            self.send_state(msg, 0.0)
        if self.ready():
            self.announce_ready()

    def announce_ready(self) -> None:
        self.protocol.start_clock(time.monotonic())
        ready = self.StepDone(header=rt.header(0.0), id=self.id, step=0, status=self.StepDone.READY)
        ready.lambda4_hat = float("nan")
        self.publish(self.pub_done, ready, 0, self.StepDone.READY)
        self.ready_sent = True

    # ---------------------------------------------------------------------------------- reception
    def reject(self, what: str) -> None:
        self.gate.rejected["size"] += 1  # a measurement problem: counted with the malformed messages
        self.warnings.warn("reject", f"rejected {what} (total {self.rejected})")

    def reject_signed(self, why: str) -> None:
        self.gate.rejected[why] += 1
        self.warnings.warn("signed", f"rejected a signed message: {why} (total {self.rejected})")

    def in_window(self, step: int) -> bool:
        self.gate.at(self.protocol.current_step(time.monotonic()))
        return self.gate.in_window(step)

    def outside_window(self, step: int, what: str) -> bool:
        """A message of a step too far ahead of this drone's own (messages.WINDOW_STEPS): rejected, counted."""
        if self.in_window(step):
            return False
        self.gate.rejected["out_of_window"] += 1
        self.warnings.warn("window", f"rejected {what} of step {step}: out of window (drone at step "
                                     f"{self.gate.step}; total {self.rejected})")
        return True

    def ready(self) -> bool:
        """Our initial message is out and every neighbour's is here: the Agent can take a step (once true,
        true for good: the gate forgets no sender)."""
        if not self.is_ready:
            self.is_ready = self.initial_sent and all(j in self.gate.latest for j in self.neighbors)
        return self.is_ready

    def too_early(self, what: str) -> bool:
        """A measurement before READY (a measurement node that does not wait for it): ignored, not counted."""
        if self.ready():
            return False
        self.warnings.warn("early", f"ignored {what} before READY (neighbours not heard yet)")
        return True

    def on_bearings(self, msg) -> None:
        why = rt.check_measurement(msg, self.id, self.neighbor_set)
        if why:
            return self.reject(f"bearings: {why}")
        if self.outside_window(int(msg.step), "bearings") or self.too_early("bearings"):
            return
        if not self.ready_sent:   # a measurement came before the READY timer: READY still precedes DONE
            self.announce_ready()
        self.started = True
        self.protocol.sense(int(msg.step), "bearings", msg)
        self.advance()

    def on_proximity(self, msg) -> None:
        why = rt.check_measurement(msg, self.id, self.neighbor_set)
        if why:
            return self.reject(f"proximity: {why}")
        if self.outside_window(int(msg.step), "proximity") or self.too_early("proximity"):
            return
        self.protocol.sense(int(msg.step), "proximity", msg)
        self.advance()

    def on_odometry(self, msg) -> None:
        if self.too_early("odometry"):
            return
        step = rt.stamp_step(msg.header, self.dt)
        if self.outside_window(step, "odometry"):
            return
        why = rt.check_odometry(msg, self.id)
        if why:
            self.reject(f"odometry: {why}")
            msg = None          # its step goes on without odometry (module docstring)
        self.protocol.sense(step, "odom", msg)
        self.advance()

    def send_state(self, message, t: float) -> None:
        """Our state to the neighbours: on DDS (the other processes' neighbours, tools), and in memory to the
        co-hosted ones. Batched (realtime), both once the process has answered its whole batch
        (BatchPort.later: why), so that every neighbour, co-hosted or not, answers step t with the states of
        step t - 1, whatever its place in the batch."""
        if self.batch is not None:
            return self.batch.later(partial(self._send_state, message, t))
        self._send_state(message, t)

    def _send_state(self, message, t: float) -> None:
        if self.demand.wanted("state"):
            self.publish(self.pub_state, rt.state_bytes(message, t), message.step, message.round)
        if self.local_nbrs:
            self.local.post(self.id, message, self.local_nbrs)

    def on_state(self, j: int, msg) -> None:
        self.on_message(j, rt.message_from_state(msg))

    def on_message(self, j: int, message, local: bool = False) -> None:
        """Neighbour j's NeighborMessage, from DDS (on_state) or in memory from a co-hosted agent (`local`)."""
        if self.protocol.repeated_initial(message, j in self.gate.latest):
            return
        self.gate.at(self.protocol.current_step(time.monotonic()))
        if message.sender != j:
            why = "non_neighbor"
        elif local and not self.protocol.messages_start_rounds:
            # realtime, in memory: the message is a co-hosted Agent's own, and the Agent audits every message
            # of its round in full (its Inbox: sizes, finite numbers), so the gate keeps only the order rules
            # (window, newer than the sender's last) that decide what goes to the round
            why = self.gate.order_reason(message)
            if why is None:
                self.gate.latest[j] = message
        else:
            why = self.protocol.admit(self.gate, message)
        if why is not None:
            self.gate.rejected[why] += 1
            self.warnings.warn("state", f"rejected message on /drone_{j}/state: {why} (sender {message.sender}, "
                                        f"step {message.step}, round {message.round}; total {self.rejected})")
            return
        self.protocol.receive(message)
        if self.protocol.messages_start_rounds:   # realtime: only a step's measurements start its round
            self.advance()

    def on_local_message(self, j: int, message) -> None:
        self.on_message(j, message, local=True)

    # ------------------------------------------------------------------------------------- stepping
    def advance(self) -> None:
        """Run every round whose inputs are complete (several may be, if messages came early). Not re-entered:
        a co-hosted neighbour's answer, delivered in memory while this loop sends our state, is taken by the
        loop's next protocol.step()."""
        if self.advancing:
            return
        self.advancing = True
        try:
            self._advance()
        finally:
            self.advancing = False

    def _advance(self) -> None:
        while (rnd := self.protocol.step()) is not None:
            meas = (rt.measurements_from_msgs(rnd.sensed["bearings"], rnd.sensed["proximity"], rnd.sensed["odom"])
                    if rnd.round == 0 else None)  # the Agent takes the measurements on round 0
            u, message = self.agent.step(meas, rnd.messages, self.protocol.current_step(time.monotonic()))
            t = rnd.step * self.dt
            if u is not None:   # the answer first: its deadline is now, the neighbours' is the next step
                self.publish_answer(rnd.step, t, u)
            self.send_state(message, t)

    def publish_answer(self, step: int, t: float, u) -> None:
        u = np.asarray(u, dtype=float)
        p_hat = self.agent.p_hat
        omega = float(self.agent.omega)
        self.answer(rt.step_done_bytes(self.id, step, t, self.StepDone.DONE, u, p_hat, self.agent.lambda4_hat,
                                       self.rejected, omega, self.agent.odometry_missing_steps), step)
        if self.demand.wanted("cmd_vel"):
            self.publish(self.pub_cmd, rt.twist_bytes(t, u, omega), step)
        if step % self.monitor_every or not self.demand.wanted("estimate"):
            return
        est = self.msg_est
        rt.set_stamp(est.header.stamp, t)
        est.point.x, est.point.y, est.point.z = float(p_hat[0]), float(p_hat[1]), float(p_hat[2])
        self.publish(self.pub_est, est)


def main(args=None) -> int:
    return run_node(AgentNode, args)


if __name__ == "__main__":
    sys.exit(main())
