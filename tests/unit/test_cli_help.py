"""Every command users type answers --help with exit 0 and its own usage line (the documented entry points).

Each module runs as `python -m` runs it (runpy, as __main__, with its argv) in this process, so that 16
interpreter start-ups are not paid for; one command also starts in a child process, the real way."""
from __future__ import annotations

import os
import runpy
import subprocess
import sys
import warnings

import pytest

COMMANDS = [
    ["bearing_as_sim.bringup"], ["bearing_as_sim.experiment"], ["bearing_as_sim.inspect"],
    ["bearing_as_sim.figures"], ["bearing_as_sim.study"], ["bearing_as_sim.bench"],
    ["bearing_as_sim.replay"], ["bearing_as_sim.animate"], ["bearing_as_sim.keys"],
    *[["bearing_as_sim.bench", s] for s in ("experiment", "distributed", "ros", "scale", "soak", "cpu", "fidelity",
                                                       "study", "animate", "stress", "vehicle-separation")],
]


def check_help(command: str, rc, out: str, err: str) -> None:
    assert rc == 0, err
    assert out.startswith("usage: python -m " + command.split()[0]) or out.startswith("usage:"), out[:200]
    assert "Traceback" not in err
    if " " in command:   # a bench suite: its own parser answered, not the dispatcher's
        assert command.split()[1] in out.splitlines()[0], out[:200]


def run_as_main(module: str, args: list, monkeypatch, capsys):
    """`python -m module args...` in this process: the exit code (SystemExit or the return), stdout, stderr."""
    monkeypatch.setattr(sys, "argv", [module, *args])
    with warnings.catch_warnings():
        # runpy warns when the module was imported before (by another test); the run is the same
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            runpy.run_module(module, run_name="__main__", alter_sys=True)
            rc = 0
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("command", [" ".join(c) for c in COMMANDS])
def test_help(command, monkeypatch, capsys):
    module, *rest = command.split()
    check_help(command, *run_as_main(module, [*rest, "--help"], monkeypatch, capsys))


def test_help_through_a_real_interpreter():
    command = "bearing_as_sim.bench experiment"
    p = subprocess.run([sys.executable, "-m", *command.split(), "--help"], capture_output=True, text=True,
                       timeout=120, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    check_help(command, p.returncode, p.stdout, p.stderr)
