"""Job files (TOML): loading and validation.

A job names the robot, the kinematic model, the mount, the path, the layers, the process and
the material (``docs/planning.md`` lists every key). Everything is checked here, before any
planning: an unknown key, a missing key, a value of the wrong type or out of range raises
:class:`JobError` naming the file, the table, the key, the value and what is allowed.

Units: every key carries its unit (``_m``, ``_mps``, ``_lpm``, ``_hz``, ``_s``); angles may be
given as ``*_rad`` or ``*_deg`` (one of the two). Inside, everything is SI.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from hoseprint import _checks
from hoseprint._toml import read_toml
from hoseprint.errors import HoseprintError
from hoseprint.models import known_models
from hoseprint.plan.pose.mount import Mount, mount_from_table
from hoseprint.plan.pose.twinpath import TwinSpec
from hoseprint.plan.timing.following import FOLLOWING
from hoseprint.plan.timing.schedule import ON_LIMIT
from hoseprint.plan.timing.shaper import SHAPERS
from hoseprint.plan.toolpath.layers import LayerSpec
from hoseprint.plan.toolpath.paths import PATH_KINDS, PathError, PathWarning, check_radius_for_bead
from hoseprint.process import BEAD_SHAPES, PAPER_MIX, Bead, MixDesign, Pump, speed_mps
from hoseprint.robot import Robot, RobotFileError

__all__ = [
    "DEFAULT_SHAPER",
    "TWIN_MODEL",
    "DynamicsSpec",
    "FillSpec",
    "IKSpec",
    "Job",
    "JobError",
    "MaterialSpec",
    "PathSpec",
    "PlanLimits",
    "ProcessSpec",
    "job_from_dict",
    "load_job",
]

_SECONDARY = ("least-bending", "travel-margin", "vertical")
_MIX_KEYS = tuple(f.name for f in fields(MixDesign))
_PRESETS = {"paper": PAPER_MIX}

_TOP = ("name", "robot", "model", "mount", "path", "layers", "process", "material", "pump", "ik",
        "plan", "twin", "dynamics")

#: ``model = "twin"``: plan with the mechanics twin (``docs/planning.md``, "Planning with
#: the twin"), not a kinematic model.
TWIN_MODEL = "twin"
_COMMON_PATH = ("kind", "axis_w", "step_m", "corner_stop_rad", "corner_stop_deg")
_PATH_KEYS: dict[str, tuple[str, ...]] = {
    "shape-sweep": (
        "theta_rad", "theta_deg", "section", "phi_start_rad", "phi_start_deg", "phi_end_rad",
        "phi_end_deg", "step_rad", "step_deg", "platform_xy_m",
    ),
    "circle": ("center_m", "radius_m", "start_angle_rad", "start_angle_deg", "clockwise"),
    "line": ("start_m", "end_m"),
    "polygon": ("vertices_m",),
    "polyline": ("file", "points_m", "closed"),
    "gcode": ("file", "offset_m", "scale", "center_xy_m", "use_feed", "chord_tolerance_m"),
}
_LAYER_KEYS = (
    "count", "height_m", "first_z_m", "seam_rotation_rad", "seam_rotation_deg",
    "travel_lift_m", "direct_travel_m", "alternate",
)
_PROCESS_KEYS = (
    "bead_width_m", "bead_height_m", "bead_shape", "speed_mps", "flow_lpm", "travel_speed_mps",
    "accel_mps2", "rate_hz", "on_limit",
)
_MATERIAL_KEYS = ("preset", "open_time_s", "strict_open_time", "waste_fraction", *_MIX_KEYS)
_PUMP_KEYS = ("min_flow_lpm", "max_flow_lpm", "max_pressure_bar")
_IK_KEYS = ("secondary", "step_m", "max_deviation_m")
_PLAN_KEYS = ("max_setpoints",)
_DYNAMICS_KEYS = ("shaper", "following")
#: The input shaper a job gets without ``[dynamics] shaper``: EI, robust to ±20 % of the
#: frequency (``docs/dynamics.md``, "Shaping the motion").
DEFAULT_SHAPER = "ei"
_TWIN_KEYS = ("pretension_m", "fill_density_kg_m3", "elements_per_span", "min_bend_radius_m",
              "max_axis_deviation_rad", "max_axis_deviation_deg", "intent_model", "min_tension_n")


class JobError(HoseprintError):
    """A job file that cannot be planned as written; the message names file, table and key."""


# -- value helpers -----------------------------------------------------------------------
class _Table:
    """A TOML table with its name, for messages; tracks which keys were read."""

    def __init__(self, source: str, name: str, data: Any, allowed: tuple[str, ...]) -> None:
        self.where = f"{source}: [{name}]" if name else source
        if not isinstance(data, dict):
            raise JobError(f"{self.where} must be a table, got {data!r}")
        unknown = [k for k in data if k not in allowed]
        if unknown:
            raise JobError(
                f"{self.where}: unknown key {unknown[0]!r}; allowed keys are {', '.join(allowed)}"
            )
        self.data = data

    def err(self, key: str, what: str, value: Any) -> JobError:
        return JobError(f"{self.where}: {key} must be {what}, got {value!r}")

    def has(self, key: str) -> bool:
        return key in self.data

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        positive: bool = False,
        nonneg: bool = False,
        required: bool = False,
    ) -> float | None:
        if key not in self.data:
            if required:
                raise JobError(f"{self.where}: missing key {key!r}")
            return default
        v = self.data[key]
        name = f"{self.where}: {key}"
        if positive:
            return _checks.positive(name, v, error=JobError)
        if nonneg:
            return _checks.nonnegative(name, v, error=JobError)
        return _checks.number(name, v, error=JobError)

    def angle(self, base: str, default: float | None = None, *, required: bool = False) -> Any:
        rad, deg = f"{base}_rad", f"{base}_deg"
        if rad in self.data and deg in self.data:
            raise JobError(f"{self.where}: give {rad} or {deg}, not both")
        if deg in self.data:
            return math.radians(self.number(deg))  # type: ignore[arg-type]
        if rad in self.data:
            return self.number(rad)
        if required:
            raise JobError(f"{self.where}: missing key {rad!r} (or {deg!r})")
        return default

    def boolean(self, key: str, default: bool) -> bool:
        v = self.data.get(key, default)
        if not isinstance(v, bool):
            raise self.err(key, "true or false", v)
        return v

    def string(self, key: str, default: str | None = None, *, choices: tuple = ()) -> Any:
        if key not in self.data:
            if default is None:
                raise JobError(f"{self.where}: missing key {key!r}")
            return default
        v = self.data[key]
        if not isinstance(v, str) or (choices and v not in choices):
            what = "one of " + ", ".join(repr(c) for c in choices) if choices else "a string"
            raise self.err(key, what, v)
        return v

    def vector(self, key: str, n: int, default: Any = None, *, required: bool = False) -> Any:
        if key not in self.data:
            if required:
                raise JobError(f"{self.where}: missing key {key!r}")
            return default
        v = self.data[key]
        if (
            not isinstance(v, list)
            or len(v) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
            or not all(math.isfinite(float(x)) for x in v)
        ):
            raise self.err(key, f"a list of {n} finite numbers", v)
        return tuple(float(x) for x in v)

    def points(self, key: str, minimum: int) -> tuple[tuple[float, float], ...]:
        if key not in self.data:
            raise JobError(f"{self.where}: missing key {key!r}")
        v = self.data[key]
        ok = isinstance(v, list) and len(v) >= minimum and all(
            isinstance(p, list)
            and len(p) == 2
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in p)
            and all(math.isfinite(float(x)) for x in p)
            for p in v
        )
        if not ok:
            raise self.err(key, f"a list of {minimum} or more [x, y] points in m", v)
        return tuple((float(p[0]), float(p[1])) for p in v)


# -- specs --------------------------------------------------------------------------------
@dataclass(frozen=True)
class PathSpec:
    """The ``[path]`` table, validated.

    Attributes
    ----------
    kind
        One of :data:`hoseprint.plan.toolpath.paths.PATH_KINDS`.
    params
        The kind's parameters in SI (angles in rad, files as absolute paths).
    axis_w
        Nozzle axis in W for task-space paths (unit), or None for "free"; default straight
        down ``(0, 0, -1)``.
    step_m
        Largest distance between task-space targets handed to the IK (or between platform
        waypoints of a shape sweep), m; None: the planner's default.
    corner_stop_rad
        The nozzle stops at corners sharper than this, rad.
    """

    kind: str
    params: dict[str, Any]
    axis_w: tuple[float, float, float] | None
    step_m: float | None
    corner_stop_rad: float


@dataclass(frozen=True)
class ProcessSpec:
    """The ``[process]`` table, validated (speeds in m/s, flow in L/min)."""

    bead: Bead
    speed_mps: float
    flow_lpm: float
    speed_given: bool
    travel_speed_mps: float
    accel_mps2: float
    rate_hz: float
    on_limit: str


@dataclass(frozen=True)
class MaterialSpec:
    """The ``[material]`` table: mix design, waste margin and open time."""

    preset: str
    mix: MixDesign
    waste_fraction: float
    open_time_s: float | None
    strict_open_time: bool


@dataclass(frozen=True)
class IKSpec:
    """The optional ``[ik]`` table: redundancy resolution and target spacing."""

    secondary: str = "least-bending"
    step_m: float = 5e-3
    max_deviation_m: float = 1e-4


@dataclass(frozen=True)
class PlanLimits:
    """The optional ``[plan]`` table: the largest job the planner takes on.

    ``max_setpoints``: a job whose estimated set-points (or waypoints) exceed it is refused
    before anything is allocated (``docs/planning.md``, "Limits on a job's size").
    """

    max_setpoints: float = 5e7


@dataclass(frozen=True)
class DynamicsSpec:
    """The optional ``[dynamics]`` table: how the planner meets the swaying hose.

    ``shaper``: the input shaper of the nozzle's motion for the hose's first modes at each
    stretch's poses and fill, one of :data:`~hoseprint.plan.timing.shaper.SHAPERS`
    (``"none"``: not shaped); default :data:`DEFAULT_SHAPER`.

    ``following``: ``"compensated"`` — each set-point's tendon lengths carry the board's
    predicted following error (:mod:`~hoseprint.plan.timing.following`: the PI loop supplying
    the twin's tension and the motor's back-EMF), so that the tendons follow the plan; only a
    twin plan knows its tensions, so it is the default of ``model = "twin"`` and refused for
    the others — ``"none"``: the lengths as planned (the default of a kinematic plan).
    """

    shaper: str = DEFAULT_SHAPER
    following: str = "none"


@dataclass(frozen=True)
class FillSpec:
    """What fills the hose while the job prints (``docs/planning.md``, "The full hose").

    The runner primes the line before the program's first set-point, so every row of a
    program runs with the hose full (the travel before priming is the runner's approach).

    Attributes
    ----------
    density_kg_m3
        The mortar's density, kg/m³ (0: the hose planned empty).
    source
        Where it comes from: ``"[material]"`` (the mix's fresh density) or ``"[twin]
        fill_density_kg_m3"``.
    bore_m
        The mortar column's diameter: the robot file's ``[hose] bore_diameter_m``, m.
    """

    density_kg_m3: float
    source: str
    bore_m: float

    @property
    def kg_per_m(self) -> float:
        """Mortar per metre of hose, kg/m."""
        return self.density_kg_m3 * math.pi * self.bore_m**2 / 4.0

    def to_dict(self) -> dict[str, Any]:
        """``summary.json`` ``fill``."""
        return {
            "state": "full" if self.density_kg_m3 > 0 else "empty",
            "density_kg_m3": self.density_kg_m3, "source": self.source, "bore_m": self.bore_m,
            "kg_per_m": self.kg_per_m, "full_from_setpoint": 0 if self.density_kg_m3 > 0
            else None,
            "priming": "the runner primes the line before the first set-point, at its "
                       "position; the travel before it (the runner's approach) is empty",
        }


@dataclass(frozen=True)
class Job:
    """A validated job.

    Attributes
    ----------
    source
        The file (or ``"<dict>"``).
    name
        The job's name (default: the file's stem).
    robot, robot_ref
        The robot and how the job named it (``"prototype"`` or a path).
    model
        Kinematic model name (``hoseprint.model``).
    mount
        The platform (:mod:`hoseprint.plan.pose.mount`).
    path, layers, process, material, pump, ik
        The validated tables; ``layers`` is None for a G-code job (its layers come from the
        G-code).
    warnings
        Things that are allowed but probably unintended.
    limits
        The ``[plan]`` table (size limit).
    twin
        The ``[twin]`` table (a ``model = "twin"`` job only; None otherwise).
    dynamics
        The ``[dynamics]`` table.
    fill
        What fills the hose while it prints (None: planned empty, a job built by hand).
    """

    source: str
    name: str
    robot: Robot
    robot_ref: str
    model: str
    mount: Mount
    path: PathSpec
    layers: LayerSpec | None
    process: ProcessSpec
    material: MaterialSpec
    pump: Pump
    ik: IKSpec
    warnings: tuple[str, ...] = field(default=())
    limits: PlanLimits = field(default_factory=PlanLimits)
    twin: TwinSpec | None = None
    dynamics: DynamicsSpec = field(default_factory=DynamicsSpec)
    fill: FillSpec | None = None


def _robot(value: Any, source: str, base_dir: Path) -> tuple[Robot, str]:
    if value == "prototype":
        return Robot.prototype(), "prototype"
    if not isinstance(value, str) or not value:
        raise JobError(f"{source}: robot must be \"prototype\" or a robot file path, got {value!r}")
    path = Path(value)
    if not path.is_absolute():
        path = base_dir / path
    try:
        return Robot.from_file(path), value
    except RobotFileError as exc:
        raise JobError(f"{source}: robot: {exc}") from None


def _file(t: _Table, key: str, base_dir: Path) -> str:
    value = t.string(key)
    path = Path(value)
    if not path.is_absolute():
        path = base_dir / path
    if not path.is_file():
        raise JobError(f"{t.where}: {key} {value!r} does not exist (looked for {path})")
    return str(path)


def _path(data: Any, source: str, base_dir: Path, n_sections: int) -> PathSpec:
    if not isinstance(data, dict):
        raise JobError(f"{source}: [path] must be a table, got {data!r}")
    kind = data.get("kind")
    if kind not in PATH_KINDS:
        raise JobError(
            f"{source}: [path] kind must be one of {', '.join(PATH_KINDS)}, got {kind!r}"
        )
    t = _Table(source, "path", data, _COMMON_PATH + _PATH_KEYS[kind])
    direction: Any = (0.0, 0.0, -1.0)
    if t.has("axis_w"):
        if data["axis_w"] == "free":
            direction = None
        elif isinstance(data["axis_w"], str):
            raise t.err("axis_w", "a list of 3 finite numbers or \"free\"",
                        data["axis_w"])
        else:
            direction = t.vector("axis_w", 3)
            norm = math.sqrt(sum(x * x for x in direction))
            if norm == 0.0:
                raise t.err("axis_w", "a non-zero vector or \"free\"", data["axis_w"])
            direction = tuple(x / norm for x in direction)
    step = t.number("step_m", None, positive=True)
    corner = t.angle("corner_stop", math.radians(30.0))
    if not 0.0 < corner <= math.pi:
        raise JobError(f"{t.where}: corner_stop must be in (0, 180] degrees, got {corner!r} rad")
    p: dict[str, Any] = {}
    if kind == "shape-sweep":
        p["theta_rad"] = t.angle("theta", required=True)
        if p["theta_rad"] < 0:
            raise t.err("theta", ">= 0", p["theta_rad"])
        sec = data.get("section", n_sections)
        if sec in ("both", "all"):
            sec = list(range(1, n_sections + 1))
        if isinstance(sec, int) and not isinstance(sec, bool):
            sec = [sec]
        if (
            not isinstance(sec, list)
            or not sec
            or not all(isinstance(k, int) and not isinstance(k, bool) for k in sec)
            or any(k < 1 or k > n_sections for k in sec)
            or len(set(sec)) != len(sec)
        ):
            raise t.err(
                "section", f"a section number 1..{n_sections}, a list of them, or \"both\"",
                data.get("section"),
            )
        p["sections"] = tuple(sec)
        p["phi_start_rad"] = t.angle("phi_start", 0.0)
        p["phi_end_rad"] = t.angle("phi_end", 2.0 * math.pi)
        span = p["phi_end_rad"] - p["phi_start_rad"]
        if span == 0.0 or abs(span) > 2.0 * math.pi + 1e-9:
            raise JobError(
                f"{t.where}: phi_end - phi_start must be non-zero and at most 2 pi in size, "
                f"got {span!r} rad"
            )
        p["step_rad"] = t.angle("step", math.radians(0.5))
        if p["step_rad"] <= 0:
            raise t.err("step", "> 0", p["step_rad"])
        p["platform_xy_m"] = t.vector("platform_xy_m", 2)
    elif kind == "circle":
        p["center_m"] = t.vector("center_m", 2, required=True)
        p["radius_m"] = t.number("radius_m", positive=True, required=True)
        p["start_angle_rad"] = t.angle("start_angle", 0.0)
        p["clockwise"] = t.boolean("clockwise", False)
    elif kind == "line":
        p["start_m"] = t.vector("start_m", 2, required=True)
        p["end_m"] = t.vector("end_m", 2, required=True)
        if p["start_m"] == p["end_m"]:
            raise JobError(f"{t.where}: end_m must differ from start_m, got {list(p['end_m'])}")
    elif kind == "polygon":
        p["vertices_m"] = t.points("vertices_m", 3)
    elif kind == "polyline":
        if t.has("file") == t.has("points_m"):
            raise JobError(f"{t.where}: give exactly one of file and points_m")
        p["closed"] = t.boolean("closed", False)
        if t.has("file"):
            p["file"] = _file(t, "file", base_dir)
        else:
            p["points_m"] = t.points("points_m", 3 if p["closed"] else 2)
    elif kind == "gcode":
        p["file"] = _file(t, "file", base_dir)
        p["offset_m"] = t.vector("offset_m", 3, (0.0, 0.0, 0.0))
        p["scale"] = t.number("scale", 1.0, positive=True)
        p["center_xy_m"] = t.vector("center_xy_m", 2)
        p["use_feed"] = t.boolean("use_feed", False)
        p["chord_tolerance_m"] = t.number("chord_tolerance_m", 1e-4, positive=True)
    return PathSpec(kind, p, direction, step, corner)


def _layers(data: Any, source: str) -> LayerSpec:
    t = _Table(source, "layers", data, _LAYER_KEYS)
    count = data.get("count")
    if count is None:
        raise JobError(f"{t.where}: missing key 'count'")
    _checks.integer(f"{t.where}: count", count, 1, error=JobError)
    return LayerSpec(
        count=count,
        height_m=t.number("height_m", positive=True, required=True),  # type: ignore[arg-type]
        first_z_m=t.number("first_z_m"),
        seam_rotation_rad=t.angle("seam_rotation", 0.0),
        travel_lift_m=t.number("travel_lift_m", 0.02, nonneg=True),  # type: ignore[arg-type]
        direct_travel_m=t.number("direct_travel_m", 1e-3, nonneg=True),  # type: ignore[arg-type]
        alternate=t.boolean("alternate", True),
    )


def _process(data: Any, source: str, layer_height: float | None) -> tuple[ProcessSpec, list]:
    t = _Table(source, "process", data, _PROCESS_KEYS)
    warnings = []
    width = t.number("bead_width_m", positive=True, required=True)
    height = t.number("bead_height_m", layer_height, positive=True)
    if height is None:
        raise JobError(f"{t.where}: missing key 'bead_height_m' (there is no [layers] height_m)")
    if layer_height is not None and abs(height - layer_height) > 1e-12:
        warnings.append(
            f"[process] bead_height_m {height:g} m differs from [layers] height_m "
            f"{layer_height:g} m"
        )
    shape = t.string("bead_shape", "rectangle", choices=BEAD_SHAPES)
    try:
        bead = Bead(width_m=width, height_m=height, shape=shape)  # type: ignore[arg-type]
    except ValueError as exc:
        raise JobError(f"{t.where}: bead: {exc}") from None
    if t.has("speed_mps") == t.has("flow_lpm"):
        raise JobError(f"{t.where}: give exactly one of speed_mps and flow_lpm")
    if t.has("speed_mps"):
        speed = t.number("speed_mps", positive=True)
        flow = speed * bead.area_m2 * 60_000.0  # type: ignore[operator]
    else:
        flow = t.number("flow_lpm", positive=True)
        speed = float(speed_mps(flow, bead))  # type: ignore[arg-type]
    travel = t.number("travel_speed_mps", speed, positive=True)
    return (
        ProcessSpec(
            bead=bead,
            speed_mps=float(speed),  # type: ignore[arg-type]
            flow_lpm=float(flow),  # type: ignore[arg-type]
            speed_given=t.has("speed_mps"),
            travel_speed_mps=float(travel),  # type: ignore[arg-type]
            accel_mps2=float(t.number("accel_mps2", 0.25, positive=True)),  # type: ignore[arg-type]
            rate_hz=float(t.number("rate_hz", 50.0, positive=True)),  # type: ignore[arg-type]
            on_limit=t.string("on_limit", "slow", choices=ON_LIMIT),
        ),
        warnings,
    )


def _material(data: Any, source: str) -> MaterialSpec:
    t = _Table(source, "material", data, _MATERIAL_KEYS)
    preset = t.string("preset", "paper", choices=tuple(_PRESETS))
    overrides = {k: data[k] for k in _MIX_KEYS if k in data}
    for k, v in overrides.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise t.err(k, "a number", v)
    try:
        mix = MixDesign(**{**{f.name: getattr(_PRESETS[preset], f.name)
                              for f in fields(MixDesign)}, **overrides})
    except ValueError as exc:
        raise JobError(f"{t.where}: {exc}") from None
    open_time = t.number("open_time_s", 1200.0, positive=True)
    waste = t.number("waste_fraction", 0.1, nonneg=True)
    return MaterialSpec(
        preset=preset,
        mix=mix,
        waste_fraction=float(waste),  # type: ignore[arg-type]
        open_time_s=open_time,
        strict_open_time=t.boolean("strict_open_time", False),
    )


def _pump(data: Any, source: str) -> Pump:
    t = _Table(source, "pump", data, _PUMP_KEYS)
    d = Pump()
    values = {
        "min_flow_lpm": t.number("min_flow_lpm", d.min_flow_lpm, nonneg=True),
        "max_flow_lpm": t.number("max_flow_lpm", d.max_flow_lpm, positive=True),
        "max_pressure_bar": t.number("max_pressure_bar", d.max_pressure_bar, positive=True),
    }
    try:
        return Pump(**values)  # type: ignore[arg-type]
    except ValueError as exc:
        raise JobError(f"{t.where}: {exc}") from None


def _ik(data: Any, source: str) -> IKSpec:
    t = _Table(source, "ik", data, _IK_KEYS)
    d = IKSpec()
    step = t.number("step_m", d.step_m, positive=True)
    deviation = t.number("max_deviation_m", d.max_deviation_m, positive=True)
    return IKSpec(
        secondary=t.string("secondary", d.secondary, choices=_SECONDARY),
        step_m=float(step),  # type: ignore[arg-type]
        max_deviation_m=float(deviation),  # type: ignore[arg-type]
    )


def _dynamics(data: Any, source: str, twin_model: bool) -> DynamicsSpec:
    t = _Table(source, "dynamics", data, _DYNAMICS_KEYS)
    following = t.string("following", "compensated" if twin_model else "none",
                         choices=FOLLOWING)
    if following == "compensated" and not twin_model:
        raise JobError(
            f"{source}: [dynamics] following = \"compensated\" needs model = \"twin\" (the "
            "compensation is computed from the twin's tendon tensions at each set-point); "
            "allowed with this model: \"none\"")
    return DynamicsSpec(shaper=t.string("shaper", DEFAULT_SHAPER, choices=SHAPERS),
                        following=following)


def _fill(data: dict[str, Any], material: MaterialSpec, robot: Robot, source: str,
          twin_model: bool) -> FillSpec:
    """The mortar in the hose: the mix's fresh density, or (a twin plan's) ``[twin]
    fill_density_kg_m3``."""
    twin = data.get("twin", {})
    bore = robot.hose.bore_diameter_m
    if twin_model and isinstance(twin, dict) and "fill_density_kg_m3" in twin:
        rho = _checks.nonnegative(f"{source}: [twin] fill_density_kg_m3",
                                  twin["fill_density_kg_m3"], error=JobError)
        return FillSpec(rho, "[twin] fill_density_kg_m3", bore)
    rho = material.mix.per_cubic_metre().fresh_density_kg_m3
    return FillSpec(float(rho), f"[material] preset {material.preset!r}: the mix's fresh "
                    "density", bore)


def _twin(data: Any, source: str, fill: FillSpec) -> TwinSpec:
    t = _Table(source, "twin", data, _TWIN_KEYS)
    d = TwinSpec()
    eps = t.data.get("elements_per_span", d.elements_per_span)
    if isinstance(eps, bool) or not isinstance(eps, int) or eps < 1:
        raise t.err("elements_per_span", "an integer >= 1", eps)
    axis_dev = t.angle("max_axis_deviation", d.max_axis_deviation_rad)
    if not (isinstance(axis_dev, float | int) and axis_dev > 0):
        raise t.err("max_axis_deviation_rad", "> 0", axis_dev)
    intent = t.string("intent_model", d.intent_model, choices=known_models())
    return TwinSpec(
        pretension_m=float(t.number("pretension_m", d.pretension_m, nonneg=True)),  # type: ignore[arg-type]
        fill_density_kg_m3=fill.density_kg_m3,
        elements_per_span=int(eps),
        min_bend_radius_m=t.number("min_bend_radius_m", None, positive=True),
        max_axis_deviation_rad=float(axis_dev),
        intent_model=intent,
        min_tension_n=float(t.number("min_tension_n", d.min_tension_n, nonneg=True)),  # type: ignore[arg-type]
    )


def _plan(data: Any, source: str) -> PlanLimits:
    t = _Table(source, "plan", data, _PLAN_KEYS)
    limit = t.number("max_setpoints", PlanLimits().max_setpoints, positive=True)
    if limit is not None and limit < 1:
        raise t.err("max_setpoints", ">= 1", limit)
    return PlanLimits(max_setpoints=float(limit))  # type: ignore[arg-type]


def _physical(path: PathSpec, layers: LayerSpec | None, process: ProcessSpec, source: str
              ) -> None:
    """Refuse jobs that cannot be printed as beads, at load time (the reason in the message).

    The rules are the path's and the layers' own (:func:`~hoseprint.plan.toolpath.paths.
    check_radius_for_bead`, :meth:`LayerSpec.check_bead`); a circle merely narrower than
    two beads is warned about when the toolpath is built, in the plan's notes.
    """
    width = process.bead.width_m
    try:
        if path.kind == "circle":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", PathWarning)
                check_radius_for_bead("[path] radius_m", path.params["radius_m"], width)
        if layers is not None:
            layers.check_bead(width)
    except PathError as exc:
        raise JobError(f"{source}: {exc}") from None


def job_from_dict(
    data: dict[str, Any], *, source: str = "<dict>", base_dir: str | Path = "."
) -> Job:
    """Validate parsed job tables (the TOML document as a dict).

    Parameters
    ----------
    data
        The document.
    source
        Name for messages (the file).
    base_dir
        Directory that relative file names (robot, polyline, G-code) are relative to.

    Raises
    ------
    JobError
        For anything the planner cannot use as written (the message names the key).
    """
    base = Path(base_dir)
    if isinstance(data, dict) and "section" in data and "path" not in data:
        raise JobError(
            f"{source}: this is a robot file (it has [[section]] tables), not a job: name it "
            "in a job's robot = \"...\" key (relative to the job file), or pass it as --robot "
            "to the drive and run commands"
        )
    top = _Table(source, "", data, _TOP)
    for key in ("mount", "path", "process"):
        if key not in data:
            raise JobError(f"{source}: missing table [{key}]")
    name = top.string("name", Path(source).stem if source != "<dict>" else "job")
    robot, robot_ref = _robot(data.get("robot", "prototype"), source, base)
    model_name = top.string("model", "euler")
    if model_name not in (*known_models(), TWIN_MODEL):
        raise JobError(
            f"{source}: model must be one of {', '.join((*known_models(), TWIN_MODEL))}, got "
            f"{model_name!r}"
        )
    try:
        mount = mount_from_table(data["mount"], source=f"{source}: [mount]")
    except ValueError as exc:
        raise JobError(str(exc)) from None
    path = _path(data["path"], source, base, robot.n_sections)
    if path.kind == "gcode":
        if "layers" in data:
            raise JobError(
                f"{source}: [layers] is not allowed with [path] kind = \"gcode\": the layers "
                "come from the G-code's Z heights"
            )
        layers = None
    else:
        if "layers" not in data:
            raise JobError(f"{source}: missing table [layers]")
        try:
            layers = _layers(data["layers"], source)
        except JobError:
            raise
        except ValueError as exc:
            raise JobError(f"{source}: [layers]: {exc}") from None
    process, warnings = _process(
        data["process"], source, None if layers is None else layers.height_m
    )
    material = _material(data.get("material", {}), source)
    pump = _pump(data.get("pump", {}), source)
    ik = _ik(data.get("ik", {}), source)
    limits = _plan(data.get("plan", {}), source)
    dynamics = _dynamics(data.get("dynamics", {}), source, model_name == TWIN_MODEL)
    fill = _fill(data, material, robot, source, model_name == TWIN_MODEL)
    twin = None
    if model_name == TWIN_MODEL:
        twin = _twin(data.get("twin", {}), source, fill)
        if path.axis_w is None:
            raise JobError(
                f"{source}: [path] axis_w = \"free\" is not planned with model = \"twin\" "
                "(the twin's IK needs the nozzle axis); give the axis, e.g. [0, 0, -1]"
            )
    elif "twin" in data:
        raise JobError(
            f"{source}: [twin] is only read with model = \"twin\", got model = {model_name!r}"
        )
    _physical(path, layers, process, source)
    return Job(
        source=source,
        name=name,
        robot=robot,
        robot_ref=robot_ref,
        model=model_name,
        mount=mount,
        path=path,
        layers=layers,
        process=process,
        material=material,
        pump=pump,
        ik=ik,
        warnings=tuple(warnings),
        limits=limits,
        twin=twin,
        dynamics=dynamics,
        fill=fill,
    )


def load_job(path: str | Path) -> Job:
    """Load and validate a job TOML file.

    Raises
    ------
    JobError
        Missing file, invalid TOML, or any invalid key (the message names it).
    """
    path = Path(path)
    data = read_toml(path, JobError, "job file")
    return job_from_dict(data, source=str(path), base_dir=path.parent)
