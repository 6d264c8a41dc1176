"""Command-line parsing shared by `python -m bearing_as_sim.experiment` and the ROS bringup.

One flag per `Params` field (name with `_` -> `-`), the graph choice (`--graphs` / `--graph` / `--edges`),
an optional desired formation and initial positions, and `--params FILE.yaml` that may give any flag's
value (flags on the command line override the file). The YAML is either a flat mapping or a ROS 2
parameter file (`/**: {ros__parameters: {...}}`, or any node name instead of `/**`).

Every bad input raises `CliError` (or `ParamError` / `GraphError`, all `ValueError`s) with a one-line
message; `run_cli` prints it as `error: ...` and returns exit code 2, never a traceback.
"""
from __future__ import annotations

import argparse
import os
import sys
from dataclasses import fields
from typing import Any, Callable, Sequence

import numpy as np
from tqdm import tqdm

from bearing_as_agent.core.graphs import GRAPH_NAMES, GraphError, make_graph
from bearing_as_agent.core.params import ParamError, Params
DEFAULT_GRAPHS = "line,cycle,rbr"


class CliError(ValueError):
    """A bad command line or configuration file; the message is one line naming the problem."""


class CliFault(RuntimeError):
    """A run that could not complete (e.g. a chunk that failed twice on a cluster): one line, exit code 1."""


# Help text for each Params field (defaults are appended from Params() so they never go stale).
PARAM_HELP = {
    "n": "number of drones N",
    "duration": "simulated horizon T [s]; 'final' values are taken at t = T",
    "dt": "explicit Euler step [s] (also the control period)",
    "seed": "base seed s: run r starts from seed s + r, the same for every graph and method",
    "formation_radius": "radius of the default desired formation: a circle in the plane z = 0 for n <= 7, "
                        "else a sphere, enlarged so that every pair is >= 4 d_safe apart (docs/method.md, 'Defaults at larger N') [m]",
    "box": "initial positions are uniform in the cube [0, box * max(1, n/7)^(1/3)]^3 [m]",
    "min_init_dist": "minimum distance between initial positions [m]",
    "sigma_hat": "std of the initial estimate error per axis, p_hat(0) = p(0) + N(0, sigma_hat^2 I) [m]",
    "k_e": "observer gain k_e, eq. (8)",
    "rho": "forgetting factor rho of the Observability Gramian, eq. (9)",
    "g0": "weight of the initial Gramian G(0) = L (x) g0*I3, eq. (9)",
    "k": "active-sensing gain k, eqs. (23), (28)",
    "eta": "regularisation eta of the QP Hessian H_i = c c^T + eta (I - c c^T), eq. (23)",
    "gamma": "CLF class-K gain gamma, alpha(x) = gamma x, eq. (23)",
    "d_min": "floor of the estimated inter-drone distance in the gradient (19) [m]",
    "tie_tol": "relative eigen-gap below which lambda4 counts as tied (gradient averaged over the cluster)",
    "grad_eps": "|g_i| below grad_eps * scale(v4) gives c_i = 0",
    "d_safe": "CBF safety distance D_s [m]",
    "gamma_c": "CBF gain gamma_c (gamma_c * dt <= 1 keeps an Euler step safe)",
    "r_prox": "proximity-sensing radius: a drone senses every drone closer than this [m]",
    "cbf": "enable the pairwise CBF safety filter",
    "u_max": "speed limit (saturation) [m/s]; 0 = none",
    "bearing_noise": "angular std of Gaussian bearing noise [rad]; 0 = none",
    "formation_task": "formation task: 'oriented' (the paper's, fixed heading) or 'yaw-free' (any rotation "
                      "of the formation about z)",
    "rotation_rate": "rate W of the rotating reference p^d(t) = R_z(W t) p^d [rad/s] (oriented task); 0 = fixed",
    "fov": "camera's full field of view F [deg], in (0, 360]; 360 = omnidirectional (the paper's sensor)",
    "sensing_range": "sensing range R_s [m]; 0 = unlimited",
    "yaw_rate_max": "heading-rate limit |omega_i| [rad/s]; 0 = no limit",
    "k_psi": "heading gain [1/s]; 0 = fixed headings",
    "initial_heading": "initial headings: 'centroid' (each camera aims at the start positions' centroid), 'zero', "
                       "or N comma-separated headings [rad]",
    "vehicle": "vehicle model: 'integrator' (p' = u, the paper's), 'lag' (v' = sat_a_max((u - v)/tau), p' = v) "
               "or 'rotorpy' (RotorPy Crazyflies; World-based backends only, needs RotorPy)",
    "vehicle_tau": "the lag's velocity time constant tau [s] (default fitted to RotorPy's Crazyflie)",
    "a_max": "the lag's acceleration limit a_max [m/s^2] (default fitted to RotorPy's Crazyflie)",
    "yaw_law": "AS's heading law with a limited camera: 'gradient' (omega = clip(k_psi dlambda4'/dpsi), the "
               "information gradient) or 'centroid' (aim at the neighbours' estimated centroid, CLF-only's law)",
    "as_law": "AS's law: 'paper' (lambda4 and the QP (28), the paper's) or 'smooth' (a power mean of the K lowest "
              "eigenvalues and an input-rate term; docs/method.md, 'Smooth active sensing')",
    "as_modes": "K: the lowest non-trivial eigenpairs of G in the smooth law's surrogate, 1..3n-3",
    "as_power": "r of the smooth law's power mean (sum_k lambda_k^-r)^(-1/r), > 0",
    "as_rate_weight": "mu of the smooth law's input-rate term 1/2 mu |u_i - v_i|^2 (v_i: the measured velocity), >= 0",
}


class CliParser(argparse.ArgumentParser):
    """argparse whose usage errors are CliErrors: `run_cli` prints them on one line with exit code 2
    (plain argparse prints the usage and the error on two lines)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        raise CliError(f"{message} (see {self.prog} --help)")


def make_parser(prog: str, description: str, multi_graph: bool = True,
                default_graphs: str = DEFAULT_GRAPHS) -> argparse.ArgumentParser:
    """A parser with the shared flags; callers add their own (e.g. --runs, --out) before `parse`."""
    parser = CliParser(prog=prog, description=description,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_arguments(parser, multi_graph=multi_graph, default_graphs=default_graphs)
    return parser


def add_common_arguments(parser: argparse.ArgumentParser, multi_graph: bool = True,
                         default_graphs: str = DEFAULT_GRAPHS) -> None:
    """Add --params, the graph flags, --formation/--initial and one flag per Params field.

    Every default is None so that `parse` can tell a flag given on the command line (which overrides the
    YAML file) from one left out; the effective defaults are shown in the help text."""
    parser.set_defaults(_multi_graph=multi_graph, _default_graphs=default_graphs)
    g = parser.add_argument_group("configuration")
    g.add_argument("--params", metavar="FILE.yaml", default=None,
                   help="YAML file giving any flag's value (flat mapping or ROS 2 '/**: ros__parameters:' "
                        "file); flags on the command line override it")
    g = parser.add_argument_group("graph and formation")
    if multi_graph:
        g.add_argument("--graphs", "--graph", dest="graphs", default=None, metavar="G1,G2,...",
                       help=f"comma-separated graphs among {', '.join(GRAPH_NAMES)} "
                            f"(default: {default_graphs}; 'custom' = the --edges graph)")
    else:
        g.add_argument("--graph", "--graphs", dest="graphs", default=None, metavar="NAME",
                       help=f"graph: one of {', '.join(GRAPH_NAMES)} (default: {default_graphs}; "
                            f"'custom' = the --edges graph)")
    g.add_argument("--edges", default=None, metavar="0-1,1-2,...",
                   help="user graph as an edge list of drone ids in 0..n-1 (selects graph 'custom')")
    g.add_argument("--formation", default=None, metavar="X,Y,Z;X,Y,Z;...|FILE",
                   help="desired positions p^d, one 'x,y,z' per drone separated by ';' (or a file with one "
                        "row per drone); default: n points on a circle of radius --formation-radius")
    g.add_argument("--initial", default=None, metavar="X,Y,Z;X,Y,Z;...|FILE",
                   help="initial positions p(0) for every run (default: random from the seed)")
    g = parser.add_argument_group("parameters (paper symbols; see README.md)")
    defaults = Params()
    for f in fields(Params):
        flag = "--" + f.name.replace("_", "-")
        text = PARAM_HELP.get(f.name, f"parameter {f.name} (see core/params.py)")
        default = getattr(defaults, f.name)
        if isinstance(default, bool):
            g.add_argument(flag, dest=f.name, default=None, action=argparse.BooleanOptionalAction,
                           help=f"{text} (default: {default})")
        elif isinstance(default, str):
            choices = f.metadata.get("choices")
            g.add_argument(flag, dest=f.name, default=None, type=str, choices=choices,
                           metavar="|".join(choices) if choices else "STR", help=f"{text} (default: {default})")
        else:
            typ = int if isinstance(default, int) else float
            g.add_argument(flag, dest=f.name, default=None, type=typ,
                           metavar=f.metadata.get("metavar", typ.__name__.upper()),
                           help=f"{text} (default: {default})")


def param_names() -> list[str]:
    return [f.name for f in fields(Params)]


# --------------------------------------------------------------------------------------- config file
def load_config_file(path: str) -> dict:
    """Read a flat or ROS-format YAML mapping; keys normalised to underscores. One-line errors."""
    import yaml

    try:
        with open(path, "r", encoding="utf-8") as fh:
            text = fh.read()
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else type(exc).__name__
        raise CliError(f"cannot read config file {path!r}: {reason}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "syntax error"
        raise CliError(f"config file {path!r} is not valid YAML{where}: {problem}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise CliError(f"config file {path!r} must be a mapping of parameter names to values")
    # ROS 2 parameter file: {node_name_or_/**: {ros__parameters: {...}}}; merge the sections in order.
    if data and all(isinstance(v, dict) and "ros__parameters" in v for v in data.values()):
        merged: dict = {}
        for section in data.values():
            inner = section["ros__parameters"]
            if inner is None:
                continue
            if not isinstance(inner, dict):
                raise CliError(f"config file {path!r}: ros__parameters must be a mapping")
            merged.update(inner)
        data = merged
    elif any(isinstance(v, dict) and "ros__parameters" in v for v in data.values()):
        raise CliError(f"config file {path!r} mixes ROS '...: ros__parameters:' sections with flat keys")
    out = {}
    for key, value in data.items():
        if not isinstance(key, str):
            raise CliError(f"config file {path!r}: key {key!r} is not a string")
        out[key.replace("-", "_")] = value
    return out


def _file_value_to_arg(key: str, value: Any, action: argparse.Action, path: str) -> Any:
    """Convert a YAML value to what argparse would have produced for that flag."""
    if isinstance(value, (list, tuple)) and key in ("graphs", "edges", "formation", "initial"):
        if key == "graphs":
            return ",".join(str(v) for v in value)
        if key == "edges":
            return ",".join(f"{e[0]}-{e[1]}" if isinstance(e, (list, tuple)) else str(e) for e in value)
        return value  # formation / initial: a list of rows, parsed by parse_points
    if isinstance(action, argparse.BooleanOptionalAction) or isinstance(action.const, bool):
        return value
    if action.type is not None and value is not None:
        if isinstance(value, (dict, list)):
            raise CliError(f"config file {path!r}: {key} must be a single value, got {value!r}")
        try:
            if action.type is int and isinstance(value, float) and not value.is_integer():
                raise ValueError
            return action.type(value)
        except (TypeError, ValueError):
            raise CliError(f"config file {path!r}: {key} must be of type {action.type.__name__}, "
                           f"got {value!r}") from None
    return value if not isinstance(value, (int, float)) or isinstance(value, bool) else str(value)


# ----------------------------------------------------------------------------------------- parsing
def parse_points(text: Any, n: int, what: str) -> np.ndarray:
    """Parse 'x,y,z;x,y,z;...', a file with one row per drone, or a YAML list of rows -> (n, 3)."""
    if isinstance(text, (list, tuple)):
        rows = text
    else:
        text = str(text).strip()
        if os.path.isfile(text):
            try:
                with open(text, "r", encoding="utf-8") as fh:
                    body = fh.read()
            except (OSError, UnicodeDecodeError) as exc:
                raise CliError(f"cannot read {what} file {text!r}: {exc}") from None
            body = "\n".join(line.split("#", 1)[0] for line in body.splitlines())
            rows = [r for r in body.replace(";", "\n").splitlines() if r.strip()]
        else:
            rows = [r for r in text.split(";") if r.strip()]
    pts = []
    for idx, row in enumerate(rows):
        try:
            vals = row if isinstance(row, (list, tuple)) else row.replace(",", " ").split()
            vals = [float(v) for v in vals]
        except (TypeError, ValueError):
            raise CliError(f"{what}: point {idx} ({row!r}) is not three numbers") from None
        if len(vals) != 3:
            raise CliError(f"{what}: point {idx} ({row!r}) has {len(vals)} coordinates, expected 3")
        pts.append(vals)
    arr = np.asarray(pts, dtype=float).reshape(-1, 3)
    if arr.shape[0] != n:
        raise CliError(f"{what} has {arr.shape[0]} points but n = {n}")
    if not np.all(np.isfinite(arr)):
        raise CliError(f"{what} contains a non-finite coordinate")
    return arr


def check_separated(points: np.ndarray, min_dist: float, what: str) -> None:
    """Raise if two points are closer than min_dist (coincident drones make bearings undefined)."""
    d = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    iu = np.triu_indices(len(points), 1)
    if len(iu[0]) == 0:
        return
    k = int(np.argmin(d[iu]))
    if d[iu][k] < min_dist:
        i, j = int(iu[0][k]), int(iu[1][k])
        raise CliError(f"{what}: drones {i} and {j} coincide or are closer than {min_dist:g} m "
                       f"(distance {d[i, j]:.3g} m)")


def add_horizon_arguments(parser: argparse.ArgumentParser) -> None:
    """--duration and --dt of the benchmark-style commands (default: Params' values)."""
    d = Params()
    parser.add_argument("--duration", type=float, default=None, help=f"simulated horizon [s] (default {d.duration:g})")
    parser.add_argument("--dt", type=float, default=None, help=f"step [s] (default {d.dt:g})")


def horizon_params(args: argparse.Namespace) -> Params:
    """Default Params with the --duration / --dt given, validated."""
    changes = {k: v for k, v in (("duration", args.duration), ("dt", args.dt)) if v is not None}
    return Params().replace(**changes)


def check_whole_steps(params: Params) -> None:
    """The horizon must be a whole number of steps, so that the 'final' values are those at t = T."""
    if abs(params.steps * params.dt - params.duration) > 1e-9 * max(1.0, params.duration):
        raise CliError(f"duration ({params.duration:g} s) is not a whole number of steps dt = {params.dt:g} s")


def comma_list(text: str, flag: str, allowed=None, noun: str = "") -> list[str]:
    """The items of a comma-separated flag value: none empty, none twice, each among `allowed` (if given);
    otherwise a one-line CliError naming the flag (and the kind of item, `noun`)."""
    items = [s.strip() for s in str(text).split(",")]
    what = f"{noun} " if noun else ""
    if any(not s for s in items):
        raise CliError(f"{flag} {text!r}: empty {what}item in the comma-separated list")
    if allowed is not None:
        bad = [s for s in items if s not in allowed]
        if bad:
            raise CliError(f"{flag}: unknown {what}{bad[0]!r}; choose among {', '.join(allowed)}")
    if len(set(items)) != len(items):
        raise CliError(f"{flag} {text!r} names {'a ' + noun if noun else 'an item'} twice")
    return items


def _graph_names(spec: str) -> list[str]:
    return comma_list(spec, "--graphs", GRAPH_NAMES, noun="graph")


def build_graphs(names: Sequence[str], n: int, edges: str | None, positions: np.ndarray | None = None):
    """Make the graphs (core.graphs.make_graph); 'custom' needs --edges; 'rigid' is built on the desired
    formation `positions` (default: the default formation's shape)."""
    if "custom" in names and edges is None:
        raise CliError("graph 'custom' needs --edges")
    return [make_graph(name, n, edges if name == "custom" else None, positions=positions) for name in names]


def rigidity_warnings(graphs, positions: np.ndarray) -> list[str]:
    """One line per graph that is not infinitesimally bearing rigid (IBR) at the desired formation: the
    bearings along its edges do not determine the formation up to translation and scale (line and cycle
    never are). 'rigid' is checked when it is built."""
    from bearing_as_agent.core.graphs import ibr_rank

    out = []
    for g in graphs:
        if g.name == "rigid":
            continue
        rank = ibr_rank(g, positions)
        if rank != 3 * g.n - 4:
            out.append(f"warning: graph '{g.name}' is not bearing rigid at the desired formation (rank L_beta = "
                       f"{rank} < 3N - 4 = {3 * g.n - 4}): its bearings do not fix the formation")
    return out


def parse(argv: Sequence[str] | None, parser: argparse.ArgumentParser):
    """argv -> (Params, graphs, extras).

    extras holds every non-parameter flag by dest name (the caller's own flags such as runs/out) plus
    'formation' and 'initial' ((n, 3) arrays or None), 'graph_names', 'config_file' and 'given': the keys
    (dest names) the user gave, on the command line or in the --params file; a key not in it has its default.
    Every flag defaults to None (add_common_arguments), so a value that is not None was given.
    Raises CliError / ParamError / GraphError with a one-line message on any bad input."""
    args = parser.parse_args(argv)
    values = vars(args)
    actions = {a.dest: a for a in parser._actions if a.dest not in ("help",)}
    user_keys = {k for k, v in values.items() if v is not None and not k.startswith("_") and k != "params"}
    config_path = values.get("params")
    if config_path is not None:
        file_values = load_config_file(config_path)
        if "graph" in file_values and "graphs" not in file_values:  # the ROS nodes' parameter name
            file_values["graphs"] = file_values.pop("graph")
        unknown = sorted(k for k in file_values if k not in actions or k.startswith("_") or k == "params")
        if unknown:
            raise CliError(f"config file {config_path!r}: unknown key(s): {', '.join(unknown)}")
        for key, value in file_values.items():
            if values.get(key) is None:  # the command line wins
                values[key] = _file_value_to_arg(key, value, actions[key], config_path)
        user_keys |= {k for k in file_values if values.get(k) is not None}

    pnames = param_names()
    given = {k: values[k] for k in pnames if values.get(k) is not None}
    params = Params.from_mapping(given)  # validates: positive gains/step/horizon, stable step, ...
    check_whole_steps(params)

    multi = values.get("_multi_graph", True)
    spec = values.get("graphs")
    edges = values.get("edges")
    if edges is not None and not isinstance(edges, str):
        raise CliError(f"--edges must be a string like '0-1,1-2', got {edges!r}")
    if spec is None:
        names = ["custom"] if edges is not None else _graph_names(values.get("_default_graphs"))
    else:
        names = _graph_names(spec)
        if edges is not None and "custom" not in names:
            raise CliError("--edges given but the graph list does not include 'custom'")
    if not multi and len(names) != 1:
        raise CliError(f"--graph takes one graph, got {spec!r}")

    from bearing_as_agent.core.scenario import check_formation_spacing, desired_formation

    formation = None
    if values.get("formation") is not None:
        formation = parse_points(values["formation"], params.n, "--formation")
        check_separated(formation, 1e-9, "--formation")
    p_des = desired_formation(params) if formation is None else formation
    check_formation_spacing(p_des, params.d_safe, "--formation" if formation is not None else
                            f"default formation (n = {params.n}, --formation-radius {params.formation_radius:g})")
    graphs = build_graphs(names, params.n, edges, positions=p_des)
    # the user's choice only (the default list is the paper's comparison); printed by the command once every
    # flag has been checked (`print_warnings`), so that bad input still answers with exactly one line
    warnings = rigidity_warnings(graphs, p_des) if spec is not None or edges is not None else []
    initial = None
    if values.get("initial") is not None:
        initial = parse_points(values["initial"], params.n, "--initial")
        check_separated(initial, max(params.d_safe, 1e-9), "--initial")

    extras = {k: v for k, v in values.items() if k not in pnames and not k.startswith("_")
              and k not in ("params", "graphs", "edges", "formation", "initial")}
    extras["warnings"] = warnings
    extras.update(formation=formation, initial=initial, graph_names=names, config_file=config_path,
                  edges=edges, given=frozenset(user_keys))
    return params, graphs, extras


def progress_bar(enabled: bool, total: int):
    """A tqdm bar on stderr counting `total` simulated steps, or None when disabled."""
    if not enabled:
        return None
    return tqdm(total=total, unit="step", unit_scale=True, dynamic_ncols=True, file=sys.stderr)


def print_warnings(lines) -> None:
    """The warnings `parse` collected, one line each on stderr."""
    for line in lines:
        print(line, file=sys.stderr)


def run_cli(main: Callable[[Sequence[str] | None], int], argv: Sequence[str] | None = None) -> int:
    """Run `main`, turning the one-line errors of bad input into `error: ...` on stderr and exit code 2."""
    try:
        return int(main(argv) or 0)
    except (CliError, ParamError, GraphError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"error: {msg}", file=sys.stderr)
        return 2
    except CliFault as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


__all__ = ["CliError", "CliFault", "ParamError", "make_parser", "add_common_arguments", "parse", "run_cli",
           "load_config_file", "parse_points", "check_separated", "build_graphs", "rigidity_warnings",
           "GRAPH_NAMES"]
