"""Every parameter of the method and of a run, with the project's defaults (docs/method.md, "Defaults").

One flat dataclass is shared by the centralized simulator, the distributed agents, the experiment CLI and the
ROS bringup, so that a value means the same thing everywhere and `summary.json` can record all of them.
Symbols follow the paper:

- ``k_e``   observer gain, eq. (8)
- ``rho``   forgetting factor of the Observability Gramian, eq. (9)
- ``g0``    weight of the initial Gramian G(0) = L (x) g0*I3 (matrix-weighted Laplacian), eq. (9)
- ``k``     active-sensing gain, eqs. (15), (23), (28)
- ``eta``   regularisation of the QP's Hessian H_i = c c^T + eta (I - c c^T), eq. (23)
- ``gamma`` CLF class-K gain, alpha(x) = gamma * x, eq. (23) (not given by the paper; default 1)
- ``gamma_c``, ``d_safe``, ``r_prox``  CBF gain, safety distance and proximity-sensing radius
- ``d_min`` floor of the estimated inter-drone distance used in the gradient (19)
- ``tie_tol`` relative gap (lambda_j - lambda4) / max(lambda4, eps) under which eigenvalues count as tied
- ``formation_task`` "oriented" (the paper's) or "yaw-free" (any rotation about z of p^d), core/formation.py
- ``rotation_rate`` W of the rotating reference p^d(t) = R_z(W t) p^d [rad/s] (oriented task only)
- ``fov``, ``sensing_range``, ``yaw_rate_max``, ``k_psi``, ``initial_heading``  the sensing model: camera
  field of view F [deg] and range R_s [m] (F = 360, R_s = 0: the paper's omnidirectional, unlimited sensor),
  heading-rate limit, heading gain and initial headings (core/sensing.py)

A str field lists its values in the field's metadata ("choices"); the CLI offers them as argparse choices.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, fields
from typing import Any, Mapping


# The two control laws every backend runs: active sensing, the QP (28), and CLF-only formation control.
METHODS = ("as", "clf")
# The formation tasks (core/formation.py): the paper's, and the one that leaves the rotation about z free.
FORMATION_TASKS = ("oriented", "yaw-free")
# AS's heading law with a limited camera (docs/method.md, "Heading laws"): the information gradient
# omega = clip(k_psi dlambda4'/dpsi), or the centroid law that CLF-only always uses
YAW_LAWS = ("gradient", "centroid")


class ParamError(ValueError):
    """A parameter is out of range; the message is one line that names it."""


@dataclass
class Params:
    # --- scenario ---
    n: int = 7
    duration: float = 200.0        # simulated seconds, T = 8 / rho
    dt: float = 0.01               # explicit Euler step [s]
    seed: int = 0
    formation_radius: float = 2.0  # desired circle in the plane z = 0 [m]
    box: float = 4.0               # initial positions uniform in [0, box]^3 [m]
    min_init_dist: float = 0.8     # minimum distance between initial positions [m]
    sigma_hat: float = 0.8         # std of the initial estimate error per axis [m]
    # --- formation task (core/formation.py) ---
    formation_task: str = field(default="oriented", metadata={"choices": FORMATION_TASKS})
    rotation_rate: float = 0.0     # W of the rotating reference R_z(W t) p^d [rad/s]; 0 = fixed
    # --- sensing model (core/sensing.py; docs/method.md, "Sensing parameters") ---
    fov: float = 360.0             # camera's full field of view F [deg]; 360 = omnidirectional (sigma_f = 1)
    sensing_range: float = 0.0     # sensing range R_s [m]; 0 = unlimited (sigma_r = 1)
    yaw_rate_max: float = 1.0      # heading-rate limit |omega_i| [rad/s]; 0 = no limit
    k_psi: float = 1.0             # heading gain [1/s]; 0 = fixed headings
    initial_heading: str = "centroid"   # centroid | zero | N comma-separated headings [rad]
    yaw_law: str = field(default="gradient", metadata={"choices": YAW_LAWS})   # AS's heading law
    # --- method (paper symbols) ---
    k_e: float = 0.1
    rho: float = 0.04
    g0: float = 0.5
    k: float = 0.2
    eta: float = 0.01
    gamma: float = 1.0
    # --- active-sensing direction ---
    d_min: float = 0.1             # floor of the estimated distance in (19) [m]
    tie_tol: float = 1e-3          # relative eigen-gap under which lambda4 counts as tied
    grad_eps: float = 1e-9         # |g_i| below grad_eps * (scale of v4) gives c_i = 0
    # --- collision avoidance (CBF) ---
    d_safe: float = 0.3            # D_s [m]
    gamma_c: float = 10.0          # CBF gain, gamma_c * dt <= 1 keeps an Euler step safe
    r_prox: float = 2.0            # proximity-sensing radius [m]
    cbf: bool = True
    # --- robustness options (off by default) ---
    u_max: float = 0.0             # speed limit [m/s]; 0 = none
    bearing_noise: float = 0.0     # angular std of bearing noise [rad]; 0 = none

    def replace(self, **changes: Any) -> "Params":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "Params":
        """Build from a mapping (YAML, argparse); unknown keys are an error that names them."""
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ParamError(f"unknown parameter(s): {', '.join(unknown)}")
        kwargs = {}
        for name, value in values.items():
            kwargs[name] = _coerce(name, known[name].type, value)
        p = cls(**kwargs)
        p.validate()
        return p

    def validate(self) -> "Params":
        positive = ["duration", "dt", "formation_radius", "box", "k_e", "rho", "g0", "k", "eta",
                    "gamma", "d_min", "tie_tol", "d_safe", "gamma_c", "r_prox"]
        for name in positive:
            v = getattr(self, name)
            if not (v > 0) or v != v or v == float("inf"):
                raise ParamError(f"{name} must be a positive finite number, got {v!r}")
        for name in ["min_init_dist", "sigma_hat", "u_max", "bearing_noise", "grad_eps"]:
            v = getattr(self, name)
            if not (v >= 0) or v == float("inf"):
                raise ParamError(f"{name} must be a non-negative finite number, got {v!r}")
        for f in fields(self):
            if "choices" in f.metadata:
                check_choice(f.name, getattr(self, f.name))
        if not (abs(self.rotation_rate) < float("inf")):
            raise ParamError(f"rotation_rate must be a finite number, got {self.rotation_rate!r}")
        if self.formation_task == "yaw-free" and self.rotation_rate != 0.0:
            raise ParamError(f"rotation_rate ({self.rotation_rate}) must be 0 with formation_task yaw-free: "
                             f"that task fixes no heading to rotate")
        if self.n < 2:
            raise ParamError(f"n must be at least 2, got {self.n}")
        from .sensing import check_sensing   # sensing imports this module's ParamError
        check_sensing(self.fov, self.sensing_range, self.yaw_rate_max, self.k_psi, self.initial_heading, self.n)
        if self.dt > self.duration:
            raise ParamError(f"dt ({self.dt}) is longer than the duration ({self.duration})")
        if self.gamma_c * self.dt > 1.0:
            raise ParamError(f"gamma_c*dt = {self.gamma_c * self.dt:g} > 1: the Euler step of the CBF is "
                             f"unsafe; lower dt or gamma_c")
        if self.rho * self.dt >= 1.0 or self.gamma * self.dt >= 1.0:
            raise ParamError(f"dt = {self.dt} is too large for explicit Euler with rho = {self.rho} "
                             f"and gamma = {self.gamma}")
        if self.d_safe >= self.min_init_dist:
            raise ParamError(f"d_safe ({self.d_safe}) must be below min_init_dist ({self.min_init_dist})")
        # The observer's Euler step is stable for k_e * lambda_max(L_beta) * dt < 2, and
        # lambda_max(L_beta) <= 2 * max degree <= 2 (n - 1).
        if self.k_e * 2 * (self.n - 1) * self.dt >= 2.0:
            raise ParamError(f"dt = {self.dt} is too large for the observer (k_e = {self.k_e}, n = {self.n})")
        return self

    @property
    def sensing_limited(self) -> bool:
        """Whether the camera model cuts any bearing (F < 360 or a finite range): the paper's model otherwise."""
        return self.fov < 360.0 or self.sensing_range > 0.0

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))


def check_choice(name: str, value: Any) -> None:
    """Raise ParamError unless `value` is one of the choices of the str field `name`."""
    choices = {f.name: f for f in fields(Params)}[name].metadata["choices"]
    if value not in choices:
        raise ParamError(f"{name} must be one of {', '.join(choices)}, got {value!r}")


def _coerce(name: str, typ: Any, value: Any) -> Any:
    typ = {"int": int, "float": float, "bool": bool, "str": str}.get(typ, typ) if isinstance(typ, str) else typ
    try:
        if typ is str:
            if not isinstance(value, str):
                raise ValueError
            return value
        if typ is bool:
            if isinstance(value, str):
                low = value.strip().lower()
                if low in ("1", "true", "yes", "on"):
                    return True
                if low in ("0", "false", "no", "off"):
                    return False
                raise ValueError
            return bool(value)
        if typ is int:
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value)
        return float(value)
    except (TypeError, ValueError):
        raise ParamError(f"{name} must be of type {typ.__name__}, got {value!r}") from None
