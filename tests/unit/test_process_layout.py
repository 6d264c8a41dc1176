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
