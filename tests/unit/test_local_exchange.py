"""LocalExchange: co-hosted agents' messages delivered in memory, in the order posted, never nested."""
import pytest

from bearing_as_agent.local_exchange import LocalExchange


def test_delivers_to_the_cohosted_receivers_in_order_without_nesting():
    ex = LocalExchange([0, 1, 2])
    got, depth = [], [0]

    def receiver(i):
        def receive(sender, message):
            depth[0] += 1
            got.append((i, sender, message, depth[0]))
            if message == "ping" and i == 1:      # a round run by a delivery sends its own message
                ex.post(1, "pong", (0, 2))
            depth[0] -= 1
        return receive

    for i in (0, 1, 2):
        ex.join(i, receiver(i))
    ex.post(0, "ping", ex.local([1, 5, 2]))      # 5 runs in another process: over DDS, not here
    assert [(i, s, m) for i, s, m, _ in got] == [(1, 0, "ping"), (2, 0, "ping"), (0, 1, "pong"), (2, 1, "pong")]
    assert max(d for *_, d in got) == 1          # the pong was queued, not delivered inside the ping's delivery
    assert ex.delivered == 4 and not ex.queue
    assert ex.hosts(2) and not ex.hosts(5) and ex.local([5, 3]) == ()
    ex.post(2, "nothing", ())                    # no co-hosted neighbour: nothing to do
    assert ex.delivered == 4


def test_a_drone_of_another_process_cannot_join():
    with pytest.raises(ValueError, match="does not run in this process"):
        LocalExchange([0, 1]).join(3, lambda s, m: None)
