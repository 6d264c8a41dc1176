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
- ``as_law``, ``as_modes``, ``as_power``, ``as_rate_weight``  AS's law (docs/method.md, "Smooth active sensing"):
  "paper" (lambda4 and its tie cluster, the QP (28)) or "smooth" (the power mean of the K = as_modes lowest
  eigenvalues with exponent r = as_power, and the input-rate term 1/2 mu |u_i - v_i|^2, mu = as_rate_weight)
- ``vehicle``, ``vehicle_tau``, ``a_max``  the vehicle model (core/vehicle.py): "integrator" (p' = u, the
  paper's), "lag" (v' = sat_{a_max}((u - v)/tau), p' = v) or "rotorpy" (core/rotorpy_vehicle.py); tau [s] and
  a_max [m/s^2] are the lag's, fitted to RotorPy's Crazyflie (TAU_DEFAULT, A_MAX_DEFAULT)

A str field lists its values in the field's metadata ("choices"); the CLI offers them as argparse choices. A
"metavar" in a field's metadata names its unit in the CLI's help.

A `Params` is valid by construction: every rule below is checked once, where it is made (`Params(...)`,
`replace`, `from_mapping`), and it is frozen, so no layer downstream checks it again. This module imports
nothing from the package: every other module may import it.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field, fields
from typing import Any, Mapping


# The two control laws every backend runs: active sensing, the QP (28), and CLF-only formation control.
METHODS = ("as", "clf")
# The formation tasks (core/formation.py): the paper's, and the one that leaves the rotation about z free.
FORMATION_TASKS = ("oriented", "yaw-free")
# AS's heading law with a limited camera (docs/method.md, "Heading laws"): the information gradient
# omega = clip(k_psi dlambda4'/dpsi), or the centroid law that CLF-only always uses
YAW_LAWS = ("gradient", "centroid")
# AS's laws (docs/method.md, "Smooth active sensing"): the paper's (lambda4, the QP (28)) and the smooth one
# (core/spectral_surrogate.py, qp_clf.as_rate_input)
AS_LAWS = ("paper", "smooth")
# The named initial headings (core/sensing.py, initial_headings); otherwise n headings [rad].
INITIAL_HEADINGS = ("centroid", "zero")
# The vehicle models a run can fly (docs/method.md, "Vehicle models"); "integrator" keeps every result of the
# paper's p' = u bit for bit.
VEHICLES = ("integrator", "lag", "rotorpy")
# The lag's defaults, fitted to RotorPy 3.0.0's Crazyflie (crazyflie_params, SE3Control, velocity command with an
# integrated position set-point): velocity steps of 0.25..1.5 m/s and a recorded AS command sequence
# (python -m bearing_as_sim.bench vehicle-fit: tau = 0.163 s, a_max = 3.15 m/s^2 with a 0.5 m set-point lead limit,
# rounded here; with the fleet's 0.2 m horizontal limit the fit is tau = 0.159 s, a_max = 2.74 m/s^2 and these are
# kept). A first-order lag fits RotorPy only roughly (it cannot overshoot; RotorPy overshoots a 1 m/s step by
# 35 %): with these, velocity RMS error 0.26 m/s on the AS sequence (docs/method.md, "Vehicle models").
TAU_DEFAULT = 0.16     # vehicle_tau [s]
A_MAX_DEFAULT = 3.1    # a_max [m/s^2]

# Rules of one field alone (check_field); the rules between fields are in Params.__post_init__.
POSITIVE = ("duration", "dt", "formation_radius", "box", "k_e", "rho", "g0", "k", "eta", "gamma", "d_min",
            "tie_tol", "d_safe", "gamma_c", "r_prox", "vehicle_tau", "a_max", "as_power")
NON_NEGATIVE = ("min_init_dist", "sigma_hat", "u_max", "bearing_noise", "grad_eps", "sensing_range",
                "yaw_rate_max", "k_psi", "as_rate_weight")


class ParamError(ValueError):
    """A parameter is out of range; the message is one line that names it (`field`, when it is one field's)."""

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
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
    # --- AS law (docs/method.md, "Smooth active sensing"); the smooth law's fields act only with as_law smooth ---
    as_law: str = field(default="paper", metadata={"choices": AS_LAWS})
    as_modes: int = 3              # K: the lowest non-trivial eigenpairs of the surrogate
    as_power: float = 8.0          # r of the power mean (sum_k lambda_k^-r)^(-1/r)
    as_rate_weight: float = 10.0   # mu of the input-rate term 1/2 mu |u_i - v_i|^2
    # --- collision avoidance (CBF) ---
    d_safe: float = 0.3            # D_s [m]
    gamma_c: float = 10.0          # CBF gain, gamma_c * dt <= 1 keeps an Euler step safe
    r_prox: float = 2.0            # proximity-sensing radius [m]
    cbf: bool = True
    # --- robustness options (off by default) ---
    u_max: float = 0.0             # speed limit [m/s]; 0 = none
    bearing_noise: float = 0.0     # angular std of bearing noise [rad]; 0 = none
    # --- vehicle model (core/vehicle.py; docs/method.md, "Vehicle models") ---
    vehicle: str = field(default="integrator", metadata={"choices": VEHICLES})
    vehicle_tau: float = field(default=TAU_DEFAULT, metadata={"metavar": "S"})        # lag's tau [s]
    a_max: float = field(default=A_MAX_DEFAULT, metadata={"metavar": "M_PER_S2"})    # lag's a_max [m/s^2]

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
        return cls(**kwargs)

    def __post_init__(self) -> None:
        """Every rule, once: a ParamError (one line, naming the field) for the first one broken."""
        for f in fields(self):
            check_field(f.name, getattr(self, f.name))
        if self.yaw_free and self.rotation_rate != 0.0:
            raise ParamError(f"rotation_rate ({self.rotation_rate}) must be 0 with formation_task yaw-free: "
                             f"that task fixes no heading to rotate", "rotation_rate")
        parse_initial_heading(self.initial_heading, self.n)
        # G has 3N - 3 non-trivial eigenvalues (lambda4 .. lambda_3N): only the translations are in its null space
        if not 1 <= self.as_modes <= 3 * self.n - 3:
            raise ParamError(f"as_modes must be in 1..{3 * self.n - 3} (the non-trivial eigenvalues of G for "
                             f"n = {self.n}), got {self.as_modes}", "as_modes")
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

    @property
    def sensing_limited(self) -> bool:
        """Whether the camera model cuts any bearing (F < 360 or a finite range): the paper's model otherwise."""
        return camera_limited(self.fov, self.sensing_range)

    @property
    def yaw_free(self) -> bool:
        """Whether the formation task leaves the rotation about z free (core/formation.py)."""
        return self.formation_task == "yaw-free"

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.dt))


def check_field(name: str, value: Any) -> None:
    """Raise ParamError (one line, naming the field) unless `value` keeps the rules of the field `name` alone:
    positive or non-negative and finite, one of its choices, 0 < fov <= 360 [deg], n >= 2. The rules between
    fields (initial_heading against n, dt against the gains, ...) are Params'."""
    if name in POSITIVE:
        if not (isinstance(value, numbers.Real) and 0.0 < value < math.inf):
            raise ParamError(f"{name} must be a positive finite number, got {value!r}", name)
    elif name in NON_NEGATIVE:
        if not (isinstance(value, numbers.Real) and 0.0 <= value < math.inf):
            raise ParamError(f"{name} must be a non-negative finite number, got {value!r}", name)
    elif name == "rotation_rate":
        if not math.isfinite(value):
            raise ParamError(f"rotation_rate must be a finite number, got {value!r}", name)
    elif name == "fov":
        if not (0.0 < value <= 360.0):
            raise ParamError(f"fov must be in (0, 360] degrees, got {value!r}", name)
    elif name == "n":
        if value < 2:
            raise ParamError(f"n must be at least 2, got {value}", name)
    else:
        choices = _FIELDS[name].metadata.get("choices")
        if choices is not None and value not in choices:
            raise ParamError(f"{name} must be one of {', '.join(choices)}, got {value!r}", name)


def camera_limited(fov: float, sensing_range: float) -> bool:
    """Whether a camera (F [deg], R_s [m], both checked) cuts any bearing: F < 360 or a finite range."""
    return fov < 360.0 or sensing_range > 0.0


def parse_initial_heading(value, n: int):
    """"centroid", "zero", or a tuple of n finite headings [rad] from a sequence or a comma-separated string."""
    if isinstance(value, str):
        if value.strip() in INITIAL_HEADINGS:
            return value.strip()
        parts = value.split(",")
    else:
        parts = list(value)
    try:
        angles = tuple(float(x) for x in parts)
    except (TypeError, ValueError):
        raise ParamError(f"initial_heading must be one of {', '.join(INITIAL_HEADINGS)} or {n} comma-separated "
                         f"headings [rad], got {value!r}", "initial_heading") from None
    if len(angles) != n:
        raise ParamError(f"initial_heading has {len(angles)} headings, expected n = {n}", "initial_heading")
    if not all(math.isfinite(x) for x in angles):
        raise ParamError(f"initial_heading must hold finite headings, got {value!r}", "initial_heading")
    return angles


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
        raise ParamError(f"{name} must be of type {typ.__name__}, got {value!r}", name) from None


_FIELDS = {f.name: f for f in fields(Params)}
