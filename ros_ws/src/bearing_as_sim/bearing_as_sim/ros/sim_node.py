"""ROS 2 simulator node: stands in for the physical drones. Wiring around `bearing_as_sim.world.World`.

It publishes each drone's measurements (/drone_<i>/bearings, /drone_<i>/proximity), collects the agents'
answers (/drone_<i>/step_done: command + estimate) and integrates the world with them; it publishes /clock,
the ground truth and the estimates (PoseArray), RViz markers and the exact metrics (/sim/metrics).

Modes (parameter `mode`):
- lockstep: step t is published, and the world advances only when every agent answered step t. No message
  may be lost (reliable QoS), so the run is deterministic and equals the in-process backend. An agent that
  does not answer within `step_timeout` s is named and the run stops (exit code 3).
- realtime: a wall-clock timer at `rate` Hz advances the world with the latest command of each drone; an
  answer that has not arrived by the next tick is a missed deadline (the previous command is held). An
  agent silent for `liveness_timeout` s is named and the run stops (exit code 3).

At the end (duration reached, a fault, or SIGINT/SIGTERM) `finish()` writes `<out_dir>/series.npz` and
`<out_dir>/sim_result.json` with what was simulated so far; the bringup turns them into summary.json.
"""
from __future__ import annotations

import json
import os
import sys
import time

import numpy as np
from rclpy.node import Node

from bearing_as_agent import ros_transport as rt
from bearing_as_sim.engines import record as sim_record

EXIT_AGENT_DEAD = 3
EXIT_DISCOVERY = 4


class SimNode(Node):
    def __init__(self):
        super().__init__("sim")
        from bearing_as_agent.core.graphs import make_graph, parse_edges

        from bearing_as_sim.engines.world import World

        self.params, self.dist = rt.declare_method_parameters(self)
        p = self.params
        self.graph_name = str(rt.declare(self, "graph", "cycle"))
        edges = str(rt.declare(self, "edges", ""))
        self.method = str(rt.declare(self, "method", "as"))
        self.mode = str(rt.declare(self, "mode", "lockstep"))
        self.rate = float(rt.declare(self, "rate", 0.0)) or (100.0 if self.mode == "lockstep" else 50.0)
        self.out_dir = str(rt.declare(self, "out_dir", ""))
        self.step_timeout = float(rt.declare(self, "step_timeout", 1.5))
        self.liveness_timeout = float(rt.declare(self, "liveness_timeout", 1.5))
        self.discovery_timeout = float(rt.declare(self, "discovery_timeout", 60.0))
        self.record_every = int(rt.declare(self, "record_every", 1))
        self.viz_period = float(rt.declare(self, "viz_period", 0.1))  # wall seconds between RViz updates
        self.progress_period = float(rt.declare(self, "progress_period", 1.0))
        if self.mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be lockstep or realtime, got {self.mode!r}")
        if self.method not in ("as", "clf"):
            raise ValueError(f"method must be as or clf, got {self.method!r}")
        if self.rate <= 0 or self.record_every < 1 or self.step_timeout <= 0:
            raise ValueError("rate, record_every and step_timeout must be positive")
        graph = make_graph("custom", p.n, parse_edges(edges, p.n)) if edges else make_graph(self.graph_name,
                                                                                           p.n)
        self.graph = graph
        self.n = p.n
        self.dt = 1.0 / self.rate
        if abs(self.dt - p.dt) > 1e-12:  # the control period is the Euler step
            self.params = p = p.replace(dt=self.dt).validate()
        self.steps_total = p.steps
        self.world = World(graph, p, p.seed)
        self.record = sim_record.Recorder(self.n, self.record_every)
        self.p_final = self.p_hat_final = None
        self.fault = None
        self.tick_grace = False
        self.sim_overruns = 0               # realtime: ticks at which the simulator itself was late
        self.missed_steps: list[int] = []  # realtime: steps with at least one missed answer

        qos = rt.qos_for(self.mode)
        from bearing_as_msgs.msg import Bearings, Metrics, Proximity, StepDone
        from geometry_msgs.msg import PoseArray
        from rosgraph_msgs.msg import Clock
        from visualization_msgs.msg import MarkerArray

        self.pub_bearings = [self.create_publisher(Bearings, rt.topic(i, "bearings"), qos) for i in range(self.n)]
        self.pub_prox = [self.create_publisher(Proximity, rt.topic(i, "proximity"), qos) for i in range(self.n)]
        raw = bool(rt.declare(self, "raw_decode", True))
        for i in range(self.n):
            # default argument binds i: one closure per drone, so the callback knows the topic's drone
            rt.subscribe(self, StepDone, rt.topic(i, "step_done"), lambda msg, i=i: self.on_step_done(i, msg),
                         rt.qos_lockstep() if self.mode == "lockstep" else qos, raw,
                         lambda why, i=i: self.get_logger().warn(f"drone {i}: {why}", throttle_duration_sec=1.0))
        self.msg_b = [Bearings() for _ in range(self.n)]  # reused every step (ros_transport: why)
        self.msg_p = [Proximity() for _ in range(self.n)]
        self.msg_clock = Clock()
        self.pub_clock = self.create_publisher(Clock, "/clock", 10)
        self.pub_metrics = self.create_publisher(Metrics, "/sim/metrics", rt.qos_visual())
        self.pub_truth = self.create_publisher(PoseArray, "/sim/ground_truth", rt.qos_visual())
        self.pub_est = self.create_publisher(PoseArray, "/sim/estimates", rt.qos_visual())
        self.pub_markers = self.create_publisher(MarkerArray, "/sim/markers", rt.qos_visual())

        # run state
        self.exit_code = None
        self.status = "discovering"
        self.error = ""
        self.step = 0
        self.ready = [False] * self.n
        self.answered = np.zeros(self.n, dtype=bool)
        self.cmds = np.zeros((self.n, 3))
        self.p_hat = np.array(self.world.p_hat0, dtype=float)  # p_hat(t): the estimates at the current step
        self.p_hat_next = self.p_hat.copy()                     # p_hat(t+1), from the answers to step t
        self.lambda4_hat = np.full(self.n, np.nan)
        self.rejected = np.zeros(self.n, dtype=np.int64)
        self.last_heard = np.zeros(self.n)
        self.last_done_step = np.full(self.n, -1, dtype=np.int64)
        self.missed = np.zeros(self.n, dtype=np.int64)
        self.latency = []  # seconds from publishing step t's measurements to StepDone(t)
        self.pub_wall = {}
        self.tick_late = []
        self.t_start_wall = time.monotonic()
        self.t_run_wall = None
        self.t_last_progress = 0.0
        self.t_last_viz = 0.0
        self.deadline = None
        self.finished = False
        self.create_timer(0.1, self.on_watchdog)
        self.get_logger().info(f"sim: n={self.n} graph={graph.name} method={self.method} mode={self.mode} "
                               f"rate={self.rate:g} Hz steps={self.steps_total}")

    # --------------------------------------------------------------------------------- publishing
    def publish_measurements(self, step: int) -> None:
        t = step * self.dt
        for i in range(self.n):
            ids, bearings, vel, prox_ids, prox_rel = rt.measurement_arrays(self.world.measurements(i))
            self.pub_bearings[i].publish(rt.bearings_msg(i, step, t, ids, bearings, vel, self.msg_b[i]))
            self.pub_prox[i].publish(rt.proximity_msg(i, step, t, prox_ids, prox_rel, self.msg_p[i]))
        self.pub_wall[step] = time.monotonic()
        rt.set_stamp(self.msg_clock.clock, t)
        self.pub_clock.publish(self.msg_clock)

    def publish_visuals(self, step: int, m: dict) -> None:
        from bearing_as_msgs.msg import Metrics

        from bearing_as_sim.ros import visuals as ros_visuals

        t = step * self.dt
        msg = Metrics(header=rt.header(t), step=int(step), lambda4=float(m["lambda4"]),
                      lambda5=float(m["lambda5"]), estimation_error=float(m["estimation_error"]),
                      formation_error=float(m["formation_error"]), peak_speed=float(self.record.peak_speed),
                      rejected_messages=int(self.rejected.sum()), missed_steps=int(self.missed.sum()))
        self.pub_metrics.publish(msg)
        now = time.monotonic()
        if now - self.t_last_viz >= self.viz_period:
            self.t_last_viz = now
            self.pub_truth.publish(ros_visuals.pose_array(self.world.p, t))
            self.pub_est.publish(ros_visuals.pose_array(self.p_hat, t))
            self.pub_markers.publish(ros_visuals.markers(self.world.p, self.p_hat, self.graph.edges, t))
        if now - self.t_last_progress >= self.progress_period:
            self.t_last_progress = now
            print(f"progress t={t:.2f}/{self.steps_total * self.dt:.2f} s lambda4={m['lambda4']:.4g} "
                  f"est_err={m['estimation_error']:.4g} form_err={m['formation_error']:.4g} "
                  f"rejected={int(self.rejected.sum())} missed={int(self.missed.sum())}", flush=True)

    # ---------------------------------------------------------------------------------- stepping
    def start(self) -> None:
        self.status = "running"
        self.t_run_wall = time.monotonic()
        self.get_logger().info("all agents ready: starting")
        print("all agents ready: starting", flush=True)
        self.last_heard[:] = time.monotonic()
        self.begin_step(0)
        if self.mode == "realtime":
            # A fine timer polls an absolute schedule instead of a timer at dt: rcl timers fire a late
            # period's callback immediately after the late one, which would close the next step before any
            # agent could answer it (measured: bursts of missed deadlines with all latencies < 20 ms).
            self.next_tick = time.monotonic() + self.dt
            self.create_timer(self.dt / 5.0, self.on_tick)

    def begin_step(self, step: int) -> None:
        self.step = step
        self.answered[:] = False
        self.deadline = time.monotonic() + self.step_timeout
        self.publish_measurements(step)

    def close_step(self) -> None:
        """Step t is answered (lockstep) or its period is over (realtime): record the metrics at t (p(t),
        p_hat(t), |u(t)|, the order of distributed_backend._run), then integrate to t+1 unless t = T."""
        t = self.step
        cmds = self.cmds.copy()
        self.record.speed(cmds)
        if self.record.wants(t, self.steps_total):
            m = self.world.metrics(self.p_hat)
            self.record.add(t * self.dt, m, self.lambda4_hat)
            self.p_final, self.p_hat_final = self.world.p.copy(), self.p_hat.copy()
            self.publish_visuals(t, m)
        self.p_hat = self.p_hat_next.copy()
        if t >= self.steps_total:
            self.end("completed", 0)
            return
        self.world.step(cmds)
        self.begin_step(t + 1)

    def on_step_done(self, i: int, msg) -> None:
        if self.finished:
            return
        now = time.monotonic()
        self.last_heard[i] = now
        if int(msg.id) != i or not (rt.finite(msg.velocity) and rt.finite(msg.p_hat)):
            self.get_logger().warn(f"rejected malformed StepDone on drone {i}'s topic")
            return
        if msg.status == msg.READY:
            if self.status == "discovering" and not self.ready[i]:
                self.ready[i] = True
                if all(self.ready) and self.all_matched():
                    self.start()
            return
        if self.status != "running":
            return
        step = int(msg.step)
        self.rejected[i] = int(msg.rejected_messages)
        if step != self.step or self.answered[i]:
            if self.mode == "realtime" and step < self.step and step in self.pub_wall:
                self.latency.append(now - self.pub_wall[step])  # late (counted as missed): its latency counts
            return
        self.answered[i] = True
        self.cmds[i] = msg.velocity
        self.p_hat_next[i] = msg.p_hat
        self.lambda4_hat[i] = msg.lambda4_hat
        self.latency.append(now - self.pub_wall.get(step, now))
        if self.mode == "lockstep" and self.answered.all():
            self.pub_wall.pop(step, None)
            self.close_step()

    def on_tick(self) -> None:
        """Realtime: the period of step t is over. A drone that has not answered step t missed its deadline:
        its previous command is held (and its previous estimate kept). Every step gets at least half a
        period to be answered; if the simulator itself fell behind, the schedule is re-synchronised and the
        overrun counted."""
        if self.finished:
            return
        now = time.monotonic()
        if now < self.next_tick:
            return
        if now - self.next_tick > 0.5 * self.dt and not self.tick_grace:
            # The simulator itself stalled: answers that came meanwhile may still be queued behind this
            # timer event. Judge at the next poll, after they are processed (counted as a sim overrun).
            self.tick_grace = True
            self.sim_overruns += 1
            return
        self.tick_grace = False
        self.tick_late.append(now - self.next_tick)
        self.missed += ~self.answered
        if not self.answered.all():
            self.missed_steps.append(self.step)
        self.pub_wall = {k: v for k, v in self.pub_wall.items() if k >= self.step - 5}
        self.close_step()
        self.next_tick += self.dt
        if self.next_tick < now + 0.5 * self.dt:
            self.next_tick = now + self.dt

    def all_matched(self) -> bool:
        return all(pub.get_subscription_count() >= 1 for pub in self.pub_bearings + self.pub_prox)

    def on_watchdog(self) -> None:
        if self.finished:
            return
        now = time.monotonic()
        if self.status == "discovering":
            if all(self.ready) and self.all_matched():
                self.start()
            elif now - self.t_start_wall > self.discovery_timeout:
                missing = [i for i in range(self.n) if not self.ready[i]]
                self.end("discovery_failed", EXIT_DISCOVERY,
                         f"drone(s) {_ids(missing)} not ready after {self.discovery_timeout:g} s")
            return
        if self.mode == "lockstep":
            if self.deadline is not None and now > self.deadline:
                missing = [i for i in range(self.n) if not self.answered[i]]
                self.note_fault(missing, now)
                self.end("agent_dead", EXIT_AGENT_DEAD,
                         f"drone(s) {_ids(missing)} did not answer step {self.step} within "
                         f"{self.step_timeout:g} s (agent dead?)")
        else:
            silent = [i for i in range(self.n) if now - self.last_heard[i] > self.liveness_timeout]
            if silent:
                self.note_fault(silent, now)
                self.end("agent_dead", EXIT_AGENT_DEAD,
                         f"drone(s) {_ids(silent)} silent for more than {self.liveness_timeout:g} s "
                         f"(agent dead?)")

    def note_fault(self, drones, now: float) -> None:
        """Which drones and how long since the simulator last heard any of them (the detection delay's
        upper bound: a dead agent died after its last message)."""
        self.fault = {"drones": [int(i) for i in drones],
                      "silent_s": float(now - max(self.last_heard[i] for i in drones))}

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
        os.makedirs(self.out_dir, exist_ok=True)
        rows = self.record.arrays()
        if rows["t"].size:  # the last recorded step (t = T after a completed run)
            final = {k: float(rows[k][-1]) for k in ("lambda4", "lambda5", "estimation_error", "formation_error")}
        else:
            final = self.world.metrics(self.p_hat)
        lat = np.asarray(self.latency) * 1e3
        late = np.asarray(self.tick_late) * 1e3
        result = {
            "status": self.status, "error": self.error, "fault": self.fault, "mode": self.mode,
            "method": self.method,
            "n": self.n, "graph": self.graph.name, "edges": self.graph.edge_list(),
            "rate_hz": self.rate, "dt": self.dt, "rounds": self.dist.rounds,
            "steps": int(self.step), "steps_planned": int(self.steps_total),
            "sim_time_s": self.step * self.dt, "wall_time_s": wall,
            "steps_per_s": (self.step / wall) if wall > 0 else None,
            "lambda4_final": final["lambda4"], "lambda5_final": final["lambda5"],
            "estimation_error_final": final["estimation_error"],
            "formation_error_final": final["formation_error"],
            "peak_speed": float(self.record.peak_speed),
            "rejected_messages": int(self.rejected.sum()),
            "rejected_by_drone": [int(v) for v in self.rejected],
            "missed_deadlines": int(self.missed.sum()),
            "missed_by_drone": [int(v) for v in self.missed],
            "missed_deadline_rate": float(self.missed.sum() / max(1, self.n * self.step)),
            "missed_steps_histogram_s": _histogram(self.missed_steps, self.dt),
            "latency_ms": _stats(lat), "tick_lateness_ms": _stats(late), "sim_overruns": self.sim_overruns,
            "lambda4_hat_final": [None if not np.isfinite(v) else float(v) for v in self.lambda4_hat],
            "p_final": np.asarray(self.world.p if self.p_final is None else self.p_final).tolist(),
            "p_hat_final": np.asarray(self.p_hat if self.p_hat_final is None else self.p_hat_final).tolist(),
        }
        self.record.save(os.path.join(self.out_dir, "series.npz"))
        tmp = os.path.join(self.out_dir, "sim_result.json.tmp")
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=1)
        os.replace(tmp, os.path.join(self.out_dir, "sim_result.json"))


def _ids(ids) -> str:
    return ", ".join(str(i) for i in ids)


def _histogram(steps, dt: float) -> dict:
    """{second of sim time: number of steps with a missed answer} (where in the run deadlines slip)."""
    out: dict = {}
    for k in steps:
        sec = int(k * dt)
        out[sec] = out.get(sec, 0) + 1
    return out


def _stats(ms: np.ndarray) -> dict:
    if ms.size == 0:
        return {"count": 0, "mean": None, "p50": None, "p99": None, "max": None}
    return {"count": int(ms.size), "mean": float(ms.mean()), "p50": float(np.percentile(ms, 50)),
            "p99": float(np.percentile(ms, 99)), "max": float(ms.max())}


def main(args=None) -> int:
    return rt.run_node(SimNode, args)
