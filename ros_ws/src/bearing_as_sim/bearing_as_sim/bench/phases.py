"""Time per phase of a step, for the benches' `--phases` tables.

`timing(PHASES)` replaces, for the duration of the `with` block, each listed method of a class by a wrapper
that adds its wall time to a table; on exit the classes get their own methods back. Nothing in the engines
or the Agent knows about it, so a run without `--phases` pays nothing, and a new method shows up by adding
its name here. The wrappers cost about a microsecond per call (included in the figures).
Phases nest (e.g. `Agent.step` holds the agent's other phases): `report` prints each phase under its parent
and the parent's own remainder ("rest").
"""
from __future__ import annotations

import contextlib
import importlib
import time

# (label, "module:Class.method", parent label or None); the order is the order of the table
ENGINE_PHASES = (
    ("step", "bearing_as_sim.engines.centralized:BatchSim.step", None),
    ("measure (bearings, formation terms)", "bearing_as_sim.engines.centralized:BatchSim.measure", "step"),
    ("rates (Gramian input)", "bearing_as_sim.engines.centralized:BatchSim.rates", "step"),
    ("spectrum (Gramian, eigen tracker)", "bearing_as_sim.engines.centralized:BatchSim.spectrum", "step"),
    ("nominal input (AS gradient, QP)", "bearing_as_sim.engines.centralized:BatchSim.nominal_input", "step"),
    ("saturate", "bearing_as_sim.engines.centralized:BatchSim.saturate", "step"),
    ("CBF", "bearing_as_sim.engines.centralized:BatchSim.cbf", "step"),
    ("record", "bearing_as_sim.engines.centralized:BatchSim.record", "step"),
    ("integrate (observer, Gramian)", "bearing_as_sim.engines.centralized:BatchSim.integrate", "step"),
)

AGENT_PHASES = (
    ("Agent.step (one round)", "bearing_as_agent.distributed.agent:Agent.step", None),
    ("NeighborMessage in (Inbox.accept)", "bearing_as_agent.distributed.messages:Inbox.accept",
     "Agent.step (one round)"),
    ("Measurements in (_begin)", "bearing_as_agent.distributed.agent:Agent._begin", "Agent.step (one round)"),
    ("power iteration inputs", "bearing_as_agent.distributed.power_iteration:PowerIterationState.inputs",
     "Agent.step (one round)"),
    ("AS gradient, formation terms (_qp_inputs)", "bearing_as_agent.distributed.agent:Agent._qp_inputs",
     "Agent.step (one round)"),
    ("consensus round", "bearing_as_agent.distributed.consensus:EdgeFlowConsensus.round",
     "Agent.step (one round)"),
    ("power iteration update", "bearing_as_agent.distributed.power_iteration:PowerIterationState.update",
     "Agent.step (one round)"),
    ("QP command, speed limit, CBF (_command)", "bearing_as_agent.distributed.agent:Agent._command",
     "Agent.step (one round)"),
    ("observer, Gramian (_integrate)", "bearing_as_agent.distributed.agent:Agent._integrate",
     "Agent.step (one round)"),
    ("NeighborMessage out (_message)", "bearing_as_agent.distributed.agent:Agent._message",
     "Agent.step (one round)"),
    ("World.measurements (Measurements out)", "bearing_as_sim.engines.world:World.measurements", None),
    ("World.step", "bearing_as_sim.engines.world:World.step", None),
    ("World.metrics (recorded steps)", "bearing_as_sim.engines.world:World.metrics", None),
    ("Network.send", "bearing_as_sim.engines.network:Network.send", None),
    ("Network.inboxes", "bearing_as_sim.engines.network:Network.inboxes", None),
)


def _resolve(target: str):
    mod, _, attr = target.partition(":")
    cls_name, _, meth = attr.partition(".")
    return getattr(importlib.import_module(mod), cls_name), meth


@contextlib.contextmanager
def timing(phases):
    """Within the block, every call of the listed methods adds (seconds, 1) to table[label]."""
    table = {label: [0.0, 0] for label, _, _ in phases}
    saved = []
    try:
        for label, target, _ in phases:
            cls, meth = _resolve(target)
            orig = cls.__dict__[meth]
            saved.append((cls, meth, orig))
            setattr(cls, meth, _timed(orig, table[label]))
        yield table
    finally:
        for cls, meth, orig in reversed(saved):
            setattr(cls, meth, orig)


def _timed(fn, cell):
    clock = time.perf_counter

    def wrapper(*args, **kwargs):
        t0 = clock()
        try:
            return fn(*args, **kwargs)
        finally:
            cell[0] += clock() - t0
            cell[1] += 1
    wrapper.__wrapped__ = fn
    return wrapper


def report(table, phases, steps: int, title: str) -> list[str]:
    """Lines of the table: microseconds per control step (per call in brackets) of each phase, children
    indented under their parent, and the parent's remainder."""
    lines = [f"{title}: time per phase, us per step ({steps} steps; us per call)"]
    children = {}
    for label, _, parent in phases:
        children.setdefault(parent, []).append(label)

    def emit(label, depth):
        sec, calls = table[label]
        per_call = 1e6 * sec / calls if calls else 0.0
        lines.append(f"  {'  ' * depth}{label:<{46 - 2 * depth}} {1e6 * sec / steps:9.1f}   ({per_call:.1f} x {calls})")
        kids = children.get(label, [])
        for k in kids:
            emit(k, depth + 1)
        if kids:
            rest = sec - sum(table[k][0] for k in kids)
            lines.append(f"  {'  ' * (depth + 1)}{'rest':<{44 - 2 * depth}} {1e6 * rest / steps:9.1f}")

    for label in children.get(None, []):
        emit(label, 0)
    return lines


def per_step_us(table, steps: int) -> dict:
    """{label: microseconds per step} (for the benches' JSON lines)."""
    return {label: round(1e6 * sec / steps, 1) for label, (sec, _) in table.items()}
