"""Every command users type answers --help with exit 0 and its own usage line (the documented entry points)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

COMMANDS = [
    ["bearing_as_sim.bringup"], ["bearing_as_sim.experiment"], ["bearing_as_sim.inspect"],
    ["bearing_as_sim.figures"], ["bearing_as_sim.study"], ["bearing_as_sim.bench"],
    ["bearing_as_sim.replay"], ["bearing_as_sim.animate"],
    *[["bearing_as_sim.bench", s] for s in ("experiment", "distributed", "ros", "scale", "cpu", "fidelity",
                                                       "study", "animate", "stress")],
]


@pytest.fixture(scope="module")
def helps():
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    procs = [subprocess.Popen([sys.executable, "-m", *c, "--help"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env) for c in COMMANDS]
    out = {}
    for c, p in zip(COMMANDS, procs):
        so, se = p.communicate(timeout=120)
        out[" ".join(c)] = (p.returncode, so, se)
    return out


@pytest.mark.parametrize("command", [" ".join(c) for c in COMMANDS])
def test_help(helps, command):
    rc, out, err = helps[command]
    assert rc == 0, err
    assert out.startswith("usage: python -m " + command.split()[0]) or out.startswith("usage:"), out[:200]
    assert "Traceback" not in err
    if " " in command:   # a bench suite: its own parser answered, not the dispatcher's
        assert command.split()[1] in out.splitlines()[0], out[:200]
