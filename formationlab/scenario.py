"""Scenarios: the validated, fully resolved description of one simulation.

A scenario is plain data (YAML or a dict) validated by pydantic models, strict: unknown keys get
"did you mean", wrong types get the field path and what is expected, and every error of a file
is reported at once in a :class:`ScenarioError` (a :class:`~formationlab.errors.ConfigError`).
:meth:`Scenario.resolved` returns the scenario with every default filled in — written as
``scenario.yaml`` next to a run, and giving the same run when loaded again.

Units are SI everywhere (m, s, rad, kg, N, N·m). Robots are numbered from 1.
"""

from __future__ import annotations

import re
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)

from formationlab._jsonschema import GainsSchema, ModelParamsSchema, TeamOrListSchema
from formationlab._schema import Finite, NonNegFloat, PosFloat, StrictBool, StrictInt
from formationlab._schema import Strict as _Strict
from formationlab.autoplan import AutoOptions
from formationlab.errors import ConfigError, did_you_mean_hint
from formationlab.laws import get_law
from formationlab.models import get_model
from formationlab.planning import Switch
from formationlab.reference import PathItem, path_errors
from formationlab.world import World

if typing.TYPE_CHECKING:
    from formationlab.compiled import CompiledScenario

__all__ = ["Scenario", "ScenarioError", "load_scenario", "parse_scenario"]


class ScenarioError(ConfigError):
    """One or more problems in a scenario; ``errors`` lists them as ConfigErrors.

    Examples
    --------
    >>> try:
    ...     parse_scenario({"law": {"name": "coupld"}, "integration": {"dt": -1.0}})
    ... except ScenarioError as err:
    ...     print(len(err.errors), [e.field for e in err.errors], isinstance(err, ConfigError))
    2 ['law.name', 'integration.dt'] True
    """

    def __init__(self, errors: list[ConfigError], source: str | None = None):
        self.errors = errors
        first = errors[0]
        super().__init__(first.field, first.value, first.expected, first.hint)
        text = "; ".join(str(ConfigError(e.field, e.value, e.expected, e.hint)) for e in errors)
        if source:
            text = f"{source}: {text}"
        self.args = (text,)

    def __str__(self) -> str:
        return self.args[0]


class Robot(_Strict):
    """Physical parameters of one robot (paper Eq. 1)."""

    m: PosFloat = Field(10.0, description="mass [kg]")
    J: PosFloat = Field(1.0, description="moment of inertia about the axle centre [kg·m²]")
    L: Finite = Field(0.5, description="distance from axle centre to the hand point [m], ≠ 0")
    radius: PosFloat = Field(0.3, description="radius of the robot's disc [m]")

    @field_validator("L")
    @classmethod
    def _nonzero(cls, value: float) -> float:
        if value == 0:
            raise ValueError("a hand-point distance L ≠ 0 m (the linearization needs L ≠ 0)")
        return value


class Team(_Strict):
    """Shorthand for a team: ``count`` robots with the same parameters, some overridden."""

    count: StrictInt = Field(5, ge=2, description="number of robots")
    m: PosFloat = 10.0
    J: PosFloat = 1.0
    L: Finite = 0.5
    radius: PosFloat = 0.3
    overrides: dict[int, dict[str, Any]] = Field(
        default_factory=dict, description="robot number (1-based) → parameters that differ"
    )

    def expand(self) -> list[dict[str, Any]]:
        base = {"m": self.m, "J": self.J, "L": self.L, "radius": self.radius}
        robots = [dict(base) for _ in range(self.count)]
        for number, values in self.overrides.items():
            if not 1 <= number <= self.count:
                raise ValueError(f"override for robot {number}: robots are 1…{self.count}")
            robots[number - 1].update(values)
        return robots


class RobotModelSection(_Strict):
    """The robot model (docs/models.md) and its own parameters."""

    model_config = ConfigDict(extra="allow", validate_default=True, frozen=True)
    name: str = Field("unicycle", description="a registered robot model (docs/models.md)")
    _params: Any = PrivateAttr(None)

    @model_validator(mode="after")
    def _parse(self) -> RobotModelSection:
        params_type = get_model(self.name).params
        try:
            self._params = params_type.model_validate(self.model_extra or {})
        except ValidationError as exc:
            errors = [_convert(e, params_type, prefix=("model",)) for e in exc.errors()]
            raise ScenarioError(errors) from None
        return self

    def params(self) -> BaseModel:
        """The model's validated parameters (its ``params`` pydantic model)."""
        return self._params

    def __eq__(self, other: object) -> bool:
        # the same model with the same parameters, whether a default was written out or not
        return (
            isinstance(other, RobotModelSection)
            and self.name == other.name
            and self.params() == other.params()
        )

    __hash__ = None  # type: ignore[assignment]


class Law(_Strict):
    """The control law and its gains, under the symbols of the law's equation (docs/laws.md)."""

    model_config = ConfigDict(extra="allow", validate_default=True, frozen=True)
    name: str = Field("coupled", description="a registered law (docs/laws.md)")
    feedforward: StrictBool = Field(True, description="add ḧ^d and damp the error velocity")
    _gains: dict[str, Any] | None = PrivateAttr(None)

    @model_validator(mode="after")
    def _parse(self) -> Law:
        self._gains = get_law(self.name).parse_gains(self.model_extra or {}, prefix="law")
        return self

    def __eq__(self, other: object) -> bool:
        # the same law with the same gains, whether a default was written out or not
        if not isinstance(other, Law):
            return False
        mine, theirs = self.gains(), other.gains()
        return (
            (self.name, self.feedforward) == (other.name, other.feedforward)
            and mine.keys() == theirs.keys()
            and all(np.array_equal(mine[k], theirs[k]) for k in mine)
        )

    __hash__ = None  # type: ignore[assignment]

    def gains(self) -> dict[str, Any]:
        """Validated gains (floats or 2×2 arrays), defaults filled (parsed once)."""
        if self._gains is None:
            self._gains = get_law(self.name).parse_gains(self.model_extra or {}, prefix="law")
        return dict(self._gains)

    def resolved(self) -> dict[str, Any]:
        law = get_law(self.name)
        return {"name": self.name, "feedforward": self.feedforward, **law.resolved(self.gains())}


class Comms(_Strict):
    """Sampling, delays, losses and calculation order (docs/analysis.md shows what each does)."""

    order: Literal["synchronous", "sequential"] = Field(
        "synchronous", description="all robots from one snapshot, or one after the other"
    )
    latency_own: NonNegFloat = Field(0.0, description="delay of the robot's own measurement [s]")
    latency_neighbour: NonNegFloat = Field(0.0, description="delay of neighbour data [s]")
    loss: float = Field(
        0.0, ge=0.0, lt=1.0, strict=True, description="probability a message is lost"
    )


class Limits(_Strict):
    """Actuator limits; ``null`` means unlimited."""

    force: PosFloat | None = Field(None, description="max |F| [N]")
    torque: PosFloat | None = Field(None, description="max |τ| [N·m]")


class Noise(_Strict):
    """Standard deviations of Gaussian sensor noise."""

    position: NonNegFloat = Field(0.0, description="on x and y [m]")
    heading: NonNegFloat = Field(0.0, description="on θ [rad]")
    speed: NonNegFloat = Field(0.0, description="on v [m/s]")
    turn_rate: NonNegFloat = Field(0.0, description="on ω [rad/s]")

    def vector(self) -> np.ndarray:
        return np.array([self.position, self.position, self.heading, self.speed, self.turn_rate])


class Integration(_Strict):
    """Time stepping."""

    dt: PosFloat = Field(0.001, description="physics step (RK4) [s]")
    control_period: PosFloat = Field(0.01, description="controller period, a multiple of dt [s]")
    duration: PosFloat = Field(30.0, description="simulated time [s]")
    log_every: StrictInt = Field(1, ge=1, description="log one row every this many control ticks")

    @model_validator(mode="after")
    def _multiples(self) -> Integration:
        ratio = self.control_period / self.dt
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ValueError(
                f"integration.control_period: got {self.control_period!r}, expected a whole "
                f"multiple of dt = {self.dt!r}"
            )
        return self

    @property
    def steps_per_tick(self) -> int:
        return round(self.control_period / self.dt)

    @property
    def n_ticks(self) -> int:
        return max(1, round(self.duration / self.control_period))


class Formation(_Strict):
    """The shape the team holds (see :mod:`formationlab.formations`)."""

    shape: str = Field("line", description="a registered shape (docs/formations.md)")
    spacing: PosFloat = Field(2.0, description="neighbour distance d [m]")
    half_angle_deg: Finite = Field(45.0, description="arm half-angle of wedge/vee/echelon/j [°]")
    centre: Literal["leader", "centroid"] = Field(
        "leader", description="reference point: robot 1's slot, or the slots' centroid"
    )
    offsets: list[tuple[Finite, Finite]] | None = Field(None, description="custom slots [m]")


class Motion(_Strict):
    """How the formation frame moves.

    ``static``: it stays at ``start``. ``constant_velocity``: it moves at ``velocity`` forever.
    ``path``: it follows ``path`` (a list of primitives, each with a smooth start and stop).
    ``goal``: the route to ``goal`` through the world is planned (:mod:`formationlab.autoplan`,
    docs/planning.md) and the scenario holds it as a ``path`` with one ``waypoints`` primitive,
    the goal kept in ``goal`` and the planner's report in ``autoplan``.
    """

    kind: Literal["static", "constant_velocity", "path", "goal"] = Field(
        "static", description="how the formation frame moves"
    )
    start: tuple[Finite, Finite, Finite] = Field((0.0, 0.0, 0.0), description="x, y [m], ψ [rad]")
    velocity: tuple[Finite, Finite] = Field((0.0, 0.0), description="for constant_velocity [m/s]")
    cruise_speed: PosFloat = Field(0.5, description="for path [m/s]")
    max_accel: PosFloat = Field(0.25, description="for path [m/s²]")
    path: list[PathItem] = Field(
        default_factory=list, description="path primitives, driven in order (see Path primitives)"
    )
    goal: tuple[Finite, Finite] | None = Field(
        None, description="for goal: where the formation frame ends [m] (the route is planned)"
    )
    autoplan: dict[str, Any] | None = Field(
        None,
        description="the planner's report when the path and plan were planned (route, "
        "switches, reasons, expected clearances); written by the planner, not read by the engine",
    )

    @field_validator("path")
    @classmethod
    def _primitives(cls, path: list[dict[str, Any]]) -> list[dict[str, Any]]:
        # Kinds and parameters of every item, checked by the primitives themselves (messages
        # and field paths as PathMotion gives them); see formationlab.reference.schema.
        errors = path_errors(path, "motion.path")
        if errors:
            raise ScenarioError(errors)
        return path


class Initial(_Strict):
    """Where the robots start: at their slots, displaced, or at explicit states."""

    offset: tuple[Finite, Finite] = Field(
        (0.0, 0.0), description="displacement of every hand point from its slot [m]"
    )
    position_noise: NonNegFloat = Field(0.0, description="std of random hand displacement [m]")
    heading_noise: NonNegFloat = Field(0.0, description="std of random heading error [rad]")
    match_velocity: StrictBool = Field(True, description="start with the reference velocity")
    states: list[list[Finite]] | None = Field(
        None,
        description="explicit state per robot in the robot model's columns (unicycle: x, y, θ, "
        "v, ω), overrides everything else",
    )


class Event(_Strict):
    """A timed event (DESIGN §9): at the first control tick with ``t ≥ at``, either set the
    fields of ``set`` (dotted paths, as ``--set`` takes them) to the values given, or a robot
    fails (``robot`` + ``fails``) or joins (``robot`` + ``joins``; docs/failures.md).

    Run-time fields only in ``set``: the law's gains and ``law.feedforward``, ``comms.*``,
    ``noise.*``, ``limits.*``, the robots' ``m, J, L``, the robot model's parameters,
    ``formation.*`` (the slots change at once) and ``integration.control_period`` and
    ``metrics.divergence_threshold``. A field that would change array shapes or the time grid
    (the number of robots, the topology, ``dt``), the law or model itself, or what is fixed at
    the start (motion, world, plan, initial state, seed) is refused.

    ``fails: stop`` — the robot stops dead where it is, stays there as an obstacle and sends
    nothing more; ``fails: vanish`` — it leaves the world too. ``joins: [x, y]`` — the robot
    (listed in ``robots``, absent until now) appears at rest at that point, heading along the
    formation, and asks to join.
    """

    at: NonNegFloat = Field(description="time [s]; the event acts at the first tick with t ≥ at")
    set: dict[str, Any] | None = Field(None, description="dotted path → value, e.g. {law.kf: 2.0}")
    robot: Annotated[int, Field(strict=True, ge=1)] | None = Field(
        None, description="for fails/joins: the robot number"
    )
    fails: Literal["stop", "vanish"] | None = Field(
        None, description="the robot fails: stops dead (an obstacle) or vanishes"
    )
    joins: tuple[Finite, Finite] | None = Field(
        None, description="the robot appears at this point [m] and joins the team"
    )

    @model_validator(mode="after")
    def _one_kind(self) -> Event:
        kinds = [k for k in ("set", "fails", "joins") if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError(
                f"event: got {kinds or 'none of set, fails, joins'}, expected exactly one of "
                "set, fails, joins"
            )
        if kinds[0] == "set" and self.robot is not None:
            raise ValueError(f"robot: got {self.robot}, expected no robot with set")
        if kinds[0] != "set" and self.robot is None:
            raise ValueError(f"robot: got None, expected the robot that {kinds[0][:-1]}s")
        return self

    @model_serializer(mode="wrap")
    def _only_given(self, handler: Any) -> dict[str, Any]:
        # an event is written with its own keys: {at, set} or {at, robot, fails|joins}
        return {k: v for k, v in handler(self).items() if v is not None}

    @property
    def kind(self) -> str:
        """``set``, ``fails`` or ``joins``."""
        return "set" if self.set is not None else "fails" if self.fails is not None else "joins"


class Recovery(_Strict):
    """How the team notices a lost robot and closes ranks (docs/failures.md). Used only when
    an event makes a robot fail or join."""

    timeout: PosFloat = Field(
        0.5, description="silence after which a robot declares a neighbour failed [s]"
    )
    transition: PosFloat = Field(5.0, description="duration of the morph to the new slots [s]")
    avoid_distance: PosFloat = Field(
        1.0, description="gap between discs below which a robot steers round a stopped one [m]"
    )
    avoid_accel: PosFloat = Field(1.5, description="largest acceleration of that steering [m/s²]")


class Metrics(_Strict):
    """Thresholds used by the engine and the metrics."""

    settle_band: PosFloat = Field(0.05, description="band of the settling time [m]")
    stable_threshold: PosFloat = Field(1.0, description="error that ends stable_distance [m]")
    divergence_threshold: PosFloat = Field(
        100.0, description="formation error at which the engine stops a team as diverged [m]"
    )


class AutoPlan(_Strict):
    """``plan: {auto: {...}}``: plan the switches with these options (see AutoOptions)."""

    auto: AutoOptions | None = Field(None, description="the planner's options")


class Scenario(_Strict):
    """A complete simulation description. Everything has a default.

    Examples
    --------
    >>> sc = Scenario.model_validate({"robots": {"count": 3}, "law": {"name": "saturated"}})
    >>> len(sc.robots), sc.law.name, sc.law.gains()["k"]
    (3, 'saturated', 1.0)
    """

    name: str = Field("scenario", description="name of the run (default output folder)")
    description: str = Field("", description="one line shown by `formationlab scenarios`")
    robots: Annotated[list[Robot], TeamOrListSchema(Robot, Team)] = Field(
        default_factory=lambda: [Robot() for _ in range(5)],
        description="the team, robot 1 first (or the count/overrides shorthand)",
    )
    model: Annotated[
        RobotModelSection, ModelParamsSchema(RobotModelSection.model_fields["name"].default)
    ] = Field(default_factory=lambda: RobotModelSection(), description="robot dynamics")
    law: Annotated[Law, GainsSchema(Law.model_fields["name"].default)] = Field(
        default_factory=Law, description="control law and gains"
    )
    topology: Literal["ring", "chain", "complete"] | list[list[StrictInt]] = Field(
        "ring", description="who talks to whom, or explicit 1-based neighbour lists"
    )
    formation: Formation = Field(default_factory=Formation, description="the shape held")
    motion: Motion = Field(default_factory=Motion, description="the formation frame's motion")
    initial: Initial = Field(default_factory=Initial, description="initial robot states")
    comms: Comms = Field(default_factory=Comms, description="order, latency, packet loss")
    limits: Limits = Field(default_factory=Limits, description="actuator limits")
    noise: Noise = Field(default_factory=Noise, description="sensor noise")
    integration: Integration = Field(default_factory=Integration, description="time grid")
    world: World = Field(default_factory=World, description="walls, doors, obstacles")
    plan: list[Switch] | Literal["auto"] | AutoPlan = Field(
        default_factory=list,
        description="formation switches, or auto / {auto: {...}} to plan them (docs/planning.md)",
    )
    events: list[Event] = Field(
        default_factory=list,
        description="timed changes: run-time fields (parameters), robot failures and joins",
    )
    recovery: Recovery = Field(
        default_factory=Recovery, description="failure detection and re-forming"
    )
    metrics: Metrics = Field(default_factory=Metrics, description="thresholds")
    seed: StrictInt = Field(0, ge=0, description="seed of every random draw")

    @model_validator(mode="before")
    @classmethod
    def _expand_plan(cls, data: Any) -> Any:
        # motion.kind: goal / plan: auto → the concrete path and switches (formationlab.autoplan)
        from formationlab.autoplan import expand, is_auto

        return expand(data) if is_auto(data) else data

    @model_validator(mode="after")
    def _concrete(self) -> Scenario:
        # planning happens on the data (``_expand_plan``); a model built field by field is not
        if not isinstance(self.plan, list):
            raise ValueError("plan: got auto, expected switches planned by parse_scenario")
        if self.motion.kind == "goal":
            raise ValueError("motion.kind: got 'goal', expected a route planned by parse_scenario")
        return self

    @model_validator(mode="before")
    @classmethod
    def _expand_team(cls, data: Any) -> Any:
        if isinstance(data, dict) and isinstance(data.get("robots"), dict):
            try:
                team = Team.model_validate(data["robots"])
                robots = team.expand()
            except ValidationError as exc:
                errors = [_convert(e, Team, prefix=("robots",)) for e in exc.errors()]
                raise ScenarioError(errors) from None
            except ValueError as exc:
                raise ConfigError(
                    "robots.overrides", data["robots"].get("overrides"), str(exc)
                ) from None
            data = {**data, "robots": robots}
        return data

    _compiled: Any = PrivateAttr(None)

    def compile(
        self, previous: CompiledScenario | None = None, changed: frozenset[str] | None = None
    ) -> CompiledScenario:
        """The scenario compiled once (:mod:`formationlab.compiled`); cached on the scenario.

        ``previous``, the compiled form of a related scenario, lends every piece whose inputs
        are unchanged (``changed``: the only sections that may differ from its scenario, if
        known). Raises :class:`ScenarioError` if the scenario does not compile.
        """
        if self._compiled is None:
            from formationlab.compiled import compile_scenario

            try:
                self._compiled = compile_scenario(self, previous, changed)
            except ScenarioError:
                raise
            except ConfigError as exc:
                raise ScenarioError([exc]) from None
        return self._compiled

    def __getstate__(self) -> dict[str, Any]:
        # a scenario travels (to a worker process) without its compiled form: the frame table
        # of a long run is hundreds of MB, and the receiver compiles it again if it needs it
        state = super().__getstate__()
        state["__pydantic_private__"] = {**state["__pydantic_private__"], "_compiled": None}
        return state

    def formations(self) -> list[Formation]:
        """The initial formation, then the target of every planned switch."""
        out = [self.formation]
        base = self.formation.model_dump()
        for k, switch in enumerate(self.plan):
            try:
                out.append(Formation.model_validate({**base, **switch.formation}))
            except ValidationError as exc:
                where = ("plan", k, "formation")
                errors = [_convert(e, Formation, prefix=where) for e in exc.errors()]
                raise ScenarioError(errors) from None
        return out

    def shapes(self) -> list[np.ndarray]:
        """Slot offsets ``(N, 2)`` of :meth:`formations` (read-only arrays)."""
        return list(self.compile().shapes)

    @property
    def n_robots(self) -> int:
        return len(self.robots)

    def resolved(self) -> dict[str, Any]:
        """Every value, defaults filled, as plain YAML-able data (the fixed keys of
        docs/scenarios.md: ``robots, law, topology, integration, seed`` …)."""
        data = self.model_dump(mode="json")
        data["model"] = {"name": self.model.name, **self.model.params().model_dump(mode="json")}
        data["law"] = _plain(self.law.resolved())
        return _plain(data)

    def with_overrides(self, overrides: dict[str, Any]) -> Scenario:
        """A copy with dotted-path values replaced, e.g. ``{"law.kg": 2.0}``.

        Paths are dotted keys with 1-based item numbers, in either spelling the error messages
        use: ``world.walls.1.doors.1.width`` or ``world.walls[1].doors[1].width``.
        ``robots.count`` resizes the team (new robots copy the last one), ``robots.m`` (any
        robot parameter) sets it for every robot. A new ``law.name`` (or ``model.name``)
        starts from that law's (model's) defaults, then takes the other ``law.*`` overrides.
        The result is compiled reusing this scenario's compiled pieces.
        """
        data = self.resolved()
        data["law"].pop("P", None)
        overrides = {normalise_path(k): v for k, v in overrides.items()}
        if overrides.get("law.name", self.law.name) != self.law.name:
            # another law has other gains: start from its defaults
            data["law"] = {"name": self.law.name, "feedforward": self.law.feedforward}
        if overrides.get("model.name", self.model.name) != self.model.name:
            data["model"] = {"name": self.model.name}
        for path, value in overrides.items():
            _set_path(data, path, value)
        return parse_scenario(data, previous=self._compiled)

    def with_seed(self, seed: int) -> Scenario:
        """A copy with another ``seed`` and nothing else changed: what the runs of one
        setting in a sweep differ by. The same scenario as ``with_overrides({"seed": seed})``
        without validating every other field again (they are valid: this scenario holds
        them); compiled lending this one's pieces (only the random draws depend on the seed).

        Examples
        --------
        >>> from formationlab.catalogue import get_scenario
        >>> sc = get_scenario("line-forward")
        >>> sc.with_seed(7) == sc.with_overrides({"seed": 7}), sc.with_seed(7).seed
        (True, 7)
        """
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ConfigError("seed", seed, "an integer ≥ 0")
        copy = self.model_copy(update={"seed": int(seed)})
        copy._compiled = None
        copy.compile(self._compiled, changed=frozenset({"seed"}))
        return copy


def normalise_path(path: str) -> str:
    """``world.walls[1].doors[2].width`` → ``world.walls.1.doors.2.width`` (both are 1-based).

    Examples
    --------
    >>> normalise_path("world.walls[1].doors[2].width"), normalise_path("law.kg")
    ('world.walls.1.doors.2.width', 'law.kg')
    """
    return re.sub(r"\[(\d+)\]", r".\1", str(path).strip())


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def _set_path(data: dict, path: str, value: Any) -> None:
    keys = path.split(".")
    if keys[0] == "robots" and len(keys) == 2 and not keys[1].isdigit():
        _set_team(data, keys[1], value, path)
        return
    node: Any = data
    for depth, key in enumerate(keys[:-1]):
        if isinstance(node, list):
            node = node[_index(key, len(node), ".".join(keys[: depth + 1]))]
            continue
        if key not in node or not isinstance(node[key], dict | list):
            raise _unknown_path(path, key, node)
        node = node[key]
    last = keys[-1]
    if isinstance(node, list):
        node[_index(last, len(node), path)] = value
    elif last in node or (keys[0] in ("law", "model") and len(keys) == 2):
        # a new law or model brings its own keys: its validation names any unknown one
        node[last] = value
    else:
        raise _unknown_path(path, last, node)


def _set_team(data: dict, key: str, value: Any, path: str) -> None:
    """``robots.count`` resizes the team; ``robots.<parameter>`` sets it on every robot."""
    robots = data["robots"]
    if key == "count":
        if isinstance(value, bool) or not isinstance(value, int) or value < 2:
            raise ConfigError(path, value, "a whole number of robots ≥ 2")
        data["robots"] = [dict(r) for r in robots[:value]] + [
            dict(robots[-1]) for _ in range(value - len(robots))
        ]
        states = data.get("initial", {}).get("states")
        if states is not None and len(states) != value:
            raise ConfigError(
                path, value, f"{len(states)} robots, as many as initial.states gives",
                "change initial.states too, or remove it",
            )  # fmt: skip
        return
    if key not in Robot.model_fields:
        raise _unknown_path(path, key, {"count": None, **Robot.model_fields})
    for robot in robots:
        robot[key] = value


def _index(key: str, size: int, path: str) -> int:
    if not key.isdigit() or not 1 <= int(key) <= size:
        raise ConfigError(path, key, f"an item number from 1 to {size}")
    return int(key) - 1


def _unknown_path(path: str, key: str, node: Any) -> ConfigError:
    choices = list(node) if isinstance(node, dict) else []
    return ConfigError(path, key, "a key of the scenario", did_you_mean_hint(key, choices))


# --- turning pydantic's errors into ours ----------------------------------------------------


def _loc_text(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part + 1}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def _model_at(model: type[BaseModel], loc: tuple) -> type[BaseModel] | None:
    current: Any = model
    for part in loc:
        if isinstance(part, int):
            continue
        if not (isinstance(current, type) and issubclass(current, BaseModel)):
            return None
        field = current.model_fields.get(part)
        if field is None:
            return None
        current = inner_model(field.annotation)
    return current if isinstance(current, type) and issubclass(current, BaseModel) else None


def inner_model(annotation: Any) -> type[BaseModel] | None:
    """The pydantic model inside an annotation (``list[Robot]`` → Robot, ``X | None`` → X)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        found = inner_model(arg)
        if found is not None:
            return found
    return None


_EXPECTED = {
    "float_parsing": "a number",
    "float_type": "a number",
    "int_parsing": "a whole number",
    "int_type": "a whole number",
    "int_from_float": "a whole number",
    "bool_parsing": "true or false",
    "bool_type": "true or false",
    "string_type": "a string",
    "list_type": "a list",
    "tuple_type": "a list",
    "dict_type": "a mapping",
    "model_type": "a mapping",
    "finite_number": "a finite number",
    "missing": "a value (this field is required)",
}


def _convert(err: dict, model: type[BaseModel], prefix: tuple = ()) -> ConfigError:
    loc = prefix + tuple(err.get("loc", ()))
    kind = err.get("type", "")
    value = err.get("input")
    if kind == "extra_forbidden":
        parent = _model_at(model, loc[len(prefix) : -1])
        choices = list(parent.model_fields) if parent else []
        key = str(loc[-1])
        hint = did_you_mean_hint(key, choices)
        return ConfigError(_loc_text(loc), key, "a known key: " + ", ".join(choices), hint)
    if kind == "value_error":
        exc = err.get("ctx", {}).get("error")
        if isinstance(exc, ScenarioError):
            return exc.errors  # type: ignore[return-value]  (flattened by the caller)
        if isinstance(exc, ConfigError):
            return exc
        message = str(exc) if exc is not None else err.get("msg", "")
        if ": got " in message and ", expected " in message:
            field, rest = message.split(": got ", 1)
            got, expected = rest.split(", expected ", 1)
            # a model's own check names its field (or the model); say where the model is
            where = _model_at(model, loc[len(prefix) :]) if loc else None
            if where is not None and "." not in field:
                field = _loc_text(loc) + (f".{field}" if field in where.model_fields else "")
            return ConfigError(field, _Raw(got), expected)
        if message.startswith(("robots: expected", "initial.states: expected")):
            field, expected = message.split(": expected ", 1)
            return ConfigError(field, value, expected)
        return ConfigError(_loc_text(loc) or "scenario", value, message)
    ctx = err.get("ctx", {})
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        sign = {"greater_than": ">", "greater_than_equal": "≥", "less_than": "<",
                "less_than_equal": "≤"}[kind]  # fmt: skip
        bound = next(iter(ctx.values()))
        return ConfigError(_loc_text(loc), value, f"a number {sign} {bound}")
    if kind in ("literal_error", "enum"):
        return ConfigError(_loc_text(loc), value, "one of " + str(ctx.get("expected", "")))
    expected = _EXPECTED.get(kind, err.get("msg", "a valid value"))
    return ConfigError(_loc_text(loc) or "scenario", value, expected)


class _Raw:
    """A value already printed in a message (kept verbatim by ConfigError)."""

    def __init__(self, text: str):
        self.text = text

    def __repr__(self) -> str:
        return self.text


def parse_scenario(
    data: Any, source: str | None = None, previous: CompiledScenario | None = None
) -> Scenario:
    """Validate plain data into a compiled :class:`Scenario` (all schema problems in one
    ScenarioError; a scenario is valid when it compiles, see :mod:`formationlab.compiled`).

    ``previous`` (the compiled form of a related scenario) lends the compiler the pieces whose
    inputs did not change.

    Examples
    --------
    >>> sc = parse_scenario({"robots": {"count": 3}, "law": {"name": "passivity", "kf": 1.0}})
    >>> sc.law.resolved()["kf"], sc.formation.shape
    (1.0, 'line')
    >>> try:
    ...     parse_scenario({"robots": {"count": 3}, "formaton": {}})
    ... except ScenarioError as err:
    ...     print(err.field, err.hint)
    formaton did you mean 'formation' or 'motion' or 'integration'?
    """
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ScenarioError([ConfigError("scenario", data, "a mapping of sections")], source)
    try:
        scenario = Scenario.model_validate(data)
        scenario.compile(previous)
    except ValidationError as exc:
        errors: list[ConfigError] = []
        for e in exc.errors(include_url=False):
            converted = _convert(e, Scenario)
            errors.extend(converted if isinstance(converted, list) else [converted])
        raise ScenarioError(_dedupe(errors), source) from None
    except ScenarioError as exc:
        raise ScenarioError(exc.errors, source) from None
    except ConfigError as exc:
        raise ScenarioError([exc], source) from None
    return scenario


def _dedupe(errors: list[ConfigError]) -> list[ConfigError]:
    seen: set[str] = set()
    out = []
    for e in errors:
        if str(e) not in seen:
            seen.add(str(e))
            out.append(e)
    return out


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a YAML scenario file (UTF-8, PyYAML's safe loader: no Python objects).

    The file is read by :func:`formationlab.yamlio.load_file`: at most 10 MB, no duplicate keys,
    bounded aliases, not empty (``{}`` means every default).

    Examples
    --------
    >>> import tempfile
    >>> tmp = tempfile.TemporaryDirectory()
    >>> path = Path(tmp.name) / "team.yaml"
    >>> _ = path.write_text("{robots: {count: 3}, law: {name: saturated}}")
    >>> sc = load_scenario(path)
    >>> len(sc.robots), sc.law.name, sc.integration.dt  # the rest: defaults
    (3, 'saturated', 0.001)
    >>> tmp.cleanup()
    """
    from formationlab.yamlio import load_file

    path = Path(path)
    return parse_scenario(load_file(path, field="scenario"), source=str(path))
