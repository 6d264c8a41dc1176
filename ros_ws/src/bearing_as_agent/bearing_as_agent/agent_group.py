"""Several drones' agent nodes in one OS process, on one executor: `python -m bearing_as_agent.agent_group
--ids 0,1,2 --ros-args --params-file params.yaml` (what the bringup starts with --agents-per-process K > 1).

Each node is the usual `agent` node in namespace `/drone_<i>` with its own parameters (`/drone_<i>/agent` in
the parameter file), so its topics, node name and `inspect list` are those of a process of its own. The nodes
hand their states to their co-hosted neighbours in memory (local_exchange.py) and publish every state on DDS
as well; BEARING_AS_LOCAL_EXCHANGE=0 (a developer aid for A/B measurements) sends them all over DDS instead.
In realtime the process takes its drones' measurements in one StepBatch per step and answers in one
(batching.py, batch_link.py; BEARING_AS_BATCH=0: each drone on its own topics).
"""
from __future__ import annotations

if __name__ == "__main__":  # before the heavy imports below: a stop during start-up is a clean exit 0
    from bearing_as_agent.node_lifetime import catch_stop_signals

    catch_stop_signals()

import os
import sys

from bearing_as_agent.node_lifetime import run_nodes
from bearing_as_agent.process_layout import parse_ids


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ours = argv[:argv.index("--ros-args")] if "--ros-args" in argv else argv
    if "-h" in ours or "--help" in ours:
        print("usage: python -m bearing_as_agent.agent_group --ids I,J,... [--ros-args ...]\n")
        print(__doc__.replace("`", ""))
        return 0
    if len(ours) != 2 or ours[0] != "--ids":
        print("error: usage: python -m bearing_as_agent.agent_group --ids I,J,... [--ros-args ...]", file=sys.stderr)
        return 2
    try:
        ids = parse_ids(ours[1])
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # imported once the arguments are checked: a usage error answers without loading rclpy (start-up time)
    from bearing_as_agent.agent_node import AgentNode
    from bearing_as_agent.local_exchange import LocalExchange

    from bearing_as_agent.batch_link import BatchLink
    from bearing_as_agent.batching import BatchPort

    local = None if os.environ.get("BEARING_AS_LOCAL_EXCHANGE") == "0" else LocalExchange(ids)
    port = BatchPort(ids)   # the nodes join it in realtime (batching.batches), and then it gets its link

    links = []

    def make_nodes():
        nodes = []
        for i in ids:
            nodes.append(AgentNode(namespace=f"/drone_{i}", local=local, batch=port))
            yield nodes[-1]
        if port.members:
            links.append(BatchLink(nodes[0], port, ids))

    code = run_nodes(make_nodes, ["agent_group", *argv[2:]])
    for link in links:
        print(link.summary(), flush=True)
    return code


if __name__ == "__main__":
    sys.exit(main())
