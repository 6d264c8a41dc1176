"""Which drones share an agent process (--agents-per-process K): contiguous blocks, every drone once."""
import pytest

from bearing_as_agent.process_layout import format_ids, groups, parse_ids, process_name


@pytest.mark.parametrize("n, k", [(7, 1), (7, 3), (7, 7), (7, 50), (28, 4), (112, 16), (5, 2)])
def test_groups_cover_every_drone_once_in_blocks_of_k(n, k):
    g = groups(n, k)
    assert [i for ids in g for i in ids] == list(range(n))
    assert all(len(ids) == min(k, n) for ids in g[:-1]) and 1 <= len(g[-1]) <= k
    assert len(g) == -(-n // k)


def test_groups_examples_and_names():
    assert groups(7, 3) == [(0, 1, 2), (3, 4, 5), (6,)]
    assert [process_name(ids) for ids in groups(7, 3)] == ["drones_0-2", "drones_3-5", "drone_6"]
    assert [process_name(ids) for ids in groups(3, 1)] == ["drone_0", "drone_1", "drone_2"]  # as without K
    assert parse_ids(format_ids((3, 4, 5))) == [3, 4, 5]


@pytest.mark.parametrize("k", [0, -2])
def test_k_below_one_is_refused(k):
    with pytest.raises(ValueError, match="at least 1"):
        groups(7, k)


@pytest.mark.parametrize("text", ["", "a,b", "1,-2", "1,1", "1.5"])
def test_bad_ids_are_refused(text):
    with pytest.raises(ValueError, match="--ids"):
        parse_ids(text)


@pytest.mark.parametrize("n, cores, k", [(7, 2, 4), (40, 2, 20), (40, 4, 10), (3, 8, 1), (1, 2, 1), (56, 1, 56)])
def test_auto_k_is_one_agent_process_per_core(n, cores, k):
    from bearing_as_agent.process_layout import auto_k, parse_k
    assert auto_k(n, cores) == k
    assert len(groups(n, k)) <= cores or k == 1
    assert parse_k("auto", n, cores) == (k, True) and parse_k(" AUTO ", n, cores) == (k, True)
    assert parse_k("3", n, cores) == (3, False) and parse_k(3, n, cores) == (3, False)


@pytest.mark.parametrize("text, match", [("0", "at least 1"), ("-1", "at least 1"), ("two", "integer or 'auto'"),
                                         ("1.5", "integer or 'auto'"), ("", "integer or 'auto'")])
def test_bad_agents_per_process_is_one_line(text, match):
    from bearing_as_agent.process_layout import parse_k
    with pytest.raises(ValueError, match=match):
        parse_k(text, 7, 2)


@pytest.mark.parametrize("value, message", [("0", "at least 1"), ("x", "integer or 'auto'")])
def test_bringup_refuses_bad_agents_per_process_with_exit_2(value, message, capsys):
    from bearing_as_sim.cli import bringup
    assert bringup.main(["--agents-per-process", value, "--duration", "0.1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err


def test_bringup_auto_says_which_k_it_picked(capsys):
    from bearing_as_agent.process_layout import auto_k, available_cores
    from bearing_as_sim.cli import bringup
    _, _, _, opts = bringup.parse_args(["--n", "7", "--agents-per-process", "auto"])
    assert opts["agents_per_process"] == auto_k(7, available_cores())
    assert f"K = {opts['agents_per_process']}" in capsys.readouterr().out
