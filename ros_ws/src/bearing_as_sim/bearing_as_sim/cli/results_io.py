"""Writing the experiment's result files: a staging folder renamed into place (the marker file last), JSON
without NaN, and the per-run series as one compressed npz."""
from __future__ import annotations

import json
import os
import shutil
import time
from typing import Any

import numpy as np


class Staging:
    """Write files into a hidden folder inside `out`, then rename them into place (the marker file last).

    On failure the staging folder is removed and `out` is left as it was. As a context manager: commit
    when the block ends normally, abort when it raises."""

    def __init__(self, out: str, marker: str):
        self.out, self.marker = out, marker
        os.makedirs(out, exist_ok=True)
        self.dir = os.path.join(out, f".partial-{os.getpid()}-{time.time_ns()}")
        os.makedirs(self.dir)

    def path(self, name: str) -> str:
        return os.path.join(self.dir, name)

    def commit(self) -> None:
        names = sorted(os.listdir(self.dir), key=lambda n: n == self.marker)  # marker last
        old_marker = os.path.join(self.out, self.marker)
        if os.path.exists(old_marker):  # never leave an old marker next to half-replaced files
            os.remove(old_marker)
        for name in names:
            os.replace(os.path.join(self.dir, name), os.path.join(self.out, name))
        os.rmdir(self.dir)

    def abort(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)

    def __enter__(self) -> "Staging":
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is not None:
            self.abort()
            return False
        try:
            self.commit()
        except BaseException:
            self.abort()
            raise
        return False


def write_json(path: str, obj: Any) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(obj, fh, indent=2, allow_nan=False)
        fh.write("\n")


def save_timeseries(path: str, results: dict, seeds) -> None:
    """timeseries.npz: `seeds`, and GRAPH/METHOD/KEY for every result array (keys starting with `_`, the
    experiment's own bookkeeping, are left out)."""
    arrays = {"seeds": np.asarray(seeds, dtype=np.int64)}
    for graph, by_method in results.items():
        for method, res in by_method.items():
            for key, value in res.items():
                if not key.startswith("_"):
                    arrays[f"{graph}/{method}/{key}"] = np.asarray(value)
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
