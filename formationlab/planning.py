"""Formation planning: the paper's time slots, as switches the engine evaluates every tick.

A plan is a list of switches ``(trigger, target formation, transition time)``. Switch k is armed
once switch k − 1 has fired and its morph is over; the kernel then tests its trigger at every
control tick on the robots' true positions (robot centres), and all robots start morphing at the
same tick. Triggers:

- ``time``: ``t ≥ at``;
- ``near``: every listed robot is within ``distance`` of the named world feature (its outline:
  a door's gap segment, an obstacle's boundary, a wall's solid pieces);
- ``past``: every listed robot is at least ``distance`` beyond the feature along the team's
  direction of travel (from the motion's start to its end): ``(p − q)·n ≥ distance`` where ``n`` is
  that direction and ``q`` the feature's vertex farthest along it.

Offsets morph with the quintic blend σ(u) = 10u³ − 15u⁴ + 6u⁵ over the transition, so ḣ^d and
ḧ^d stay continuous (σ', σ'' vanish at both ends).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from formationlab._schema import NonNegFloat, PosFloat, Strict
from formationlab.errors import ConfigError
from formationlab.layout import (
    N_SW_FLOAT,
    N_SW_INT,
    SF_DURATION,
    SF_NX,
    SF_NY,
    SF_PX,
    SF_PY,
    SF_RADIUS,
    SF_TIME,
    SI_KIND,
    SI_NGEOM,
    SI_TARGET,
    SW_NEAR,
    SW_PAST,
    SW_TIME,
)
from formationlab.world import WorldGeometry

__all__ = ["PlanArrays", "Switch", "Trigger", "compile_plan", "travel_direction"]

_KINDS = {"time": SW_TIME, "near": SW_NEAR, "past": SW_PAST}


class Trigger(Strict):
    """When a switch fires.

    Examples
    --------
    >>> Trigger(kind="time", at=5.0)
    Trigger(kind='time', at=5.0, robots=[1], feature=None, distance=0.0)
    >>> Trigger.model_validate({"kind": "past", "robots": [4, 5], "feature": "door",
    ...                         "distance": 6.0}).robots
    [4, 5]
    """

    kind: Literal["time", "near", "past"] = Field("time", description="what is tested")
    at: NonNegFloat | None = Field(None, description="for time: the time [s]")
    robots: list[int] = Field(default_factory=lambda: [1], description="robot numbers (1-based)")
    feature: str | None = Field(None, description="for near/past: a named world feature")
    distance: NonNegFloat = Field(0.0, description="for near/past: the distance [m]")

    @model_validator(mode="after")
    def _complete(self) -> Trigger:
        if self.kind == "time" and self.at is None:
            raise ValueError("at: got None, expected the time [s] of a time trigger")
        if self.kind != "time" and self.feature is None:
            raise ValueError(
                f"feature: got None, expected a world feature for a {self.kind} trigger"
            )
        if not self.robots:
            raise ValueError("robots: got [], expected at least one robot number")
        return self


class Switch(Strict):
    """Switch to ``formation`` (keys not given keep the scenario's formation) when triggered.

    Examples
    --------
    The plan of a scenario is a list of them (``plan:`` in YAML):

    >>> sw = Switch(trigger=Trigger(kind="time", at=5.0), formation={"shape": "column"})
    >>> sw.formation, sw.transition  # a 3 s morph by default
    ({'shape': 'column'}, 3.0)
    """

    trigger: Trigger = Field(description="when the switch fires")
    formation: dict[str, Any] = Field(
        default_factory=dict, description="target formation keys (others kept)"
    )
    transition: PosFloat = Field(3.0, description="duration of the morph [s]")


@dataclass
class PlanArrays:
    """The kernel's view of a plan (see :mod:`formationlab.engine`).

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "plan": [
    ...     {"trigger": {"kind": "time", "at": 1.0}, "formation": {"shape": "column"}}]})
    >>> c = sc.compile()
    >>> p = c.plan
    >>> p.shapes.shape, p.sw_int.shape, p.sw_robots.tolist()  # 2 formations, 1 switch
    ((2, 3, 2), (1, 3), [[1, 0, 0]])
    """

    shapes: np.ndarray  # (K, N, 2): shape 0 is the initial formation
    sw_int: np.ndarray  # (S, 3)
    sw_float: np.ndarray  # (S, 7)
    sw_geom: np.ndarray  # (S, G, 4)
    sw_robots: np.ndarray  # (S, N)


def travel_direction(start: np.ndarray, end: np.ndarray, heading: float) -> np.ndarray:
    """Unit vector from the motion's start to its end (the start heading if they coincide).

    Examples
    --------
    >>> travel_direction(np.array([0.0, 0.0]), np.array([3.0, 4.0]), heading=0.0).tolist()
    [0.6, 0.8]
    >>> travel_direction(np.zeros(2), np.zeros(2), heading=np.pi / 2).round(9).tolist()
    [0.0, 1.0]
    """
    delta = np.asarray(end, dtype=float) - np.asarray(start, dtype=float)
    norm = float(np.hypot(*delta))
    if norm < 1e-9:
        return np.array([np.cos(heading), np.sin(heading)])
    return delta / norm


def compile_plan(
    switches: list[Switch],
    shapes: list[np.ndarray],
    geometry: WorldGeometry,
    direction: np.ndarray,
    n_robots: int,
) -> PlanArrays:
    """Arrays for the kernel. ``shapes[0]`` is the initial formation, ``shapes[k+1]`` switch k's.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3}, "plan": [
    ...     {"trigger": {"kind": "time", "at": 1.0}, "formation": {"shape": "column"}}]})
    >>> c = sc.compile()
    >>> p = compile_plan(list(sc.plan), [c.shapes[0], c.plan.shapes[1]], c.geometry,
    ...                  c.direction, c.n_robots)
    >>> p.sw_float[0].tolist() == c.plan.sw_float[0].tolist()  # what compiling did
    True
    """
    s_count = len(switches)
    g_max = max(
        [1] + [
            len(geometry.feature(sw.trigger.feature, f"plan[{k + 1}].trigger.feature").segments)
            for k, sw in enumerate(switches) if sw.trigger.kind == "near"
        ]
    )  # fmt: skip
    sw_int = np.zeros((s_count, N_SW_INT), dtype=np.int64)
    sw_float = np.zeros((s_count, N_SW_FLOAT))
    sw_geom = np.zeros((s_count, g_max, 4))
    sw_robots = np.zeros((s_count, n_robots), dtype=np.uint8)
    for k, sw in enumerate(switches):
        trig = sw.trigger
        where = f"plan[{k + 1}].trigger"
        for r in trig.robots:
            if not 1 <= r <= n_robots:
                raise ConfigError(f"{where}.robots", r, f"a robot number from 1 to {n_robots}")
            sw_robots[k, r - 1] = 1
        sw_int[k, SI_KIND] = _KINDS[trig.kind]
        sw_int[k, SI_TARGET] = k + 1
        sw_float[k, SF_TIME] = trig.at or 0.0
        sw_float[k, SF_RADIUS] = trig.distance
        sw_float[k, SF_DURATION] = sw.transition
        if trig.kind == "time":
            continue
        feature = geometry.feature(trig.feature, f"{where}.feature")
        if trig.kind == "near":
            sw_int[k, SI_NGEOM] = len(feature.segments)
            sw_geom[k, : len(feature.segments)] = feature.segments
        else:
            far = feature.vertices[np.argmax(feature.vertices @ direction)]
            sw_float[k, SF_PX], sw_float[k, SF_PY] = far
            sw_float[k, SF_NX], sw_float[k, SF_NY] = direction
    return PlanArrays(np.stack(shapes), sw_int, sw_float, sw_geom, sw_robots)


def lateral_width(offsets: np.ndarray) -> float:
    """Extent of a shape across the direction of travel (formation-frame y) [m]."""
    return float(np.ptp(offsets[:, 1]))
