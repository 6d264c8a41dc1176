"""The experiment's backend table: declarations that match the functions, refused options, how run_all calls."""
from __future__ import annotations

import importlib
import inspect

import numpy as np
import pytest

from bearing_as_agent.core.graphs import make_graph
from bearing_as_agent.core.params import Params
from bearing_as_sim.cli import backends
from bearing_as_sim.cli.common import CliError

OPTS = dict(backend_options={}, exact=False, formation=None, initial=None)


@pytest.mark.parametrize("name", sorted(backends.BACKENDS))
def test_declaration_matches_the_backend_functions(name):
    """Every declared option is a named parameter (not a **kwargs catch-all) of simulate, and of
    simulate_many when the backend is declared batched; batched exactly when the module has simulate_many."""
    module = importlib.import_module(backends.BACKENDS[name])
    declared = backends.DECLARED[name]
    funcs = [module.simulate] + ([module.simulate_many] if declared.batched else [])
    for func in funcs:
        named = set(inspect.signature(func).parameters)
        assert declared.options <= named, (func.__name__, declared.options - named)
    assert declared.batched == hasattr(module, "simulate_many")


def test_every_backend_is_declared():
    assert set(backends.DECLARED) == set(backends.BACKENDS)


def test_load_batched_and_job_by_job():
    assert backends.load("centralized").simulate_many is not None
    assert backends.load("centralized", batch=False).simulate_many is None
    assert backends.load("distributed").simulate_many is None

    def fake(*a, **k):
        raise AssertionError("not called")

    stand_in = backends.load("distributed", simulate=fake)
    assert stand_in.simulate is fake and stand_in.simulate_many is None
    assert stand_in.options == backends.DECLARED["distributed"].options


def test_undeclared_options_are_refused():
    with pytest.raises(CliError, match="--exact is not supported by the distributed backend"):
        backends.simulate_options(backends.load("distributed"), dict(OPTS, exact=True))
    pts = np.zeros((7, 3))
    with pytest.raises(CliError, match="--formation is not supported by the centralized backend"):
        backends.simulate_options(backends.load("centralized"), dict(OPTS, formation=pts))
    kw = backends.simulate_options(backends.load("centralized"), dict(OPTS, exact=True,
                                                                     backend_options={"refresh": 7}))
    assert kw == {"refresh": 7, "exact": True}


def _fake(graph, params, seeds, method, record_every=1, **kw):
    t = np.arange(0, params.steps + 1, record_every) * params.dt
    r = len(seeds)
    out = {k: np.ones((r, t.size)) for k in ("lambda4", "estimation_error", "formation_error")}
    out.update({k: np.ones(r) for k in ("lambda4_final", "estimation_error_final", "formation_error_final",
                                        "peak_speed")})
    out["t"] = t
    out["kw"] = np.array(sorted(kw))
    return out


@pytest.mark.parametrize("options,passed", [(frozenset(), []), (frozenset({"workers"}), ["workers"])])
def test_run_all_passes_workers_only_when_declared(options, passed):
    backend = backends.Backend("fake", _fake, None, options)
    params = Params(duration=0.1)
    res = backends.run_all(backend, params, [make_graph("line", params.n)], [0, 1], ["as", "clf"], 5, {},
                           workers=2)
    assert set(res["line"]) == {"as", "clf"}
    assert res["line"]["as"]["kw"].tolist() == passed
    assert res["line"]["clf"]["_wall_s"].shape == ()


def test_check_result_names_the_bad_array():
    good = _fake(make_graph("line", 7), Params(duration=0.1), [0, 1], "as")
    backends.check_result(good, 2, "line", "as")
    with pytest.raises(RuntimeError, match="peak_speed has shape"):
        backends.check_result(dict(good, peak_speed=np.ones(3)), 2, "line", "as")
    del good["t"]
    with pytest.raises(RuntimeError, match="lacks 't'"):
        backends.check_result(good, 2, "line", "as")


def test_record_every_is_fixed_in_seconds():
    assert backends.record_every_for(Params(dt=0.01), 0.1) == 10
    assert backends.record_every_for(Params(dt=0.02), 0.1) == 5
    assert backends.record_every_for(Params(dt=0.02), 0.001) == 1
