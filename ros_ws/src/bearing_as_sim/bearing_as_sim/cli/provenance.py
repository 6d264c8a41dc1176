"""Where a result came from: git commit, package versions, machine, command line and wall time."""
from __future__ import annotations

import importlib
import os
import platform
import subprocess
import sys
import time


def provenance(wall_s: float | None = None) -> dict:
    """Git commit (and whether tracked files differ from it), package versions, machine, command line."""
    here = os.path.dirname(os.path.abspath(__file__))

    def git(*args):
        try:
            return subprocess.run(["git", "-C", here, *args], capture_output=True, text=True,
                                  timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return ""

    commit = git("rev-parse", "HEAD") or None
    dirty = bool(git("status", "--porcelain", "--untracked-files=no")) if commit else None
    versions = {"python": platform.python_version()}
    for mod in ("numpy", "scipy", "matplotlib", "yaml", "tqdm"):
        try:
            versions[mod] = importlib.import_module(mod).__version__
        except Exception:  # noqa: BLE001 - a missing optional package is recorded, not fatal
            versions[mod] = None
    try:
        from importlib.metadata import PackageNotFoundError, version
        for dist in ("bearing_as_agent", "bearing_as_sim"):
            try:
                versions[dist] = version(dist)
            except PackageNotFoundError:
                versions[dist] = None
    except ImportError:  # pragma: no cover
        pass
    prov = {"git_commit": commit, "git_dirty": dirty, "package_versions": versions,
            "platform": platform.platform(), "cpu_count": os.cpu_count(),
            "command": " ".join(sys.argv), "date_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    if wall_s is not None:
        prov["wall_time_s"] = round(float(wall_s), 3)
    return prov
