"""Scenario files (TOML): one file names a robot, its stiffness and initial state, a reference,
a disturbance, a controller with its gains, and the simulation settings.

Validation is strict and kind: an unknown key, a wrong type or an out-of-range
value stops with one line per problem, each naming the key path and what is
allowed, e.g.

    controller.gains.Ks: must be positive definite, got [80, -1]

before anything is written.  Types are strict (``true`` or ``"3000"`` is not a
number), numbers must be finite (except the actuator limits, which may be
``inf``), and every problem of a file is reported at once.  Types and unknown
keys are checked by pydantic (extra keys forbidden); physical ranges by the
objects the scenario builds (plant, controller spec, reference), whose errors
already name the key path.
"""
from __future__ import annotations

import contextlib
import copy
import functools
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, ClassVar, Literal, Union

import numpy as np
from pydantic import (BaseModel, ConfigDict, Discriminator, Field, Tag, ValidationError, field_validator,
                      model_serializer, model_validator)

Vec = Union[float, list[float]]


class ScenarioError(ValueError):
    """A scenario that cannot be run; one line per problem, each naming the key path (``problems``)."""

    def __init__(self, message):
        lines = [message] if isinstance(message, str) else list(message)
        self.problems = [ln for m in lines for ln in str(m).splitlines() if ln.strip()] or [str(message)]
        super().__init__("\n".join(self.problems))


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


class PlantChangeModel(_Strict):
    """From time t on, the true plant has parameters P, or carries a point payload (kg) at the tip of link 2.

    For a URDF robot (plant.robot other than "two-link") the payload is a point mass m_p attached to the
    LAST body at ``payload_offset`` c (m, in the last joint's frame, default [0, 0, 0]); its inertial
    parameters (m, m c, I about the joint frame's origin) become m + m_p, h + m_p c and
    I + m_p (|c|^2 1 - c c^T), and P is refused (the URDF gives the inertial parameters).

    For the two-link parameterisation (p1 = m1 lc1^2 + m2 l1^2 + I1, p2 = m2 lc2^2 + I2,
    p3 = m2 l1 lc2, p4 = m1 lc1 + m2 l1, p5 = m2 lc2), a point mass m at distance l2
    from joint 2 adds m (l1^2, l2^2, l1 l2, l1, l2).  The section-6 P has p3 = p5, so
    l1 = 1 m; l2 = 1 m is our assumption (the paper gives no lengths).
    """

    t: float
    P: list[float] | None = None
    payload: float | None = None
    link_lengths: list[float] = Field(default_factory=lambda: [1.0, 1.0])
    payload_offset: list[float] | None = None     # URDF robots: the point (m) in the last joint's frame

    @model_serializer(mode="wrap")
    def _no_offset(self, handler):
        d = handler(self)             # the two-link dumps stay as they were
        if self.payload_offset is None:
            d.pop("payload_offset", None)
        return d


#: the packaged robots of plant.robot: "two-link" is the paper's closed form (models/two_link.py), the others
#: URDF files read by Pinocchio (models/robots/__init__.py)
ROBOT_NAMES = ("two-link", "two-link-urdf", "three-link", "panda")


class RobotTableModel(_Strict):
    """plant.robot = {urdf = "path", locked = [...], base_parameters = true, gravity = 9.81, srdf = "path"}:
    any URDF of revolute joints (models/urdf.py).  Relative paths are resolved against the scenario file's
    folder (as reference CSV files are).  ``srdf``: rotor parameters, J_i = rotorInertia_i * gear_ratio_i^2.

    Or plant.robot = {mjcf = "path", ...}: an MJCF (MuJoCo XML) file of hinge joints, read by Pinocchio
    (``buildModelFromMJCF``) for the controllers and our engine, and by MuJoCo itself for ``--plant mujoco``
    (models/urdf.py::load_mjcf); J and K per joint come from plant.J and plant.stiffness, as for a URDF."""

    urdf: str | None = None
    mjcf: str | None = None
    locked: list[str] = Field(default_factory=list)
    base_parameters: bool | None = None
    gravity: float | None = None
    srdf: str | None = None

    @model_validator(mode="after")
    def _one_file(self):
        if (self.urdf is None) == (self.mjcf is None):
            raise ValueError("give one robot file: urdf = \"path\" or mjcf = \"path\"")
        if self.srdf is not None and self.mjcf is not None:
            raise ValueError("srdf: rotor parameters are read onto a URDF's model; with mjcf, give plant.J")
        return self

    @model_serializer(mode="wrap")
    def _one_dump(self, handler):
        d = handler(self)             # a URDF table's dump stays as it was
        for k in ("urdf", "mjcf"):
            if d.get(k) is None:
                d.pop(k, None)
        return d


def _robot_tag(v):
    return "robot-table" if isinstance(v, dict) or isinstance(v, RobotTableModel) else "robot-name"


RobotField = Annotated[Union[Annotated[str, Tag("robot-name")], Annotated[RobotTableModel, Tag("robot-table")]],
                       Discriminator(_robot_tag)]


class PlantModel(_Strict):
    """The robot, its motors and its springs.

    ``robot``: a packaged robot's name (ROBOT_NAMES; default "two-link", the paper's closed form, unchanged)
    or a table for any URDF (RobotTableModel).  For URDF robots the URDF gives the inertial parameters
    (``P`` is refused), ``J`` and ``stiffness`` are per joint (1 or n entries; the packaged robots' defaults
    and their sources are models/robots/__init__.py::MOTOR_DEFAULTS; a URDF table's defaults are J = 0.1 kg m^2
    and K = 1e4 Nm/rad, the section-6 values, ASSUMED), and ``g`` is the gravity magnitude (URDF: along -z).

    ``base_parameters``: the rigid model of a URDF robot adapts and simulates the r base (identifiable)
    parameters pi_b = K pi (kind NDOF_BASE, models/base_params.py) when true, the full 10 n inertial
    parameters (kind NDOF) when false.  Both give the same M, C and G, so the plant is the same; the
    difference is what the adaptive laws estimate.  Default **true** for URDF robots: the adaptive laws
    then adapt identifiable combinations only (fewer parameters, no drift along the regressor's null
    space), and P_hat(0) = P is the base vector of the URDF's pi.  Not allowed for "two-link", whose five
    parameters already are the base parameters.
    """

    #: listed after the others in 'unknown key; allowed here: ...' (keys of URDF robots only)
    listed_last: ClassVar[tuple[str, ...]] = ("base_parameters",)

    robot: RobotField = "two-link"
    base_parameters: bool | None = None

    @field_validator("robot")
    @classmethod
    def _known_robot(cls, v):
        if isinstance(v, str) and v not in ROBOT_NAMES:
            raise ValueError(f"must be one of {', '.join(ROBOT_NAMES)} or a table {{urdf = \"path\", ...}}, "
                             f"got {v!r}")
        return v

    @model_serializer(mode="wrap")
    def _urdf_dump(self, handler):
        d = handler(self)             # a URDF robot's dump leaves out what it does not use or did not set
        if self.robot != "two-link":
            for k in ("P", "J", "stiffness", "base_parameters"):
                if k not in self.model_fields_set:
                    d.pop(k, None)
        elif "base_parameters" not in self.model_fields_set:
            d.pop("base_parameters", None)
        return d

    P: list[float] = Field(default_factory=lambda: [2.90, 0.76, 0.87, 3.04, 0.87])
    g: float = 9.81
    J: Vec = Field(default_factory=lambda: [0.1, 0.1])
    stiffness: Vec = 1.0e4
    changes: list[PlantChangeModel] = Field(default_factory=list)
    damping: Vec = 0.0                 # realism, default off: joint damping D
    motor_viscous: Vec = 0.0           # motor friction b_v theta' + F_c tanh(theta' / v_c)
    motor_coulomb: Vec = 0.0
    coulomb_velocity: Vec = 0.01


class SensorsModel(_Strict):
    """Realism, default off (ideal sensors); needs simulation.control_rate."""

    counts_link: float | None = None
    counts_motor: float | None = None
    noise_link: float = 0.0
    noise_motor: float = 0.0
    bias_link: Vec = 0.0
    bias_motor: Vec = 0.0
    velocity_filter: float = 0.0
    seed: int = 0
    ideal_velocity: bool = False


class ActuatorsModel(_Strict):
    """Realism, default off; needs simulation.control_rate.  The limits may be ``inf`` (no limit), never NaN."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=True)
    torque_limit: Vec = float("inf")
    rate_limit: Vec = float("inf")


class InitialModel(_Strict):
    q: Vec = 0.0
    qdot: Vec = 0.0
    theta: Union[Literal["rest"], Vec] = "rest"
    thetadot: Vec = 0.0


class SinesModel(_Strict):
    kind: Literal["sines"]
    amplitude: Union[float, list[float], list[list[float]]]
    omega: Union[float, list[float], list[list[float]]]
    phase: Union[float, list[float], list[list[float]]] = 0.0
    offset: Vec = 0.0


class QuinticModel(_Strict):
    kind: Literal["quintic"]
    q0: list[float]
    q1: list[float]
    t0: float = 0.0
    t1: float


class CsvModel(_Strict):
    kind: Literal["csv"]
    file: str
    columns: list[str] | None = None


ReferenceModel = Annotated[Union[SinesModel, QuinticModel, CsvModel], Field(discriminator="kind")]


class PulseModel(_Strict):
    t_on: float
    t_off: float
    amplitude: Vec


class StepModel(_Strict):
    t: float
    amplitude: Vec


class SineDisturbanceModel(_Strict):
    amplitude: Vec
    omega: Vec
    phase: Vec = 0.0


class RandomDisturbanceModel(_Strict):
    """Piecewise-constant torques, uniform in [-amplitude, amplitude], new every ``interval`` s."""

    seed: int = 0
    t_start: float = 0.0
    t_end: float
    interval: float
    amplitude: Vec


class DisturbanceModel(_Strict):
    pulses: list[PulseModel] = Field(default_factory=list)
    steps: list[StepModel] = Field(default_factory=list)
    sine: SineDisturbanceModel | None = None
    random: RandomDisturbanceModel | None = None


class GainsModel(_Strict):
    """The gains of the packaged laws, typed; a registered law's other gains pass as numbers or lists
    and are checked against its parameter dataclass in build()."""

    model_config = ConfigDict(extra="allow", strict=True, allow_inf_nan=True)
    Lambda: Vec | None = None
    Ks: Vec | None = None
    Gamma: Vec | None = None
    Gamma_d: Vec | None = None
    a: Vec | None = None
    KP: Vec | None = None
    KD: Vec | None = None
    lambda_c: float | None = None
    m1: float | None = None
    l1: float | None = None
    A1: Vec | None = None
    B1: Vec | None = None
    A2: Vec | None = None
    B2: Vec | None = None
    kp: Vec | None = None
    kv: Vec | None = None


class NominalModel(_Strict):
    """What the controller believes (model error on the plant side): default, the true plant."""

    P: list[float] | None = None
    J: Vec | None = None
    stiffness: Vec | None = None


class ControllerModel(_Strict):
    kind: str = "ra-oftc"                 # a registered controller (controllers/registry.py)
    # the selected law's own options (controller.<option>: its dataclass's str and int fields that are not
    # keys here), moved into this table before validation and checked against the dataclass in _controller_spec
    law_options: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _law_options(cls, data):
        from dataclasses import fields

        from ..controllers.registry import get, names
        if not isinstance(data, dict) or data.get("kind", "ra-oftc") not in names():
            return data
        opts = {f.name for f in fields(get(data.get("kind", "ra-oftc")).spec)
                if f.type in ("str", "int", str, int)} - set(cls.model_fields)
        moved = {k: v for k, v in data.items() if k in opts}
        if not moved:
            return data
        return {**{k: v for k, v in data.items() if k not in moved}, "law_options": moved}

    @model_serializer(mode="wrap")
    def _flat_law_options(self, handler):
        d = handler(self)                  # dumped as the file has them: controller.<option>
        d.update(d.pop("law_options", None) or {})
        return d

    @field_validator("kind")
    @classmethod
    def _registered(cls, v):
        from ..controllers.registry import names
        if v not in names():
            raise ValueError(f"must be one of {', '.join(names())}, got {v!r}")
        return v
    nominal: NominalModel | None = None
    reading: Literal["paper", "implementable"] | None = None
    regressor: Literal["improved", "standard"] | None = None
    fast_gains: Literal["constant", "computed"] | None = None
    filter_init: Literal["bumpless", "zero", "rest"] | None = None
    sigma: float | None = None
    h0dot: Literal["zero", "filter"] | None = None
    h0_filter: float | None = None
    P_hat0: list[float] | None = None
    P_hat0_scale: float = 1.0
    d_hat0: Vec | None = None
    gains: GainsModel = Field(default_factory=GainsModel)


class SimulationModel(_Strict):
    T: float = 3.0
    dt: float | None = None
    record_every: int = 1
    method: Literal["rk4", "dopri5"] = "rk4"   # fixed-step RK4, or the error-controlled pair (continuous runs)
    rtol: float | None = None           # rk4: the automatic step's accuracy (1e-6); dopri5: relative (1e-4)
    atol: float | list[float] | None = None   # dopri5 only: absolute, each state entry's unit (1e-6)
    control_rate: float | None = None   # Hz: sampled-data control with ZOH (default: continuous)
    delay: bool = False                 # one-sample computation delay (sampled mode)
    discretisation: Literal["euler", "zoh", "tustin", "rk4-held"] = "euler"   # the law's sampled-data rule


class MetricsModel(_Strict):
    band_frac: float = 0.05
    t_dist_on: float = 1.0
    t_dist_off: float = 2.0
    rms_sample: float = 1e-3


class ScenarioModel(_Strict):
    name: str = "scenario"
    description: str = ""
    plant: PlantModel = Field(default_factory=PlantModel)
    initial: InitialModel = Field(default_factory=InitialModel)
    reference: ReferenceModel
    disturbance: DisturbanceModel = Field(default_factory=DisturbanceModel)
    controller: ControllerModel = Field(default_factory=ControllerModel)
    sensors: SensorsModel | None = None
    actuators: ActuatorsModel | None = None
    simulation: SimulationModel = Field(default_factory=SimulationModel)
    metrics: MetricsModel = Field(default_factory=MetricsModel)


# ---------------------------------------------------------------------------
def _fmt_input(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt_input(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:g}"
    return repr(v)


def _allowed(model_cls, loc) -> list[str]:
    cls = model_cls
    for part in loc[:-1]:
        if isinstance(part, int) or cls is None:
            continue
        f = cls.model_fields.get(str(part)) if hasattr(cls, "model_fields") else None
        if f is None:
            # discriminated-union member names appear in the location (e.g. 'sines')
            members = {"sines": SinesModel, "quintic": QuinticModel, "csv": CsvModel}
            cls = members.get(str(part), cls)
            continue
        ann = f.annotation
        nxt = None
        for cand in (ann, *getattr(ann, "__args__", ())):
            for c in (cand, *getattr(cand, "__args__", ())):
                if isinstance(c, type) and issubclass(c, BaseModel):
                    nxt = c
        cls = nxt
    if cls is None or not hasattr(cls, "model_fields"):
        return []
    last = getattr(cls, "listed_last", ())
    return sorted(cls.model_fields, key=lambda k: (k in last, k))


def _is_tag(p) -> bool:
    p = str(p)
    return (p in ("sines", "quintic", "csv", "float", "int", "str", "list", "bool", "robot-name", "robot-table")
            or "[" in p or p.startswith(("function", "literal", "union", "nullable")))


def _loc(e) -> tuple:
    return tuple(p for p in e["loc"] if isinstance(p, int) or not _is_tag(p))


def one_line(err: ValidationError) -> str:
    """The first pydantic error as 'key.path: what is allowed, got X'."""
    return all_lines(err)[0]


def all_lines(err: ValidationError) -> list[str]:
    """Every pydantic error, one line per key path, in the file's order."""
    errs = err.errors()
    groups: dict = {}
    for e in errs:
        groups.setdefault(_loc(e), []).append(e)
    lines = []
    for loc, same in groups.items():
        # a list that fails inside a union (number or list): the entry's error says more than "not a number"
        if (all(x["type"] not in ("missing", "extra_forbidden") for x in same)
                and any(len(o) > len(loc) and o[:len(loc)] == loc and isinstance(o[len(loc)], int) for o in groups)):
            continue
        line = _line(same[0], same, loc)
        if line not in lines:
            lines.append(line)
    return lines


def _line(e, same, loc) -> str:
    path = ".".join(str(p) if not isinstance(p, int) else f"[{p}]" for p in loc).replace(".[", "[")
    kind = e["type"]
    if kind == "finite_number":
        return f"{path}: must be a finite number, got {_fmt_input(e.get('input'))}"
    if kind == "value_error":                      # our validators' own words
        return f"{path}: {e.get('ctx', {}).get('error', e['msg'])}"
    if kind == "union_tag_invalid":
        tags = e.get("ctx", {}).get("expected_tags", "")
        got = e.get("ctx", {}).get("tag", e.get("input"))
        return f"{path}.kind: must be one of {tags}, got {_fmt_input(got)}"
    if len(same) > 1 and any(x["type"] == "finite_number" for x in same):
        return f"{path}: must be a finite number, got {_fmt_input(e.get('input'))}"
    if len(same) > 1 and all(x["type"] not in ("extra_forbidden", "missing") for x in same):
        wants = sorted({x["type"].split("_")[0] for x in same})
        what = {"float": "a number", "list": "a list of numbers", "int": "an integer", "literal": "a keyword",
                "string": "a string"}
        return (f"{path}: must be " + " or ".join(what.get(w, w) for w in wants)
                + f", got {_fmt_input(e.get('input'))}")
    if kind == "extra_forbidden":
        allowed = _allowed(ScenarioModel, e["loc"])
        return f"{path}: unknown key; allowed here: {', '.join(allowed)}"
    if kind == "missing":
        return f"{path}: required key is missing"
    if kind in ("union_tag_invalid", "literal_error"):
        return f"{path}: {e['msg'].lower()}, got {_fmt_input(e.get('input'))}"
    return f"{path}: {e['msg'].lower()}, got {_fmt_input(e.get('input'))}"


@dataclass
class Scenario:
    """A validated scenario and the objects it builds (plant, controller spec, reference, disturbance)."""

    model: ScenarioModel
    source: str
    plant: object
    controller: object
    reference: object
    disturbance: object
    x0: np.ndarray
    plant_changes: list = None
    sampled: object = None
    nominal: object = None
    arm: object = None               # a URDF robot's ArmModel (joint names, limits); None for 'two-link'

    def simulate_kwargs(self) -> dict:
        """Keyword arguments for flexjoint.simulate that this scenario implies."""
        s = self.model.simulation
        kw = dict(T=s.T, dt=s.dt, x0=self.x0, record_every=s.record_every, rtol=s.rtol,
                  plant_changes=self.plant_changes, sampled=self.sampled, nominal=self.nominal)
        if s.method != "rk4":
            kw.update(method=s.method, atol=s.atol)
        return kw

    @property
    def name(self) -> str:
        return self.model.name

    def as_dict(self) -> dict:
        return self.model.model_dump(mode="json")

    def metric_settings(self):
        from ..metrics.table1 import MetricSettings
        m = self.model.metrics
        return MetricSettings(band_frac=m.band_frac, t_dist_on=m.t_dist_on, t_dist_off=m.t_dist_off,
                              rms_sample=m.rms_sample)


def _vec(label, v, n):
    arr = np.atleast_1d(np.asarray(v, float))
    if arr.size == 1:
        arr = np.full(n, arr[0])
    if arr.shape != (n,):
        raise ScenarioError(f"{label}: needs 1 or {n} entries, got {_fmt_input(np.atleast_1d(v).tolist())}")
    return arr


class _Unsized(Exception):
    """A section sized by the robot's n, skipped because the robot did not load (its problem is reported)."""


class _Problems:
    """Collects the problems of one scenario: each section runs on, so that a file's problems come at once."""

    def __init__(self):
        self.lines: list[str] = []

    @contextlib.contextmanager
    def section(self):
        try:
            yield
        except _Unsized:
            pass
        except ScenarioError as exc:
            self.lines += [ln for ln in exc.problems if ln not in self.lines]
        except (ValueError, FileNotFoundError, OSError) as exc:
            line = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            if line not in self.lines:
                self.lines.append(line)


#: controller keys that are not options of a law's parameters
_CONTROLLER_KEYS = ("kind", "nominal", "gains", "P_hat0", "P_hat0_scale", "law_options")


def _controller_spec(c, kw: dict):
    """The registered law's parameters from controller.* (options) and controller.gains.* (``kw``): every
    key must be a field of the law's parameter dataclass."""
    from dataclasses import fields

    from ..controllers.registry import get, names
    if c.kind not in names():
        raise ScenarioError(f"controller.kind: must be one of {', '.join(names())}, got {c.kind!r}")
    law = get(c.kind)
    allowed = {f.name for f in fields(law.spec)}
    for k in c.model_fields_set if hasattr(c, "model_fields_set") else ():
        if k in _CONTROLLER_KEYS or k in ("sigma", "d_hat0"):
            continue
        if getattr(c, k) is not None and k not in allowed:
            raise ScenarioError(f"controller.{k}: not an option of {law.title} (controller.kind = '{law.name}')")
        if getattr(c, k) is not None:
            kw[k] = getattr(c, k)
    kw.update(c.law_options)
    options = {f.name for f in fields(law.spec) if f.type in ("str", str)}
    for k in list(kw):
        if k not in allowed:
            where = "controller" if k in ("sigma", "d_hat0") else "controller.gains"
            raise ScenarioError(f"{where}.{k}: unknown key ({law.title}'s gains: "
                                f"{', '.join(sorted(allowed - options - {'P_hat0', 'd_hat0'}))})")
    typed = set(GainsModel.model_fields) | set(ControllerModel.model_fields)
    for k, v in kw.items():
        vals = v if isinstance(v, (list, tuple)) else [v]
        if k in options and k not in typed:
            if not isinstance(v, str):
                raise ScenarioError(f"controller.{k}: must be a string, got {v!r}")
            continue
        if k not in typed and not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in vals):
            where = "controller" if k in c.law_options else "controller.gains"
            raise ScenarioError(f"{where}.{k}: must be a number or a list of numbers, got {v!r}")
    return law.spec(**kw)


def payload_pi(pi, mass: float, offset) -> tuple[float, ...]:
    """The 10 n inertial parameters ``pi`` (Pinocchio's order (m, mcx, mcy, mcz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz)
    per body, I about the joint frame's origin) with a point mass ``mass`` (kg) attached to the LAST body at
    ``offset`` c (m, in the last joint's frame): m += m_p, h += m_p c, I += m_p (|c|^2 1 - c c^T)."""
    out = np.array(pi, dtype=float)
    c = np.asarray(offset, dtype=float)
    b = out.size - 10
    Ip = mass * (float(c @ c) * np.eye(3) - np.outer(c, c))
    out[b] += mass
    out[b + 1:b + 4] += mass * c
    out[b + 4:b + 10] += (Ip[0, 0], Ip[0, 1], Ip[1, 1], Ip[0, 2], Ip[1, 2], Ip[2, 2])
    return tuple(float(v) for v in out)


@dataclass(frozen=True)
class _Robot:
    """A URDF robot of a scenario: its arm, motor inertias J, stiffnesses K and the choice of parameters."""

    arm: object
    J: tuple
    K: tuple
    base: bool

    def rigid(self, arm):
        return arm.rigid_model(self.J, base=self.base)   # its base parameters are cached on the arm


@functools.lru_cache(maxsize=32)
def _load_arm(path: str, mtime: float, locked: tuple, gravity: float, fmt: str = "urdf"):
    from ..models.urdf import load_mjcf, load_urdf
    return (load_urdf if fmt == "urdf" else load_mjcf)(path, locked=locked, gravity=gravity)


def _unreadable(fmt: str, path: Path, exc: Exception) -> ScenarioError:
    """One line for a robot file that Pinocchio's parser cannot read: its last message line (the reason)."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    reason = lines[-1] if lines else type(exc).__name__
    for i, ln in enumerate(lines):                  # Pinocchio: "From file: ... at line: ... message:\n<reason>"
        if ln.startswith("message:"):
            reason = ln[len("message:"):].strip() or (lines[i + 1] if i + 1 < len(lines) else reason)
            break
    what = "URDF" if fmt == "urdf" else "MJCF (Pinocchio's buildModelFromMJCF)"
    return ScenarioError(f"plant.robot.{fmt}: {path.name} is not a readable {what} ({reason[:120]})")


@functools.lru_cache(maxsize=16)
def _packaged_arm(name: str, gravity: float):
    from ..models.robots import SCENARIO_ROBOTS
    return SCENARIO_ROBOTS[name](gravity=gravity)




def _urdf_robot(pm, base_dir) -> _Robot:
    """plant.robot for a URDF robot (a packaged name other than 'two-link', or a table): arm, J, K, base."""
    from ..models.robots import MOTOR_DEFAULTS, srdf_rotor_inertias
    table = pm.robot if isinstance(pm.robot, RobotTableModel) else None
    if "P" in pm.model_fields_set:
        raise ScenarioError("plant.P: not for a URDF robot; the URDF gives the inertial parameters "
                            "(plant.P is the closed-form 'two-link' arm's)")
    base = True
    if table is not None and table.base_parameters is not None:
        if pm.base_parameters is not None and pm.base_parameters != table.base_parameters:
            raise ScenarioError("plant.base_parameters: differs from plant.robot.base_parameters; give one")
        base = table.base_parameters
    elif pm.base_parameters is not None:
        base = pm.base_parameters
    g = pm.g
    if table is not None and table.gravity is not None:
        if "g" in pm.model_fields_set and pm.g != table.gravity:
            raise ScenarioError("plant.robot.gravity: differs from plant.g; give one")
        if not (np.isfinite(table.gravity) and table.gravity >= 0):
            raise ScenarioError(f"plant.robot.gravity: must be >= 0 m/s^2, got {table.gravity:g}")
        g = table.gravity
    srdf = None

    def resolve(key, v):
        p = Path(v).expanduser()
        if not p.is_absolute() and base_dir is not None:
            p = Path(base_dir) / p
        if not p.is_file():
            raise ScenarioError(f"plant.robot.{key}: no such file {str(p)!r}")
        return p.resolve()

    if table is None:
        name = pm.robot
        try:
            arm = _packaged_arm(name, float(g))
        except ImportError as exc:
            raise ScenarioError(f"plant.robot: {name!r} {str(exc).splitlines()[0]}") from None
        dflt = MOTOR_DEFAULTS[name]
        J0, K0 = dflt.J, dflt.K
    else:
        fmt = "urdf" if table.urdf is not None else "mjcf"
        path = resolve(fmt, table.urdf if fmt == "urdf" else table.mjcf)
        locked = tuple(table.locked)
        try:
            arm = _load_arm(str(path), path.stat().st_mtime, locked, float(g), fmt)
        except ImportError as exc:
            raise ScenarioError(f"plant.robot.{fmt}: {str(exc).splitlines()[0]}") from None
        except ValueError as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            msg = msg.removeprefix("urdf: ")
            if msg.startswith("plant.robot."):       # already names its key (the MJCF reading check)
                raise ScenarioError(msg) from None
            if fmt == "mjcf" and not msg.startswith(("locked:", "joint ", "mjcf:")):
                raise _unreadable(fmt, path, exc) from None      # Pinocchio's MJCF parser: its C++ message
            key = "plant.robot.locked" if msg.startswith("locked:") else f"plant.robot.{fmt}"
            raise ScenarioError(f"{key}: {msg.split(': ', 1)[1] if msg.startswith('locked:') else msg}"
                                ) from None
        except Exception as exc:                    # Pinocchio's parser raises plain exceptions
            raise _unreadable(fmt, path, exc) from None
        J0, K0 = (0.1,), (1.0e4,)                   # ASSUMED: the section-6 values (PlantModel docstring)
        if table.srdf is not None:
            srdf = resolve("srdf", table.srdf)
            if "J" in pm.model_fields_set:
                raise ScenarioError("plant.J: plant.robot.srdf gives the motor inertias; give one of them")
            try:
                J0 = srdf_rotor_inertias(path, srdf, locked, arm.joint_names)
            except ValueError as exc:
                msg = str(exc).splitlines()[0]
                raise ScenarioError(f"plant.robot.{msg}") from None
    n = arm.n
    J = J0 if "J" not in pm.model_fields_set else pm.J
    K = K0 if "stiffness" not in pm.model_fields_set else pm.stiffness
    Jv, Kv = _vec("plant.J", J, n), _vec("plant.stiffness", K, n)
    for label, v in (("plant.J", Jv), ("plant.stiffness", Kv)):
        if not np.all(v > 0):
            raise ScenarioError(f"{label}: must be positive (one entry per joint of {arm.name}, n = {n}), "
                                f"got {_fmt_input(v.tolist())}")
    return _Robot(arm, tuple(float(v) for v in Jv), tuple(float(v) for v in Kv), bool(base))


def _later_problems(data: dict, err: ValidationError, source, base_dir) -> list[str]:
    """The problems that the checks after the key and type checks find, so that a file's problems come at once
    (a bad gain with an unknown key): the scenario is built again without every key that failed, and the lines
    that do not name a removed key are kept.  Nothing when a required key is missing or plant.robot failed
    (the keys sized by the robot's n would then be judged for another robot)."""
    removed = []
    fixed = copy.deepcopy(data)
    for e in err.errors():
        if e["type"] == "missing":
            return []
        loc = []
        for p in _loc(e):
            if isinstance(p, int):
                break
            loc.append(str(p))
        if not loc or loc[:2] == ["plant", "robot"]:
            return []
        cur = fixed
        for p in loc[:-1]:
            cur = cur.get(p) if isinstance(cur, dict) else None
        if not isinstance(cur, dict):
            return []
        cur.pop(loc[-1], None)
        removed.append(".".join(loc))
    try:
        build(fixed, source, base_dir)
    except ScenarioError as exc:
        return [ln for ln in exc.problems if not any(ln.startswith(r) for r in removed)]
    return []


def build(data: dict, source: str = "<dict>", base_dir: Path | None = None,
          control_rate: float | None = None) -> Scenario:
    """Validate a scenario dict and build its objects; raises ScenarioError (one line per problem).
    ``control_rate``: the rate (Hz) of a controller sampled outside our engine (`flexjoint run --plant mujoco`),
    which the design rules then see (DR3, DR3a) where the scenario sets no simulation.control_rate."""
    from ..models.plant import FlexibleJointPlant
    from ..models.two_link import two_link
    from ..simulation.disturbance import Disturbance, Pulse
    from ..simulation.reference import Quintic, SampledReference, SumOfSines

    if not isinstance(data, dict):
        raise ScenarioError(f"scenario: must be a table of keys, got {type(data).__name__}")
    try:
        m = ScenarioModel.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(all_lines(exc) + _later_problems(data, exc, source, base_dir)) from None
    bad = _Problems()
    n = 2                                   # the two-link arm, unless plant.robot names another
    # a URDF robot that cannot be loaded leaves n unknown: the keys sized by n are then not checked (their
    # lines would be sized for the two-link arm, not for the robot the file names)
    rigid = plant = spec = ref = dist = x0 = sampled = nominal = None
    changes = []
    pm = m.plant
    urdf = pm.robot != "two-link"
    robot = None                            # a URDF robot: its _Robot (arm, J, base)
    with bad.section():
        if pm.g <= 0:
            raise ScenarioError(f"plant.g: must be positive, got {pm.g:g}")
        if not urdf:
            if pm.base_parameters is not None:
                raise ScenarioError("plant.base_parameters: only for URDF robots; the closed-form 'two-link' "
                                    "arm's five parameters already are its base parameters")
            rigid = two_link(P=pm.P, g=pm.g, J=tuple(_vec("plant.J", pm.J, 2)))
            K = tuple(np.atleast_1d(np.asarray(pm.stiffness, float)))
        else:
            robot = _urdf_robot(pm, base_dir)
            rigid = robot.rigid(robot.arm)
            K = robot.K
        n = rigid.n
        plant = FlexibleJointPlant(rigid, K=K,
                                   damping=pm.damping, motor_viscous=pm.motor_viscous,
                                   motor_coulomb=pm.motor_coulomb, coulomb_velocity=pm.coulomb_velocity)
    sized = not (urdf and robot is None)    # n is known: the robot loaded (or is the two-link arm)
    for i, ch in enumerate(pm.changes):
        with bad.section():
            lab = f"plant.changes[{i}]"
            if (ch.P is None) == (ch.payload is None):
                raise ScenarioError(f"{lab}: give exactly one of P or payload")
            if urdf:
                if ch.P is not None:
                    raise ScenarioError(f"{lab}.P: not for a URDF robot (the URDF gives the inertial parameters); "
                                        "use payload (kg) and payload_offset (m, in the last joint's frame)")
                if "link_lengths" in ch.model_fields_set:
                    raise ScenarioError(f"{lab}.link_lengths: only for the closed-form 'two-link' arm; a URDF "
                                        "robot's payload sits at payload_offset (m, in the last joint's frame)")
                if ch.payload < 0:
                    raise ScenarioError(f"{lab}.payload: must be >= 0 kg, got {ch.payload:g}")
                c = _vec(f"{lab}.payload_offset", [0.0, 0.0, 0.0] if ch.payload_offset is None
                         else ch.payload_offset, 3)
                if robot is None or plant is None:
                    continue
                from dataclasses import replace as _replace
                arm2 = robot.arm.with_pi(payload_pi(robot.arm.pi, ch.payload, c))
                changes.append((ch.t, _replace(plant, rigid=robot.rigid(arm2))))
                continue
            if ch.payload_offset is not None:
                raise ScenarioError(f"{lab}.payload_offset: only for URDF robots; the 'two-link' arm's payload "
                                    "sits at the tip of link 2 (link_lengths)")
            if ch.P is not None:
                Pn = ch.P
            else:
                if ch.payload < 0:
                    raise ScenarioError(f"{lab}.payload: must be >= 0 kg, got {ch.payload:g}")
                l1, l2 = _vec(f"{lab}.link_lengths", ch.link_lengths, 2)
                if rigid is None:
                    continue
                Pn = list(np.asarray(rigid.P) + ch.payload * np.array([l1 * l1, l2 * l2, l1 * l2, l1, l2]))
            if plant is not None:
                from dataclasses import replace as _replace
                changes.append((ch.t, _replace(plant, rigid=two_link(P=Pn, g=pm.g, J=rigid.J))))

    # reference
    r = m.reference
    with bad.section():
        if not sized:
            pass
        elif isinstance(r, SinesModel):
            def grid(label, v):
                a = np.asarray(v, float)
                if a.ndim == 0:
                    a = np.full((n, 1), float(a))
                elif a.ndim == 1:
                    a = a.reshape(n, 1) if a.size == n else np.tile(a, (n, 1))
                if a.ndim != 2 or a.shape[0] != n:
                    raise ScenarioError(f"reference.{label}: needs {n} rows (one per joint), got {a.shape[0]}")
                return a
            amp = grid("amplitude", r.amplitude)
            om = grid("omega", r.omega)
            ph = grid("phase", r.phase)
            try:
                om = np.broadcast_to(om, amp.shape)
                ph = np.broadcast_to(ph, amp.shape)
            except ValueError:
                raise ScenarioError(f"reference.omega: needs the shape of reference.amplitude {list(amp.shape)}, "
                                    f"got {list(om.shape)} (phase {list(ph.shape)})") from None
            if np.any(om < 0):
                raise ScenarioError(f"reference.omega: must be >= 0 rad/s, got {_fmt_input(om.ravel().tolist())}")
            ref = SumOfSines(amp.tolist(), om.tolist(), ph.tolist(), _vec("reference.offset", r.offset, n).tolist())
        elif isinstance(r, QuinticModel):
            ref = Quintic(tuple(_vec("reference.q0", r.q0, n)), tuple(_vec("reference.q1", r.q1, n)), r.t0, r.t1)
        else:
            p = Path(r.file)
            if not p.is_absolute() and base_dir is not None:
                p = base_dir / p
            check_csv(p, r.columns)
            ref = SampledReference.from_csv(p, r.columns)
            if ref.n != n:
                raise ScenarioError(f"reference.columns: needs {n} joint columns, got {ref.n}")

    # disturbance
    d = m.disturbance
    with bad.section():
        if not sized:
            raise _Unsized
        pulses = [Pulse(p.t_on, p.t_off, tuple(_vec(f"disturbance.pulses[{i}].amplitude", p.amplitude, n)))
                  for i, p in enumerate(d.pulses)]
        big = 1e300
        pulses += [Pulse(s.t, big, tuple(_vec(f"disturbance.steps[{i}].amplitude", s.amplitude, n)))
                   for i, s in enumerate(d.steps)]
        if d.random is not None:
            rd = d.random
            if not (rd.interval > 0 and rd.t_end > rd.t_start):
                raise ScenarioError("disturbance.random: needs interval > 0 and t_end > t_start")
            if (rd.t_end - rd.t_start) / rd.interval > 1e6:
                raise ScenarioError(f"disturbance.random.interval: {rd.interval:g} s makes more than 1e6 levels "
                                    f"over [{rd.t_start:g}, {rd.t_end:g}] s; use a longer interval")
            rng = np.random.default_rng(rd.seed)
            amp_r = _vec("disturbance.random.amplitude", rd.amplitude, n)
            t = rd.t_start
            while t < rd.t_end - 1e-12:
                t2 = min(rd.t_end, t + rd.interval)
                pulses.append(Pulse(t, t2, tuple(rng.uniform(-1, 1, n) * amp_r)))
                t = t2
        sine = {}
        if d.sine is not None:
            sine = dict(sine_amplitude=tuple(_vec("disturbance.sine.amplitude", d.sine.amplitude, n)),
                        sine_omega=tuple(_vec("disturbance.sine.omega", d.sine.omega, n)),
                        sine_phase=tuple(_vec("disturbance.sine.phase", d.sine.phase, n)))
        dist = Disturbance(n=n, pulses=tuple(pulses), **sine)

    # controller
    c = m.controller
    with bad.section():
        kw = {k: v for k, v in c.gains.model_dump().items() if v is not None}
        for k in ("sigma", "d_hat0"):
            if getattr(c, k) is not None:
                kw[k] = getattr(c, k)
        if c.P_hat0 is not None:
            kw["P_hat0"] = tuple(c.P_hat0)
        elif c.P_hat0_scale != 1.0:
            if not c.P_hat0_scale > 0:
                raise ScenarioError(f"controller.P_hat0_scale: must be positive, got {c.P_hat0_scale:g}")
            if rigid is None:
                raise _Unsized                   # the plant's own problem is reported
            kw["P_hat0"] = tuple(np.asarray(rigid.P, float) * c.P_hat0_scale)
        spec = _controller_spec(c, kw)
        if plant is not None:
            if c.nominal is not None:
                from dataclasses import replace as _rep
                nm = c.nominal
                if urdf and nm.P is not None:
                    raise ScenarioError("controller.nominal.P: not for a URDF robot (the URDF gives the inertial "
                                        "parameters); controller.nominal takes J and stiffness")
                if urdf:
                    nrig = _rep(rigid, J=tuple(float(v) for v in _vec("controller.nominal.J", nm.J, n))
                                if nm.J is not None else rigid.J)
                else:
                    nrig = two_link(P=nm.P if nm.P is not None else rigid.P, g=pm.g,
                                    J=tuple(_vec("controller.nominal.J", nm.J, n)) if nm.J is not None else rigid.J)
                nominal = _rep(plant, rigid=nrig, J=nrig.J,
                               K=tuple(_vec("controller.nominal.stiffness", nm.stiffness, n))
                               if nm.stiffness is not None else plant.K)
            from ..controllers.design import unset
            law_plant = nominal or plant
            if unset(spec) and hasattr(spec, "validate"):
                spec.validate(law_plant.n, law_plant.rigid.n_par)   # the gains given; the rule's come below
            else:
                spec.kernel(law_plant)      # validates every gain, naming controller.gains.*

    # initial state
    ini = m.initial
    with bad.section():
        if not sized:
            raise _Unsized
        q0 = _vec("initial.q", ini.q, n)
        qd0 = _vec("initial.qdot", ini.qdot, n)
        th0 = None
        if not isinstance(ini.theta, str):
            th0 = _vec("initial.theta", ini.theta, n)
        elif plant is not None:
            th0 = plant.rest_state(q0)[n:2 * n]
        thd0 = _vec("initial.thetadot", ini.thetadot, n)
        if th0 is not None:
            x0 = np.concatenate([q0, th0, qd0, thd0])
            if not np.all(np.isfinite(x0)):
                raise ScenarioError(f"initial.theta: the rest state at initial.q is not finite, got "
                                    f"{_fmt_input(th0.tolist())}")

    s = m.simulation
    T_ok = s.T > 0
    with bad.section():             # the gains left to the law's design rule: at the start pose, along the reference
        if spec is not None and plant is not None and x0 is not None and ref is not None and T_ok:
            from ..controllers.design import resolve, unset
            if unset(spec):
                rate, name = s.control_rate, "simulation.control_rate"
                if rate is None and control_rate is not None:
                    rate, name = control_rate, "--control-rate (the MuJoCo loop's)"
                spec = resolve(spec, nominal or plant, x0=x0, reference=ref, T=s.T, control_rate=rate,
                               rate_name=name)
                spec.kernel(nominal or plant)
    with bad.section():
        if not T_ok:
            raise ScenarioError(f"simulation.T: must be positive, got {s.T:g}")
    with bad.section():
        if s.dt is not None and not (0 < s.dt <= max(s.T, 0.0)):
            raise ScenarioError(f"simulation.dt: must be in (0, T = {s.T:g}] s, got {s.dt:g}")
    with bad.section():
        if s.record_every < 1:
            raise ScenarioError(f"simulation.record_every: must be >= 1, got {s.record_every}")
    with bad.section():
        if s.rtol is not None and not (np.isfinite(s.rtol) and s.rtol > 0):
            raise ScenarioError(f"simulation.rtol: must be positive, got {s.rtol:g}")
    with bad.section():
        if s.atol is not None and s.method != "dopri5":
            raise ScenarioError('simulation.atol: only method = "dopri5" takes atol (RK4\'s automatic step '
                                'follows rtol); set simulation.method = "dopri5" or drop atol')
    with bad.section():             # the pair's own tolerance rules, with the state's size when it is known
        if s.method == "dopri5" and (s.rtol is None or s.rtol > 0):
            from ..controllers.registry import law_of_spec
            from ..simulation.adaptive import ATOL, RTOL, check_tolerances
            nx = None
            if spec is not None and plant is not None:
                n_par = int(spec.kernel(nominal or plant)[4])
                nx = plant.state_size + law_of_spec(spec).state_size(plant.n, n_par)
            try:
                check_tolerances(RTOL if s.rtol is None else s.rtol, ATOL if s.atol is None else s.atol, nx)
            except ValueError as exc:
                raise ScenarioError(str(exc)) from None
    with bad.section():
        if s.method == "dopri5" and s.dt is not None:
            raise ScenarioError(f'simulation.dt: method = "dopri5" chooses its own steps; drop dt, or use '
                                f'method = "rk4" for dt = {s.dt:g} s')
    with bad.section():
        if s.method == "dopri5" and s.control_rate is not None:
            raise ScenarioError('simulation.method: "dopri5" runs the continuous loop only; use method = "rk4" '
                                'with control_rate (sampled-data control)')
    with bad.section():
        if (s.control_rate is not None or m.sensors is not None or m.actuators is not None or s.delay
                or s.discretisation != "euler"):
            from ..simulation.sampled import Actuators, Sampled, Sensors
            if s.control_rate is None:
                raise ScenarioError("simulation.control_rate: sensors, actuators, delay and discretisation need a controller "
                                    "rate in Hz (sampled-data control)")
            acts_data = m.actuators.model_dump() if m.actuators else {}
            for k, v in acts_data.items():
                if np.any(np.isnan(np.asarray(v, float))):
                    raise ScenarioError(f"actuators.{k}: must be a number (inf for no limit), got nan")
            sens = Sensors(**m.sensors.model_dump()) if m.sensors else Sensors()
            acts = Actuators(**acts_data)
            if sized:
                sens.pack(n)
                acts.pack(n)
            sampled = Sampled(s.control_rate, s.delay, sens, acts, s.discretisation)
            if s.dt is None:
                Ts = 1.0 / float(s.control_rate)
                k = max(1, math.ceil(Ts / 1e-4 - 1e-9))
                raise ScenarioError(f"simulation.dt: sampled-data control needs the plant step set, a divisor of "
                                    f"1 / control_rate = {Ts:g} s: for example simulation.dt = {Ts / k:.12g} "
                                    f"(1 / control_rate / {k})")
            if dist is not None and T_ok:
                sampled.check(s.dt, [0.0, *dist.edges(s.T), *[t for t, _ in changes], s.T])
    mm = m.metrics
    with bad.section():
        if not 0 < mm.band_frac < 1:
            raise ScenarioError(f"metrics.band_frac: must be in (0, 1), got {mm.band_frac:g}")
    with bad.section():
        if not mm.rms_sample > 0:
            raise ScenarioError(f"metrics.rms_sample: must be positive, got {mm.rms_sample:g}")
    with bad.section():
        if mm.t_dist_on < 0:
            raise ScenarioError(f"metrics.t_dist_on: must be >= 0 s, got {mm.t_dist_on:g}")
        inside = [t for t in (dist.edges(s.T) if dist is not None and T_ok else []) if 0 < t < s.T]
        if T_ok and mm.t_dist_on > s.T and inside:      # docs/fidelity.md, F15
            raise ScenarioError(f"metrics.t_dist_on: {mm.t_dist_on:g} s is beyond the run's end (T = {s.T:g} s) "
                                f"while the disturbance acts from {inside[0]:g} s; set it within [0, {s.T:g}]")
    with bad.section():
        if mm.t_dist_off < mm.t_dist_on:
            raise ScenarioError(f"metrics.t_dist_off: must be >= metrics.t_dist_on = {mm.t_dist_on:g} s, "
                                f"got {mm.t_dist_off:g}")
    if bad.lines:
        raise ScenarioError(bad.lines)
    return Scenario(m, source, plant, spec, ref, dist, x0, changes, sampled, nominal,
                    robot.arm if robot is not None else None)


def check_csv(path: Path, columns=None) -> None:
    """A reference CSV that parses: text, a header with 't', every row the header's width, finite numbers,
    increasing t; otherwise a ScenarioError naming the file and the row."""
    import csv
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"reference.file: no such file {str(p)!r}")
    try:
        text = p.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"reference.file: {p.name} is not a text CSV file (byte {exc.start} is not "
                            "UTF-8)") from None
    rows = [r for r in csv.reader(text.splitlines()) if r and any(x.strip() for x in r)]
    if not rows:
        raise ScenarioError(f"reference.file: {p.name} is empty; it needs a header (t and one column per "
                            "joint) and at least two rows of samples")
    head = [h.strip() for h in rows[0]]
    if "t" not in head:
        raise ScenarioError(f"reference.file: {p.name} row 1 (the header) needs a 't' column, has {head}")
    if len(rows) < 3:
        raise ScenarioError(f"reference.file: {p.name} needs at least two rows of samples, has {len(rows) - 1}")
    it = head.index("t")
    prev = -np.inf
    for k, row in enumerate(rows[1:], start=2):
        if len(row) != len(head):
            raise ScenarioError(f"reference.file: {p.name} row {k}: {len(row)} fields, the header has "
                                f"{len(head)}")
        for name, x in zip(head, row):
            try:
                v = float(x)
            except ValueError:
                raise ScenarioError(f"reference.file: {p.name} row {k}, column {name!r}: {x.strip()!r} is not "
                                    "a number") from None
            if not np.isfinite(v):
                raise ScenarioError(f"reference.file: {p.name} row {k}, column {name!r}: must be finite, "
                                    f"got {x.strip()}")
        t = float(row[it])
        if not t > prev:
            raise ScenarioError(f"reference.file: {p.name} row {k}: t = {t:g} is not after the row before "
                                f"({prev:g}); t must increase")
        prev = t


def read_toml(path, what: str = "scenario") -> dict:
    """A TOML file as a dict; a ScenarioError naming the file (and the line) if it is not UTF-8 TOML."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"{what}: cannot read {str(p)!r} ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{what}: {p.name} is not a text TOML file (byte {exc.start} is not UTF-8)") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{what}: {p.name} is not valid TOML ({str(exc).splitlines()[0]})") from None


def load(path) -> Scenario:
    """Read and validate a scenario TOML file (or a packaged scenario's name)."""
    p = Path(path)
    if not p.exists() and str(path) in all_packaged():
        return load_packaged(str(path))
    if not p.is_file():
        raise ScenarioError(f"scenario: no such file {str(path)!r} (packaged scenarios: "
                            f"{', '.join(all_packaged())})")
    return build(read_toml(p), str(p), p.parent)


@functools.lru_cache(maxsize=1)
def _packaged_robots() -> dict:
    out = {}
    for f in resources.files(__package__).joinpath("files").iterdir():
        if f.name.endswith(".toml"):
            out[f.name[:-5]] = tomllib.loads(f.read_text()).get("plant", {}).get("robot", "two-link")
    return out


def packaged() -> list[str]:
    """Names of the packaged scenarios of the paper's two-link arm (plant.robot = "two-link"): the set that
    sweeps, studies and checks iterate over.  The URDF robots' packaged scenarios (three-link-tracking,
    panda-flexible) need Pinocchio (``flexjoint[robots]``) and are listed by :func:`robot_scenarios`;
    :func:`all_packaged` lists both, and load / load_packaged / ``flexjoint run`` take any of them."""
    return sorted(k for k, v in _packaged_robots().items() if v == "two-link")


def robot_scenarios() -> list[str]:
    """Names of the packaged scenarios of URDF robots (plant.robot other than "two-link")."""
    return sorted(k for k, v in _packaged_robots().items() if v != "two-link")


def all_packaged() -> list[str]:
    """Names of every scenario shipped with flexjoint: :func:`packaged` and :func:`robot_scenarios`."""
    return sorted(_packaged_robots())


def packaged_data(name: str) -> dict:
    f = resources.files(__package__).joinpath("files", f"{name}.toml")
    return tomllib.loads(f.read_text())


def load_packaged(name: str) -> Scenario:
    if name not in all_packaged():
        raise ScenarioError(f"scenario: no packaged scenario {name!r}; packaged: {', '.join(all_packaged())}")
    return build(packaged_data(name), f"packaged:{name}")


def set_path(data: dict, path: str, value) -> dict:
    """A copy of ``data`` with the dotted key ``path`` set to ``value`` (for sweeps and CLI overrides)."""
    out = copy.deepcopy(data)
    cur = out
    parts = path.split(".")
    for p in parts[:-1]:
        if not isinstance(cur.get(p, {}), dict):
            raise ScenarioError(f"{path}: {p} is not a table")
        cur = cur.setdefault(p, {})
    cur[parts[-1]] = value
    return out


def _owner(cls, name: str):
    """The class of ``cls``'s MRO that declares the dataclass field ``name`` (where the parameter is defined)."""
    for klass in cls.__mro__:
        if name in vars(klass).get("__annotations__", {}):
            return klass
    return None


def switch_law(data: dict, kind: str) -> tuple[dict, list, list]:
    """The scenario ``data`` run by the registered law ``kind`` instead of its own: (data, kept, dropped).

    A law only ever gets its own gains: a gain or number of the scenario's law is kept only where both laws
    declare it in a common parent of their parameter dataclasses (RA-OFTC's and RAC's AdaptiveSpec: section 6's
    'same value for the same parameters'); a gain that only shares a name (another law's KP) is dropped, and so
    is every string option (reading, regressor, ...: the new law takes its own defaults).  The law's nominal
    model stays.  kept and dropped name the keys, for the one line the commands print (:func:`switch_note`)."""
    from dataclasses import fields

    from ..controllers.registry import get
    c_old = data.get("controller", {}) if isinstance(data.get("controller", {}), dict) else {}
    old_kind = c_old.get("kind", "ra-oftc")
    if old_kind == kind:
        return set_path(data, "controller.kind", kind), [], []
    new = get(kind)
    try:
        old_spec = get(old_kind).spec
    except ValueError:
        old_spec = None
    new_fields = {f.name for f in fields(new.spec)}

    def shared(name):
        if name not in new_fields or old_spec is None or name not in {f.name for f in fields(old_spec)}:
            return False
        a, b = _owner(old_spec, name), _owner(new.spec, name)
        return a is not None and a is b

    out = set_path(data, "controller.kind", kind)
    c = out["controller"]
    kept, dropped = [], []
    for k in list(c):
        if k in ("kind", "nominal", "gains"):
            continue
        v = c[k]
        if k in ("P_hat0", "P_hat0_scale"):
            keep = "P_hat0" in new_fields and (old_spec is None or "P_hat0" in {f.name for f in fields(old_spec)})
        else:
            keep = not isinstance(v, str) and shared(k)
        (kept if keep else dropped).append(k)
        if not keep:
            c.pop(k)
    gains = c.get("gains", {})
    if isinstance(gains, dict):
        for k in list(gains):
            if shared(k):
                kept.append(f"gains.{k}")
            else:
                dropped.append(f"gains.{k}")
                gains.pop(k)
    return out, kept, dropped


def switch_note(old_kind: str, kind: str, kept, dropped) -> str:
    """The one line that says what switching the law from ``old_kind`` to ``kind`` kept and dropped."""
    from ..controllers.registry import get
    new, old = get(kind).title, old_kind
    try:
        old = get(old_kind).title
    except ValueError:
        pass
    line = f"controller.kind = {kind!r}: {new} replaces {old}"
    if dropped:
        line += f"; dropped {old}'s own {', '.join(dropped)}"
    if kept:
        line += f"; kept the gains both laws share ({', '.join(kept)})"
    return line + f"; {new} sets the rest by its design rule (docs/controllers.md)"
