"""Session-wide check of the network namespaces of test_ros_netns.py (netns_helpers): before the first
integration test, remove those a crashed earlier run left behind (their creating process is gone); after
the last, fail if any of this session's are still there (and remove them)."""
import os

import pytest

import netns_helpers


@pytest.fixture(scope="session", autouse=True)
def _netns_leftovers():
    for name in netns_helpers.stale_namespaces():
        netns_helpers.remove_namespace(name)
    yield
    mine = [n for n in netns_helpers.namespaces() if netns_helpers.owner_pid(n) == os.getpid()]
    for name in mine:
        netns_helpers.remove_namespace(name)
    assert not mine, f"network namespaces left behind by this session (now removed): {mine}"
