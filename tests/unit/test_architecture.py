"""The layout's rules, checked on the source (docs/DESIGN.md, "Packages"):

- from any command to the core (bearing_as_agent.core and .distributed), a chain of imports between the project's modules is at most MAX_DEPTH hops
  (imports inside functions count: they run too);
- no module imports another module's private name (`from m import _x`, or `m._x` on an imported module);
- no import circle anywhere in the two packages (imports inside functions count);
- the ROS-free rooms (bearing_as_agent.core, .distributed, bearing_as_sim.engines) never import rclpy or the
  ROS wiring.
"""
from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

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


class Layout:
    """The modules of some packages ({package: folder}) and their imports, read from the source (nothing is
    imported): what the rules below are checked on."""

    def __init__(self, src: dict[str, Path]):
        self.packages = tuple(src)
        self.modules: dict[str, Path] = {}
        for pkg, base in src.items():
            for path in sorted(Path(base).rglob("*.py")):
                parts = [pkg, *path.relative_to(base).with_suffix("").parts]
                if parts[-1] == "__init__":
                    parts = parts[:-1]
                self.modules[".".join(parts)] = path
        self._parsed = {}

    def _resolve(self, mod: str, node: ast.ImportFrom) -> str:
        if node.level == 0:
            return node.module or ""
        is_pkg = self.modules[mod].name == "__init__.py"
        base = mod.split(".")[: len(mod.split(".")) - node.level + (1 if is_pkg else 0)]
        return ".".join(base + ([node.module] if node.module else []))

    def parsed(self, mod: str):
        """(imported modules, [(imported module, name)] of from-imports, {alias: module}, tree); imports
        anywhere in the file, inside functions too."""
        if mod not in self._parsed:
            tree = ast.parse(self.modules[mod].read_text())
            deps, names, aliases = set(), [], {}
            for node in ast.walk(tree):
                if isinstance(node, ast.Import):
                    for a in node.names:
                        deps.add(a.name)
                        aliases[a.asname or a.name] = a.name
                elif isinstance(node, ast.ImportFrom):
                    target = self._resolve(mod, node)
                    for a in node.names:
                        sub = f"{target}.{a.name}"
                        if sub in self.modules:
                            deps.add(sub)
                            aliases[a.asname or a.name] = sub
                        else:
                            deps.add(target)
                            names.append((target, a.name))
            self._parsed[mod] = deps, names, aliases, tree
        return self._parsed[mod]

    def deps(self, mod: str, packages: bool = False) -> set[str]:
        """The project's modules `mod` imports (the packages' __init__ too when `packages`)."""
        out = set()
        for d in self.parsed(mod)[0]:
            while d and d not in self.modules:
                d = d.rpartition(".")[0]
            if d and d != mod and (packages or self.modules[d].name != "__init__.py"):
                out.add(d)
        return out

    def circles(self) -> list[list[str]]:
        """Every set of modules that import one another in a circle (the strongly connected components of the
        import graph with more than one module), each sorted."""
        names = sorted(self.modules)
        index = {m: k for k, m in enumerate(names)}
        edges = [(index[m], index[d]) for m in names for d in self.deps(m, packages=True)]
        rows, cols = (list(x) for x in zip(*edges)) if edges else ([], [])
        graph = coo_matrix((np.ones(len(edges)), (rows, cols)), shape=(len(names), len(names)))
        count, label = connected_components(graph, directed=True, connection="strong")
        groups = [[names[k] for k in np.flatnonzero(label == c)] for c in range(count)]
        return sorted(g for g in groups if len(g) > 1)

    def private_imports(self) -> list[str]:
        """Every use of another project module's private name: `from m import _x`, or `m._x`."""
        bad = []
        for mod in self.modules:
            _, names, aliases, tree = self.parsed(mod)
            for target, name in names:
                if target.startswith(self.packages) and name.startswith("_") and not name.startswith("__"):
                    bad.append(f"{mod}: from {target} import {name}")
            for node in ast.walk(tree):
                if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                        and node.attr.startswith("_") and not node.attr.startswith("__")):
                    target = aliases.get(node.value.id, "")
                    if target.startswith(self.packages) and target != mod:
                        bad.append(f"{mod}: {node.value.id}.{node.attr} ({target})")
        return bad


LAYOUT = Layout(SRC)
MODULES = LAYOUT.modules


def parsed(mod: str):
    return LAYOUT.parsed(mod)


def project_deps(mod: str) -> set[str]:
    return LAYOUT.deps(mod)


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
    bad = LAYOUT.private_imports()
    assert not bad, "\n".join(bad)


def test_no_import_circles():
    circles = LAYOUT.circles()
    assert not circles, "\n".join(" <-> ".join(c) for c in circles)


def test_params_is_a_leaf():
    """Every module may import core.params (Params, ParamError): it imports nothing from the packages."""
    assert LAYOUT.deps("bearing_as_agent.core.params", packages=True) == set()


def test_ros_free_rooms_import_no_ros():
    bad = [f"{mod} imports {d}" for mod in MODULES if mod.startswith(ROS_FREE)
           for d in parsed(mod)[0] if d.startswith(ROS_MODULES)]
    assert not bad, "\n".join(bad)


def test_the_checker_sees_a_long_chain(monkeypatch):
    """The depth check can fail: a made-up chain of five hops is reported."""
    fake = {"a": {"b"}, "b": {"c"}, "c": {"d"}, "d": {"e"}, "e": {"bearing_as_agent.core.x"}}
    monkeypatch.setattr(__import__(__name__), "project_deps", lambda m: fake.get(m, set()))
    assert len(longest_chain("a")) - 1 == 5


def _synthetic(tmp_path, files: dict[str, str]) -> Layout:
    base = tmp_path / "pkg"
    base.mkdir()
    for name, text in {"__init__.py": "", **files}.items():
        (base / name).write_text(text)
    return Layout({"pkg": base})


def test_the_checker_sees_a_circle(tmp_path):
    """The circle check can fail: a -> b -> c -> a, closed by an import inside a function, is reported, and
    the chain without it is not."""
    files = {"a.py": "from . import b\n", "b.py": "from pkg.c import g\n",
             "c.py": "def g():\n    from .a import x\n    return x\n", "d.py": "import pkg.a\n"}
    assert _synthetic(tmp_path, files).circles() == [["pkg.a", "pkg.b", "pkg.c"]]
    (tmp_path / "pkg" / "c.py").write_text("def g():\n    return 1\n")
    assert Layout({"pkg": tmp_path / "pkg"}).circles() == []


def test_the_checker_sees_a_private_import(tmp_path):
    """The private-import check can fail: `from m import _x` and `m._x` across modules are reported; a
    module's own private names and dunder names are not."""
    files = {"a.py": "_hidden = 1\n_secret = 2\n__version__ = '0'\nx = _hidden\n",
             "b.py": "from .a import _hidden, __version__\n",
             "c.py": "from . import a\n\ndef f():\n    return a._secret + len(a.__name__)\n"}
    bad = _synthetic(tmp_path, files).private_imports()
    assert sorted(bad) == ["pkg.b: from pkg.a import _hidden", "pkg.c: a._secret (pkg.a)"]
