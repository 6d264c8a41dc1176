"""The bringup's --preset: the recommended values under the user's flags and --params file, the paper's by
default, the study's vehicle profile kept equal, and a one-line error for an unknown preset."""
from __future__ import annotations

import subprocess
import sys

import pytest
import yaml

from bearing_as_agent.core.params import Params
from bearing_as_sim.cli import bringup, presets
from bearing_as_sim.cli.study import PROFILES


def test_the_default_is_the_papers(tmp_path):
    params, _, _, opts = bringup.parse_args(["--out", str(tmp_path)])
    assert opts["preset"] == "paper"
    assert params == Params(duration=bringup.DEFAULT_DURATION)


def test_recommended_is_smooth_yaw_free_and_the_studys_vehicle_profile(tmp_path):
    params, _, _, opts = bringup.parse_args(["--preset", "recommended", "--out", str(tmp_path)])
    assert opts["preset"] == "recommended"
    rec = presets.PRESETS["recommended"]
    assert rec == {"as_law": "smooth", "formation_task": "yaw-free", **PROFILES["vehicle"]}
    assert all(getattr(params, k) == v for k, v in rec.items())
    assert params.as_modes == Params().as_modes and params.as_rate_weight == Params().as_rate_weight


def test_flags_and_the_params_file_win_over_the_preset(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text("vehicle: integrator\n")
    params, _, _, _ = bringup.parse_args(["--preset", "recommended", "--params", str(path), "--u-max", "2",
                                          "--out", str(tmp_path)])
    assert params.u_max == 2.0 and params.vehicle == "integrator" and params.as_law == "smooth"
    # and what the nodes are started with is the result
    _, _ = bringup.launch_plan(["--preset", "recommended", "--out", str(tmp_path / "l")], "python3")
    shared = yaml.safe_load(open(tmp_path / "l" / "params.yaml"))["/**"]["ros__parameters"]
    assert shared["as_law"] == "smooth" and shared["vehicle"] == "lag" and shared["formation_task"] == "yaw-free"


def test_the_description_names_what_flies():
    line = presets.describe("recommended")
    assert "smooth AS" in line and "yaw-free" in line and "lag vehicle" in line and "u_max 1 m/s" in line
    assert "paper's AS law" in presets.describe("paper")


@pytest.mark.parametrize("argv", [["--preset", "fast"], ["--preset", "recommended", "--rotation-rate", "0.1"]])
def test_bad_preset_input_is_one_line(argv, tmp_path):
    r = subprocess.run([sys.executable, "-m", "bearing_as_sim.bringup", *argv, "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "error" in lines[0], r.stderr


def test_make_run_says_first_what_it_flies():
    from pathlib import Path

    makefile = (Path(__file__).resolve().parents[2] / "Makefile").read_text()
    assert f"RUN_WHAT := {presets.describe('recommended')}\n" in makefile
    assert f"RUN_PAPER_WHAT := {presets.describe('paper')}\n" in makefile
    run = makefile[makefile.index("\nrun:") + 1:]
    recipe = run.split("\n")[1:4]
    assert recipe[0].startswith('\t@echo "run: $(RUN_WHAT)') and "--preset recommended" in recipe[2]
