"""Writing the experiment's files: staged and renamed into place, strict JSON, the timeseries layout."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from bearing_as_sim.cli.results_io import Staging, save_timeseries, write_json


def test_staging_commits_into_place(tmp_path):
    (tmp_path / "done.json").write_text("old")
    with Staging(str(tmp_path), "done.json") as stage:
        for name in ("a.txt", "done.json"):
            with open(stage.path(name), "w") as fh:
                fh.write("new")
        assert not (tmp_path / "a.txt").exists()  # nothing in place before the block ends
    assert sorted(os.listdir(tmp_path)) == ["a.txt", "done.json"]
    assert (tmp_path / "done.json").read_text() == "new"


def test_staging_aborts_on_error(tmp_path):
    (tmp_path / "done.json").write_text("old")
    with pytest.raises(RuntimeError):
        with Staging(str(tmp_path), "done.json") as stage:
            with open(stage.path("done.json"), "w") as fh:
                fh.write("new")
            raise RuntimeError("figure failed")
    assert os.listdir(tmp_path) == ["done.json"] and (tmp_path / "done.json").read_text() == "old"


def test_write_json_refuses_nan(tmp_path):
    with pytest.raises(ValueError):
        write_json(str(tmp_path / "x.json"), {"x": math.nan})


def test_timeseries_keys(tmp_path):
    path = tmp_path / "ts.npz"
    save_timeseries(str(path), {"line": {"as": {"lambda4": np.ones((2, 3)), "_wall_s": np.asarray(1.0)}}}, [3, 4])
    z = np.load(path)
    assert sorted(z.files) == ["line/as/lambda4", "seeds"] and z["seeds"].tolist() == [3, 4]
