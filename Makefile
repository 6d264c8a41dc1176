# bearing-as: one-command set-up, run and tests. See README.md, "Quick start".
#   make setup      venv with ROS 2 Jazzy wheels (or colcon build when /opt/ros/jazzy is sourced)
#   make run        setup, then the main job (ROS bringup of N drones, the recommended preset) -> results/run-*/
#   make run-paper  the same with the paper's method and defaults (bringup --preset paper)
#   make test       setup, then the fast test suite (2 processes; the 15 slowest tests at the end)
#   make test-slow  setup, then the long statistical checks (pytest -m slow)
#   make figures    setup, then the 50-run experiment and the README figures in docs/figures/
#   make clean      remove the venv, build outputs and caches (results/ is kept)
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := help

# Extra arguments: make run RUN_ARGS="--n 5"; make test PYTEST_ARGS="-x -k dds".
RUN_ARGS ?=
PYTEST_ARGS ?=
# The suite starts a few hundred Python processes (agents, simulators, CLIs): let them keep the compiled bytecode of
# the project's modules (__pycache__, ignored by git) rather than compile every module again in every process, as
# they would under a PYTHONDONTWRITEBYTECODE inherited from the shell.
unexport PYTHONDONTWRITEBYTECODE
# Every recipe works in the environment env.sh gives (venv or colcon overlay, LOCALHOST discovery, ...).
IN_ENV := source ./env.sh --quiet &&

.PHONY: help setup run run-paper test test-slow figures clean

help:
	@sed -n '2,8p' Makefile | sed 's/^# //'

setup:
	@bash scripts/setup.sh

# What each run flies, said on the first line of its output (before setup's): bearing_as_sim.cli.presets
# describe(); tests/unit/test_cli_presets.py keeps these lines equal to it.
RUN_WHAT := preset recommended, flying smooth AS (K = 3 modes, r = 8, rate weight mu = 10), yaw-free formation task, lag vehicle, u_max 1 m/s, bearing noise 0.01 rad
RUN_PAPER_WHAT := preset paper, flying the paper's AS law (lambda4, QP (28)), oriented formation task, integrator vehicle

run:
	@echo "run: $(RUN_WHAT) (make run-paper: the paper's)"
	@bash scripts/setup.sh
	@$(IN_ENV) bash scripts/run.sh --preset recommended $(RUN_ARGS)

run-paper:
	@echo "run: $(RUN_PAPER_WHAT)"
	@bash scripts/setup.sh
	@$(IN_ENV) bash scripts/run.sh --preset paper $(RUN_ARGS)

# Two pytest processes (pytest-xdist, when installed: the venv has it, apt may not); worksteal spreads the
# long ROS tests over both. PYTEST_ARGS="-n 0" runs in one process.
XDIST = $$(python3 -c 'import xdist; print("-n 2 --dist worksteal")' 2>/dev/null)

test: setup
	@$(IN_ENV) BEARING_AS_REQUIRE_ROS=1 python3 -m pytest tests $(XDIST) $(PYTEST_ARGS)

test-slow: setup
	@$(IN_ENV) BEARING_AS_REQUIRE_ROS=1 python3 -m pytest tests -m slow $(XDIST) $(PYTEST_ARGS)

# The README figures: the 50-run experiment (about 1 min on 2 idle cores), then small PNGs in docs/figures/.
figures: setup
	@$(IN_ENV) python3 -m bearing_as_sim.experiment --graphs line,cycle,rbr --runs 50 --seed 0 --out results/paper
	@$(IN_ENV) python3 -m bearing_as_sim.figures results/paper --out docs/figures

clean:
	rm -rf .venv .setup .cache .pytest_cache ros_ws/build ros_ws/install ros_ws/log
	find ros_ws/src tests scripts -name __pycache__ -type d -prune -exec rm -rf {} + 2>/dev/null || true
	find ros_ws/src -maxdepth 2 -name '*.egg-info' -type d -prune -exec rm -rf {} + 2>/dev/null || true
