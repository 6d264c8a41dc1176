"""Shared-memory cleanup: entries nobody holds are removed, held ones (a live participant's) stay."""
import os
from pathlib import Path

import pytest

from bearing_as_sim.ros.processes import remove_unheld_shm

SHM = Path("/dev/shm")


@pytest.mark.skipif(not SHM.is_dir(), reason="no /dev/shm")
def test_remove_unheld_shm_keeps_held_entries():
    tag = f"fastrtps_bearing_as_test_{os.getpid()}"
    held, stale, other = SHM / f"{tag}_held", SHM / f"{tag}_stale", SHM / f"bearing_as_test_{os.getpid()}"
    for p in (held, stale, other):
        p.write_bytes(b"x")
    fh = open(held, "rb")  # an open descriptor = a live user
    try:
        removed = remove_unheld_shm([held.name, stale.name, other.name])
        assert removed == [stale.name]
        assert held.exists() and not stale.exists() and other.exists()  # non-Fast-DDS names untouched
    finally:
        fh.close()
        for p in (held, stale, other):
            p.unlink(missing_ok=True)
