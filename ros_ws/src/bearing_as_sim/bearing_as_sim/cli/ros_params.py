"""The ROS parameter file of a bringup run (params.yaml): the one file every node is started with."""
from __future__ import annotations

import os
from dataclasses import fields


def ros_params_yaml(params, graph, dist, opts) -> str:
    """The ROS-format parameter file every node is started with: shared values under `/**`, each agent's
    identity under its node name `/drone_<i>/agent`, the simulator's own values under `/sim`."""
    import yaml

    shared = dict(params.to_dict())
    shared.update({f.name: getattr(dist, f.name) for f in fields(dist)})
    shared.update(graph=graph.name, edges=graph.edge_list() if graph.name == "custom" else "",
                  method=opts["method"], mode=opts["mode"])
    if opts.get("auth"):   # signed messages: every node loads its own key from the keystore (signing.py)
        shared.update(auth=True, auth_keystore=str(opts["keystore"]), auth_run=str(opts["auth_run"]))
    doc = {"/**": {"ros__parameters": shared}}
    for i in range(graph.n):
        doc[f"/drone_{i}/agent"] = {"ros__parameters": {"id": i, "neighbors": list(graph.neighbors[i])}}
    doc["/sim"] = {"ros__parameters": {"out_dir": os.path.abspath(opts["out"]),
                                       "step_timeout": float(opts["step_timeout"]),
                                       "liveness_timeout": float(opts["step_timeout"]),
                                       "discovery_timeout": float(opts["discovery_timeout"]),
                                       "record_every": int(opts["record_every"]),
                                       "agents_per_process": int(opts.get("agents_per_process", 1)),
                                       "progress_period": 1e9 if opts["quiet"] else 1.0}}
    return yaml.safe_dump(doc, sort_keys=False)
