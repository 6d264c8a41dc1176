"""First integration test over Fast DDS: two real processes exchange bearing_as_msgs messages.

The ping process publishes a Bearings message of known content, the pong process checks every field and
answers a StepDone whose velocity is computed from the received numbers, which the ping process checks.
A second test puts the two sides on different ROS_DOMAIN_IDs and expects no delivery: the fixture's
isolation is what lets ROS tests run side by side.
"""
import random
import sys
from pathlib import Path

import pytest

PEER = Path(__file__).with_name("dds_pingpong_peer.py")


@pytest.mark.ros
def test_bearings_ping_stepdone_pong(ros_env, spawn):
    token = random.randrange(1, 2**40)
    pong = spawn([sys.executable, PEER, "pong", "--token", token, "--timeout", "40"], env=ros_env, name="pong")
    ping = spawn([sys.executable, PEER, "ping", "--token", token, "--timeout", "40"], env=ros_env, name="ping")
    assert ping.wait(timeout=60) == 0, ping.stderr_text()
    assert pong.wait(timeout=30) == 0, pong.stderr_text()
    assert f"received Bearings id=3 step={token}" in pong.stdout_text()
    assert "ping: ok" in ping.stdout_text()


@pytest.mark.ros
def test_different_domains_do_not_talk(ros_env_factory, spawn):
    env_a, env_b = ros_env_factory(), ros_env_factory()
    assert env_a["ROS_DOMAIN_ID"] != env_b["ROS_DOMAIN_ID"]
    token = random.randrange(1, 2**40)
    ping = spawn([sys.executable, PEER, "ping", "--token", token, "--timeout", "6"], env=env_a, name="ping")
    pong = spawn([sys.executable, PEER, "pong", "--token", token, "--timeout", "6"], env=env_b, name="pong")
    assert pong.wait(timeout=30) == 1
    assert "no message within" in pong.stderr_text()
    assert ping.wait(timeout=30) == 1
