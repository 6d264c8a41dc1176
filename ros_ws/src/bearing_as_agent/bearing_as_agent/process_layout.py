"""Which drones' agent nodes share an OS process (`--agents-per-process K`), ROS-free.

Why group at all: rclpy's fixed cost per process and per message dominates an agent's CPU (docs/performance.md,
"Scaling with N"); K nodes on one executor share the process and the executor's dispatch. Drones go in
contiguous blocks of K (the last block takes the rest), so that with a bounded-degree graph numbered along the
formation most neighbours sit in the same process.
"""
from __future__ import annotations

import os


def groups(n: int, k: int) -> list[tuple[int, ...]]:
    """Drones 0..n-1 in contiguous blocks of k (k >= n: one process for all). Raises ValueError if k < 1."""
    n, k = int(n), int(k)
    if k < 1:
        raise ValueError(f"--agents-per-process must be at least 1, got {k}")
    return [tuple(range(a, min(a + k, n))) for a in range(0, n, k)]


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity, which a container or taskset narrows)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def auto_k(n: int, cores: int) -> int:
    """K for `--agents-per-process auto`: one agent process per core, K = ceil(N / cores). Why: rclpy's fixed
    cost per process and per message is most of an agent's CPU, so fewer, fuller processes cost less per agent
    (docs/performance.md, "Scaling with N"), while one process per core still lets the agents use every core
    (a process serves its K nodes on one thread)."""
    n, cores = int(n), max(1, int(cores))
    return max(1, -(-n // cores))


def parse_k(text, n: int, cores: int) -> tuple[int, bool]:
    """`--agents-per-process` text -> (K, picked automatically). An integer >= 1 or `auto`; raises ValueError
    (one line) otherwise."""
    t = str(text).strip()
    if t.lower() == "auto":
        return auto_k(n, cores), True
    try:
        k = int(t)
    except ValueError:
        raise ValueError(f"--agents-per-process takes an integer or 'auto', got {text!r}") from None
    if k < 1:
        raise ValueError(f"--agents-per-process must be at least 1, got {k}")
    return k, False


def process_name(ids) -> str:
    """`drone_<i>` for a process of one drone (the name of today's processes), `drones_<a>-<b>` for a block."""
    ids = [int(i) for i in ids]
    return f"drone_{ids[0]}" if len(ids) == 1 else f"drones_{ids[0]}-{ids[-1]}"


def format_ids(ids) -> str:
    return ",".join(str(int(i)) for i in ids)


def parse_ids(text: str) -> list[int]:
    """`0,1,2` -> [0, 1, 2]: distinct non-negative integers. Raises ValueError (one line)."""
    parts = [p.strip() for p in str(text).split(",") if p.strip()]
    if not parts or not all(p.isdigit() for p in parts):
        raise ValueError(f"--ids takes comma-separated drone ids (e.g. 0,1,2), got {text!r}")
    ids = [int(p) for p in parts]
    if len(set(ids)) != len(ids):
        raise ValueError(f"--ids lists a drone twice: {text!r}")
    return ids
