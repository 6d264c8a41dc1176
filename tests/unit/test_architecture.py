"""The layout's rules, checked on the source (docs/DESIGN.md, "Packages"):

- from any command to the core (bearing_as_agent.core and .distributed), a chain of imports between the project's modules is at most MAX_DEPTH hops
  (imports inside functions count: they run too);
- no module imports another module's private name (`from m import _x`, or `m._x` on an imported module);
- the ROS-free rooms (bearing_as_agent.core, .distributed, bearing_as_sim.engines) never import rclpy or the
  ROS wiring.
"""
from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SRC = {"bearing_as_agent": ROOT / "ros_ws/src/bearing_as_agent/bearing_as_agent",
       "bearing_as_sim": ROOT / "ros_ws/src/bearing_as_sim/bearing_as_sim"}
MAX_DEPTH = 4
COMMANDS = ("bearing_as_sim.bringup", "bearing_as_sim.experiment", "bearing_as_sim.inspect", "bearing_as_sim.study",
            "bearing_as_sim.figures", "bearing_as_sim.sim_node", "bearing_as_sim.bench.__main__",
            "bearing_as_agent.agent_node", "bearing_as_agent.agent_group", "bearing_as_sim.replay", "bearing_as_sim.animate",
            "bearing_as_sim.ros.recorder_node")
ROS_FREE = ("bearing_as_agent.core", "bearing_as_agent.distributed", "bearing_as_sim.engines")
ROS_MODULES = ("rclpy", "bearing_as_msgs", "geometry_msgs", "std_msgs", "visualization_msgs",
               "rosgraph_msgs", "bearing_as_agent.ros_transport", "bearing_as_agent.node_lifetime", "bearing_as_agent.agent_node", "bearing_as_agent.agent_group",
               "bearing_as_agent.ros_cdr", "bearing_as_sim.ros")


def modules() -> dict[str, Path]:
    out = {}
    for pkg, base in SRC.items():
        for path in base.rglob("*.py"):
            rel = path.relative_to(base).with_suffix("")
            parts = [pkg, *rel.parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = modules()


def _resolve(mod: str, node: ast.ImportFrom) -> str:
    if node.level == 0:
        return node.module or ""
    is_pkg = MODULES[mod].name == "__init__.py"
    base = mod.split(".")[: len(mod.split(".")) - node.level + (1 if is_pkg else 0)]
    return ".".join(base + ([node.module] if node.module else []))


@functools.lru_cache(maxsize=None)
def parsed(mod: str):
    """(imported project modules, [(imported module, name)] of from-imports, {alias: module})"""
    tree = ast.parse(MODULES[mod].read_text())
    deps, names, aliases = set(), [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                deps.add(a.name)
                aliases[a.asname or a.name] = a.name
        elif isinstance(node, ast.ImportFrom):
            target = _resolve(mod, node)
            for a in node.names:
                sub = f"{target}.{a.name}"
                if sub in MODULES:
                    deps.add(sub)
                    aliases[a.asname or a.name] = sub
                else:
                    deps.add(target)
                    names.append((target, a.name))
    return deps, names, aliases, tree


def project_deps(mod: str) -> set[str]:
    deps = set()
    for d in parsed(mod)[0]:
        while d and d not in MODULES:
            d = d.rpartition(".")[0]
        if d and d != mod and not MODULES[d].name == "__init__.py":
            deps.add(d)
    return deps


def is_core(mod: str) -> bool:
    """The ROS-free mathematics: bearing_as_agent.core and the per-drone algorithm built on it."""
    return mod.startswith(("bearing_as_agent.core", "bearing_as_agent.distributed"))


def longest_chain(mod: str, seen=()) -> list[str]:
    """The longest import chain from `mod` that ends at the first core module on it (or at a leaf)."""
    if is_core(mod) and seen:
        return [mod]
    best = [mod]
    for d in sorted(project_deps(mod)):
        if d in seen or d == mod:
            continue
        chain = [mod] + longest_chain(d, seen + (mod,))
        if len(chain) > len(best):
            best = chain
    return best


@pytest.mark.parametrize("command", COMMANDS)
def test_import_depth_from_commands(command):
    chain = longest_chain(command)
    assert len(chain) - 1 <= MAX_DEPTH, " -> ".join(chain)


def test_no_private_imports_across_modules():
    bad = []
    for mod in MODULES:
        _, names, aliases, tree = parsed(mod)
        for target, name in names:
            if target.startswith("bearing_as") and name.startswith("_") and not name.startswith("__"):
                bad.append(f"{mod}: from {target} import {name}")
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                target = aliases.get(node.value.id, "")
                if target.startswith("bearing_as") and target != mod:
                    bad.append(f"{mod}: {node.value.id}.{node.attr} ({target})")
    assert not bad, "\n".join(bad)


def test_ros_free_rooms_import_no_ros():
    bad = [f"{mod} imports {d}" for mod in MODULES if mod.startswith(ROS_FREE)
           for d in parsed(mod)[0] if d.startswith(ROS_MODULES)]
    assert not bad, "\n".join(bad)


def test_the_checker_sees_a_long_chain(monkeypatch):
    """The depth check can fail: a made-up chain of five hops is reported."""
    fake = {"a": {"b"}, "b": {"c"}, "c": {"d"}, "d": {"e"}, "e": {"bearing_as_agent.core.x"}}
    monkeypatch.setattr(__import__(__name__), "project_deps", lambda m: fake.get(m, set()))
    assert len(longest_chain("a")) - 1 == 5
