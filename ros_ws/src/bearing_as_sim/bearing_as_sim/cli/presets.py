"""The bringup's `--preset`: named sets of Params values, under the user's own flags and --params file.

- ``paper``: the paper's method and every default (the experiment's defaults; the bringup's default preset).
- ``recommended``: what the smooth-AS study says to fly with omnidirectional cameras (docs/results.md, "Smooth
  active sensing: the study", "Settings to fly"): the smooth AS law with its defaults (K = as_modes,
  r = as_power, mu = as_rate_weight), the yaw-free formation task, and the study's vehicle profile (`python -m bearing_as_sim.study --profiles vehicle`: the lag vehicle, the 1 m/s
  speed limit, 0.01 rad of bearing noise; tests/unit/test_cli_presets.py keeps the two equal).

A value the user gives (a flag, or a key of the --params file) wins over the preset's.
"""
from __future__ import annotations

from bearing_as_agent.core.params import Params

PRESETS = {
    "paper": {},
    "recommended": {"as_law": "smooth", "formation_task": "yaw-free", "vehicle": "lag", "u_max": 1.0,
                    "bearing_noise": 0.01},
}
DEFAULT_PRESET = "paper"


def apply_preset(params: Params, name: str, given) -> Params:
    """params with the preset's values for every field the user did not give (`given`: the given keys)."""
    changes = {k: v for k, v in PRESETS[name].items() if k not in given}
    return params.replace(**changes) if changes else params


def describe(name: str, params: Params | None = None) -> str:
    """One line: what a run of this preset flies (with `params`, the values it ends up with)."""
    P = Params().replace(**PRESETS[name]) if params is None else params
    if P.as_law == "smooth":
        law = (f"smooth AS (K = {P.as_modes} modes, r = {P.as_power:g}, rate weight mu = {P.as_rate_weight:g})")
    else:
        law = "the paper's AS law (lambda4, QP (28))"
    parts = [law, f"{P.formation_task} formation task", f"{P.vehicle} vehicle"]
    if P.u_max > 0:
        parts.append(f"u_max {P.u_max:g} m/s")
    if P.bearing_noise > 0:
        parts.append(f"bearing noise {P.bearing_noise:g} rad")
    return f"preset {name}, flying " + ", ".join(parts)
