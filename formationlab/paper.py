"""The paper's scenarios as plain data: door crossing, obstacle avoidance, the 4 × 4 behaviours.

Tu & Chang Chien (``shared/paper.md``, Sections III–V) run a team of five robots in four
formations (line, column, diamond, reverse V = ``wedge``) through four behaviours (forward,
backward, turn left, turn right), and plan two complicated behaviours with formation switches
("time slots"): crossing a door (Fig. 5) and avoiding an 8 m × 8 m obstacle (Fig. 6). Every
builder here returns a scenario **dict** (plain YAML-able data, nothing validated yet) that
:func:`formationlab.parse_scenario` / :func:`formationlab.simulation` accept; the built-in
catalogue (``formationlab/scenarios/*.yaml``) is generated from them by
``scripts/make_catalogue.py`` (see :func:`catalogue_entries`).

Every builder takes the law name (``coupled``, ``passivity`` or ``saturated``) and the law's
gains as keyword arguments (``kg=2.0``, ``kf=0.2``, …), which go into the scenario's ``law``
section unchanged; gains not given keep the law's defaults.

The paper's numbers are the module constants below; the numbers the paper leaves open (door
width, narrow shape, obstacle route, transition times, …) are design choices explained in the
builders' docstrings.

Examples
--------
>>> import formationlab as fl
>>> sc = fl.parse_scenario(door_crossing("saturated", k=2.0))
>>> sc.law.name, sc.law.gains()["k"], sc.formation.shape, [s.trigger.kind for s in sc.plan]
('saturated', 2.0, 'wedge', ['near', 'past'])
"""

from __future__ import annotations

import cmath
import math
from typing import Any

from formationlab.errors import ConfigError, UnknownNameError

__all__ = [
    "BEHAVIOURS",
    "FORMATIONS",
    "LAWS",
    "behaviour",
    "behaviour_name",
    "catalogue_entries",
    "delayed_mode_root",
    "door_crossing",
    "large_team",
    "latency_oscillation",
    "obstacle_avoidance",
    "obstacle_route",
    "ring_delay_bound",
]

# --------------------------------------------------------------------------------------------
# The paper's numbers
# --------------------------------------------------------------------------------------------

#: Team size of every experiment of the paper.
N_ROBOTS = 5
#: Distance between two neighbouring robots of the reverse V (and every other shape) [m].
SPACING_M = 2.0
#: Arm half-angle of the paper's reverse V (``wedge``) [°].
WEDGE_HALF_ANGLE_DEG = 45.0
#: Door crossing: deform when robot 1 is this close to the door [m].
DOOR_APPROACH_M = 6.0
#: Door crossing: restore when robots 4 and 5 are this far past the door [m].
DOOR_DEPART_M = 6.0
#: Obstacle avoidance: side of the square obstacle [m].
OBSTACLE_SIZE_M = 8.0
#: Obstacle avoidance: switch when robot 1 is this close to the obstacle [m].
OBSTACLE_APPROACH_M = 6.0 * math.sqrt(2.0)
#: Obstacle avoidance: switch back when robot 5 is this far past the obstacle [m].
OBSTACLE_DEPART_M = 4.0
#: Length of the forward and backward behaviours ("the movement of this formation can finish
#: 24 m") [m].
BEHAVIOUR_DISTANCE_M = 24.0

#: The four studied formations, the four behaviours and the three laws (Eqs. 3, 4, 5).
FORMATIONS = ("line", "column", "diamond", "wedge")
BEHAVIOURS = ("forward", "backward", "turn_left", "turn_right")
LAWS = ("coupled", "passivity", "saturated")

# --------------------------------------------------------------------------------------------
# Our choices (the paper does not give them)
# --------------------------------------------------------------------------------------------

#: Robot parameters (the scenario defaults, spelt out: the door design depends on the radius).
ROBOT = {"m": 10.0, "J": 1.0, "L": 0.5, "radius": 0.3}
#: Speed limit and tangential acceleration limit of the reference [m/s, m/s²].
CRUISE_SPEED = 0.5
MAX_ACCEL = 0.25
#: Radius and angle of the turn behaviours [m, °].
TURN_RADIUS_M = 10.0
TURN_ANGLE_DEG = 90.0
#: Settling time left after the reference has stopped [s].
SETTLE_S = 10.0

#: Door crossing: the wall is at x = DOOR_X_M across the path (y from −10 to 10 m), the door
#: is centred on the path.
DOOR_X_M = 20.0
DOOR_WIDTH_M = 3.2
#: Half-angle of the narrow wedge that fits the door [°].
NARROW_HALF_ANGLE_DEG = 15.0
DOOR_TRANSITION_S = 8.0
DOOR_PATH_M = 40.0

#: Obstacle avoidance: the square's centre, the lane the team sidesteps to (y = SIDESTEP_M)
#: and the route (frame = team centroid).
OBSTACLE_CENTRE = (30.0, 0.0)
SIDESTEP_M = 6.0
SIDESTEP_ANGLE_DEG = 30.0
SIDESTEP_START_X_M = 8.0
RETURN_START_X_M = 54.0
OBSTACLE_PATH_END_X_M = 80.0
CORNER_LENGTH_M = 3.0
AVOID_TRANSITION_S = 20.0
RESTORE_TRANSITION_S = 12.0

_PRIMITIVE_OF = {"forward": "forward", "backward": "backward"}


def _law(law: str, gains: dict[str, Any]) -> dict[str, Any]:
    if law not in LAWS:
        raise UnknownNameError("law", law, LAWS)
    return {"name": law, **gains}


def _named(base: str, law: str, name: str | None) -> str:
    if name is not None:
        return name
    return base if law == "coupled" else f"{base}-{law}"


def _gains_text(gains: dict[str, Any]) -> str:
    return "" if not gains else " (" + ", ".join(f"{k}={v}" for k, v in gains.items()) + ")"


def _path_duration(motion: dict[str, Any]) -> float:
    """Time the reference of ``motion`` takes, plus :data:`SETTLE_S`, rounded up to 5 s."""
    from formationlab.reference import PathMotion

    path = PathMotion(
        motion["path"],
        start=motion.get("start", (0.0, 0.0, 0.0)),
        cruise_speed=motion["cruise_speed"],
        max_accel=motion["max_accel"],
        field="motion.path",
    )
    return float(5 * math.ceil((path.duration + SETTLE_S) / 5.0))


def _count(n: int) -> str:
    return "Five" if n == 5 else str(n)


def _robots(count: int = N_ROBOTS) -> dict[str, Any]:
    return {"count": count, **ROBOT}


# --------------------------------------------------------------------------------------------
# Door crossing (Fig. 5)
# --------------------------------------------------------------------------------------------


def door_crossing(
    law: str = "coupled",
    *,
    door_width: float = DOOR_WIDTH_M,
    narrow_half_angle_deg: float = NARROW_HALF_ANGLE_DEG,
    transition: float = DOOR_TRANSITION_S,
    position_noise: float = 0.2,
    heading_noise: float = 0.1,
    seed: int = 1,
    duration: float | None = None,
    name: str | None = None,
    shape: str = "wedge",
    **gains: Any,
) -> dict[str, Any]:
    """Five robots in a 2 m wedge cross a door in a wall (paper Fig. 5).

    The team drives 40 m along +x; a wall across the path at x = 20 m has a door centred on
    the path. A ``near`` switch deforms the wedge to a narrow wedge when robot 1 is 6 m from
    the door (its gap segment); a ``past`` switch restores the 2 m / 45° wedge when robots 4
    and 5 (the rear tips) are both 6 m past it.

    Design (the paper gives neither the door width nor the narrow shape):

    - the narrow shape keeps the 2 m spacing and closes the arms to α = 15°: its slots span
      ``4·d·sin α = 2.07 m`` across the path, 2.67 m with the 0.3 m robot discs, so the
      3.2 m door leaves 0.26 m between every disc and the door posts; the closest pair
      (robots 2 and 3, ``2·d·sin α = 1.04 m`` apart) keeps a 0.44 m gap between their discs.
      The full wedge (5.66 m + discs) would hit the posts;
    - the morph takes 8 s (4 m of travel): when it starts the rear tips are 8.8 m from the door,
      when it ends about 6 m, and no robot has to move backwards relative to the ground
      (robots 4 and 5 fall back 1.04 m in the formation frame at a peak of 0.24 m/s, less
      than the 0.5 m/s cruise speed);
    - the start is perturbed (Gaussian hand-point and heading noise) so the convergence of the
      law is visible before the door.

    Parameters
    ----------
    law : {"coupled", "passivity", "saturated"}
    shape : str
        The formation before and after the door: the paper's §IV designs the crossing for the
        reverse V (``wedge``, the default); its Fig. 11's caption names the diamond, which is
        2.8 m wide (3.4 m with the discs) and crosses as the same narrow wedge.
    door_width : float
        Clear width of the door [m].
    narrow_half_angle_deg : float
        Arm half-angle of the narrow wedge [°].
    transition : float
        Duration of each morph [s].
    position_noise, heading_noise : float
        Standard deviations of the initial hand-point [m] and heading [rad] perturbation.
    seed : int
    duration : float, optional
        Simulated time [s]; default: the reference's duration plus 10 s, rounded up to 5 s.
    name : str, optional
        Default ``door-crossing`` (coupled) or ``door-crossing-<law>``.
    **gains
        The law's gains (``kg``, ``kf``, …), put into the ``law`` section.

    Returns
    -------
    dict
        A scenario as plain data.

    Examples
    --------
    >>> sc = door_crossing()
    >>> sc["name"], sc["world"]["walls"][0]["doors"][0]["width"], sc["plan"][0]["trigger"]
    ('door-crossing', 3.2, {'kind': 'near', 'robots': [1], 'feature': 'door', 'distance': 6.0})
    >>> sc["plan"][1]["trigger"]["robots"], sc["plan"][1]["formation"]
    ([4, 5], {'half_angle_deg': 45.0})
    >>> door_crossing("passivity", kf=0.2)["law"]
    {'name': 'passivity', 'kf': 0.2}
    """
    half_wall = 10.0
    motion = {
        "kind": "path",
        "start": [0.0, 0.0, 0.0],
        "cruise_speed": CRUISE_SPEED,
        "max_accel": MAX_ACCEL,
        "path": [{"kind": "forward", "distance": DOOR_PATH_M}],
    }
    return {
        "name": _named("door-crossing" + ("" if shape == "wedge" else f"-{shape}"), law, name),
        "description": (
            f"Five robots in a 2 m {shape} cross a {door_width:g} m door: "
            f"{narrow_half_angle_deg:g}° wedge from robot 1 6 m before it until robots 4, 5 "
            f"are 6 m past (paper Fig. 5), {law} law{_gains_text(gains)}"
        ),
        "robots": _robots(),
        "law": _law(law, gains),
        "formation": {
            "shape": shape,
            "spacing": SPACING_M,
            "half_angle_deg": WEDGE_HALF_ANGLE_DEG,
        },
        "motion": motion,
        "initial": {"position_noise": position_noise, "heading_noise": heading_noise},
        "world": {
            "walls": [
                {
                    "name": "wall",
                    "start": [DOOR_X_M, -half_wall],
                    "end": [DOOR_X_M, half_wall],
                    "doors": [{"name": "door", "at": half_wall, "width": door_width}],
                }
            ]
        },
        "plan": [
            {
                "trigger": {
                    "kind": "near",
                    "robots": [1],
                    "feature": "door",
                    "distance": DOOR_APPROACH_M,
                },
                "formation": _narrow(shape, narrow_half_angle_deg),
                "transition": transition,
            },
            {
                "trigger": {
                    "kind": "past",
                    "robots": [4, 5],
                    "feature": "door",
                    "distance": DOOR_DEPART_M,
                },
                "formation": _narrow(shape, WEDGE_HALF_ANGLE_DEG, back=True),
                "transition": transition,
            },
        ],
        "integration": {"duration": duration or _path_duration(motion)},
        "seed": seed,
    }


# --------------------------------------------------------------------------------------------
# Obstacle avoidance (Fig. 6)
# --------------------------------------------------------------------------------------------


def _narrow(shape: str, half_angle_deg: float, back: bool = False) -> dict[str, Any]:
    """A door switch's formation: the wedge's arms at ``half_angle_deg``; from another shape,
    the narrow wedge (``back``: that shape again)."""
    if shape == "wedge":
        return {"half_angle_deg": half_angle_deg}
    return {"shape": shape} if back else {"shape": "wedge", "half_angle_deg": half_angle_deg}


def _avoid_formation(shape: str, avoid_shape: str) -> dict[str, Any]:
    """The formation the team takes around the obstacle. From the paper's wedge, the shape
    as numbered (the design above). From another shape, the same slots with the robots
    assigned to them so that the morph moves the team least (the straight slot paths of a
    least-total-distance assignment do not cross): numbered as registered, the diamond's
    centre robot (5) would drive through robot 4 to the column's tail."""
    if shape == "wedge":
        return {"shape": avoid_shape}
    import numpy as np
    import scipy.optimize

    from formationlab.formations import SHAPES

    half = math.radians(WEDGE_HALF_ANGLE_DEG)
    start = SHAPES.get(shape).builder(N_ROBOTS, SPACING_M, half)
    goal = SHAPES.get(avoid_shape).builder(N_ROBOTS, SPACING_M, half)
    cost = np.linalg.norm(start[:, None, :] - goal[None, :, :], axis=2)
    _, slot = scipy.optimize.linear_sum_assignment(cost)
    return {"shape": "custom", "offsets": [[float(x), float(y)] for x, y in goal[slot]]}


def obstacle_route(
    sidestep: float = SIDESTEP_M,
    angle_deg: float = SIDESTEP_ANGLE_DEG,
    start_x: float = SIDESTEP_START_X_M,
    return_x: float = RETURN_START_X_M,
    end_x: float = OBSTACLE_PATH_END_X_M,
) -> list[list[float]]:
    """Waypoints of the obstacle-avoidance route (see :func:`obstacle_avoidance`).

    Examples
    --------
    >>> [[round(v, 2) for v in p] for p in obstacle_route()]
    [[8.0, 0.0], [18.39, 6.0], [54.0, 6.0], [64.39, 0.0], [80.0, 0.0]]
    """
    run = sidestep / math.tan(math.radians(angle_deg))
    return [
        [start_x, 0.0],
        [start_x + run, sidestep],
        [return_x, sidestep],
        [return_x + run, 0.0],
        [end_x, 0.0],
    ]


def obstacle_avoidance(
    law: str = "coupled",
    *,
    sidestep: float = SIDESTEP_M,
    avoid_shape: str = "column",
    avoid_transition: float = AVOID_TRANSITION_S,
    restore_transition: float = RESTORE_TRANSITION_S,
    position_noise: float = 0.2,
    heading_noise: float = 0.1,
    seed: int = 1,
    duration: float | None = None,
    name: str | None = None,
    shape: str = "wedge",
    **gains: Any,
) -> dict[str, Any]:
    """Five robots in a 2 m wedge pass an 8 m × 8 m square obstacle as a column (paper Fig. 6).

    The obstacle is centred on the team's initial line of travel (x from 26 to 34 m, y from −4
    to 4 m). A ``near`` switch turns the wedge into a column when robot 1 is 6√2 m from the
    obstacle's outline; a ``past`` switch on robot 5 restores the wedge when robot 5 is 4 m
    past the obstacle (x ≥ 38 m, "past" is measured along the start → end direction, +x).

    Design (the paper gives neither the route nor the intermediate formation):

    - **Route**: a :class:`~formationlab.reference.Waypoints` path with smoothly curved
      corners (two 3 m curvature ramps each): straight to x = 8 m, a 30° sidestep to the lane
      y = 6 m, along the lane past the obstacle, back down at 30° from x = 54 m, and straight
      to (80, 0). The reference point is the team **centroid** (``centre: centroid``), so the
      path is the team's centre line.
    - **Why a column**: it is the narrowest shape. On the lane its discs are 6 − 4 − 0.3 =
      1.7 m from the obstacle, whereas the wedge there would put robots 3 and 5 at y = 4.6 and
      3.2 m — robot 5 inside the obstacle. Passing as a wedge would need a sidestep of more than
      7.1 m; the column needs 4.3 m (6 m keeps a 1.7 m margin).
    - **When**: the sidestep starts before the switch, so robot 1 meets the 6√2 m distance near
      the top of the diagonal. The 20 s morph (10 m of travel) ends as robot 3 reaches the
      obstacle's front face (x = 26 m): robots 3 and 5, the wedge's arm on the obstacle's side,
      are in their column slots before they are beside it. With the centroid as reference the
      column stretches the team both ways (robot 1 moves 2.3 m ahead of the frame, robot 5
      2.9 m back) instead of pushing robot 5 5.2 m back, so robot 5 falls back at most
      0.27 m/s in the frame: no robot has to reverse. The restore (12 s) moves the rear robots
      forward, away from the obstacle, and is over before the route turns back down (x = 54 m).
    - **Corners**: on a straight the rigid column lies on the path; at a corner it rotates
      about its centroid. Its robots stay above the line of the sidestep diagonal, which passes
      5.5 m from the obstacle's corner, so the lane sets the clearance (measured: 1.69 m for
      every law, the closest pair of discs 0.82 m apart).

    Parameters
    ----------
    law : {"coupled", "passivity", "saturated"}
    shape : str
        The formation before and after the obstacle: the reverse V (``wedge``) of §IV by
        default; Fig. 12's caption names the diamond.
    sidestep : float
        Lateral offset of the passing lane [m].
    avoid_shape : str
        The intermediate formation (any shape; ``column`` by default).
    avoid_transition, restore_transition : float
        Durations of the two morphs [s].
    position_noise, heading_noise : float
        Standard deviations of the initial perturbation [m], [rad].
    seed : int
    duration : float, optional
        Simulated time [s]; default: the reference's duration plus 10 s, rounded up to 5 s.
    name : str, optional
        Default ``obstacle-avoidance`` (coupled) or ``obstacle-avoidance-<law>``.
    **gains
        The law's gains, put into the ``law`` section.

    Returns
    -------
    dict
        A scenario as plain data.

    Examples
    --------
    >>> sc = obstacle_avoidance()
    >>> sc["world"]["obstacles"], round(sc["plan"][0]["trigger"]["distance"], 4)
    ([{'name': 'obstacle', 'center': [30.0, 0.0], 'size': [8.0, 8.0]}], 8.4853)
    >>> sc["plan"][1]["trigger"], sc["plan"][0]["formation"]
    ({'kind': 'past', 'robots': [5], 'feature': 'obstacle', 'distance': 4.0}, {'shape': 'column'})
    """
    motion = {
        "kind": "path",
        "start": [0.0, 0.0, 0.0],
        "cruise_speed": CRUISE_SPEED,
        "max_accel": MAX_ACCEL,
        "path": [
            {
                "kind": "waypoints",
                "points": obstacle_route(sidestep),
                "corner_length": CORNER_LENGTH_M,
            }
        ],
    }
    return {
        "name": _named("obstacle-avoidance" + ("" if shape == "wedge" else f"-{shape}"), law, name),
        "description": (
            f"Five robots in a 2 m {shape} pass an 8 m × 8 m obstacle as a {avoid_shape} on a "
            f"{sidestep:g} m sidestep: switch at 6√2 m, restore when robot 5 is 4 m past "
            f"(paper Fig. 6), {law} law{_gains_text(gains)}"
        ),
        "robots": _robots(),
        "law": _law(law, gains),
        "formation": {
            "shape": shape,
            "spacing": SPACING_M,
            "half_angle_deg": WEDGE_HALF_ANGLE_DEG,
            "centre": "centroid",
        },
        "motion": motion,
        "initial": {"position_noise": position_noise, "heading_noise": heading_noise},
        "world": {
            "obstacles": [
                {
                    "name": "obstacle",
                    "center": list(OBSTACLE_CENTRE),
                    "size": [OBSTACLE_SIZE_M, OBSTACLE_SIZE_M],
                }
            ]
        },
        "plan": [
            {
                "trigger": {
                    "kind": "near",
                    "robots": [1],
                    "feature": "obstacle",
                    "distance": OBSTACLE_APPROACH_M,
                },
                "formation": _avoid_formation(shape, avoid_shape),
                "transition": avoid_transition,
            },
            {
                "trigger": {
                    "kind": "past",
                    "robots": [N_ROBOTS],
                    "feature": "obstacle",
                    "distance": OBSTACLE_DEPART_M,
                },
                "formation": {"shape": shape},
                "transition": restore_transition,
            },
        ],
        "integration": {"duration": duration or _path_duration(motion)},
        "seed": seed,
    }


# --------------------------------------------------------------------------------------------
# The 4 × 4 behaviours (Section V)
# --------------------------------------------------------------------------------------------


def behaviour_name(shape: str, behaviour: str) -> str:
    """Catalogue name of a behaviour, e.g. ``column-turn-right``.

    Examples
    --------
    >>> behaviour_name("column", "turn_right")
    'column-turn-right'
    """
    return f"{shape}-{behaviour.replace('_', '-')}"


def behaviour(
    shape: str,
    behaviour: str,
    law: str = "coupled",
    *,
    distance: float = BEHAVIOUR_DISTANCE_M,
    radius: float = TURN_RADIUS_M,
    angle_deg: float = TURN_ANGLE_DEG,
    offset: tuple[float, float] = (-1.0, 0.0),
    position_noise: float = 0.3,
    heading_noise: float = 0.2,
    seed: int = 1,
    duration: float = 60.0,
    name: str | None = None,
    **gains: Any,
) -> dict[str, Any]:
    """One of the paper's behaviours of a five-robot formation, from a perturbed start.

    ``forward`` / ``backward`` move the formation 24 m along / against its heading (backward
    without turning: the robots' headings are uncontrolled zero dynamics, so they turn round);
    ``turn_left`` / ``turn_right`` drive a 90° arc of radius 10 m. Every robot's hand point
    starts 1 m behind its slot plus Gaussian noise (0.3 m), headings with 0.2 rad noise, so the
    convergence of the law is visible. 60 s cover every behaviour plus settling, so the 16
    scenarios of one law share a time grid and run as one batch.
    ``behaviour("line", "forward")`` is the catalogue's ``line-forward``.

    Parameters
    ----------
    shape : {"line", "column", "diamond", "wedge"}
        Any registered shape works; these are the paper's four.
    behaviour : {"forward", "backward", "turn_left", "turn_right"}
    law : {"coupled", "passivity", "saturated"}
    distance : float
        Length of forward / backward [m].
    radius, angle_deg : float
        The turn's arc [m], [°].
    offset : (float, float)
        Displacement of every hand point from its slot at t = 0 [m].
    position_noise, heading_noise : float
        Standard deviations of the initial perturbation [m], [rad].
    seed : int
    duration : float
        Simulated time [s].
    name : str, optional
        Default :func:`behaviour_name`, with ``-<law>`` appended for a law other than coupled.
    **gains
        The law's gains, put into the ``law`` section.

    Returns
    -------
    dict
        A scenario as plain data.

    Raises
    ------
    UnknownNameError
        For a behaviour other than the four (with "did you mean").

    Examples
    --------
    >>> sc = behaviour("column", "turn_right")
    >>> sc["name"], sc["motion"]["path"]
    ('column-turn-right', [{'kind': 'turn_right', 'radius': 10.0, 'angle_deg': 90.0}])
    >>> behaviour("wedge", "backwards")
    Traceback (most recent call last):
    ...
    formationlab.errors.UnknownNameError: behaviour: got 'backwards', expected one of backward, \
forward, turn_left, turn_right (did you mean 'backward' or 'forward'?)
    """
    if behaviour not in BEHAVIOURS:
        raise UnknownNameError("behaviour", behaviour, BEHAVIOURS)
    if behaviour in _PRIMITIVE_OF:
        primitive: dict[str, Any] = {"kind": behaviour, "distance": float(distance)}
        what = f"move {behaviour} {distance:g} m"
    else:
        primitive = {"kind": behaviour, "radius": float(radius), "angle_deg": float(angle_deg)}
        what = f"turn {behaviour.split('_')[1]} on a {angle_deg:g}° arc of radius {radius:g} m"
    return {
        "name": _named(behaviour_name(shape, behaviour), law, name),
        "description": (
            f"Five robots in a {shape}, {law} law{_gains_text(gains)}, {what} from a perturbed "
            "start (paper Sec. V)"
        ),
        "robots": _robots(),
        "law": _law(law, gains),
        "formation": {"shape": shape, "spacing": SPACING_M},
        "motion": {
            "kind": "path",
            "cruise_speed": CRUISE_SPEED,
            "max_accel": MAX_ACCEL,
            "path": [primitive],
        },
        "initial": {
            "offset": [float(offset[0]), float(offset[1])],
            "position_noise": position_noise,
            "heading_noise": heading_noise,
        },
        "integration": {"duration": duration},
        "seed": seed,
    }


# --------------------------------------------------------------------------------------------
# Two show-off scenarios
# --------------------------------------------------------------------------------------------


def large_team(
    law: str = "coupled",
    *,
    n_robots: int = 200,
    shape: str = "line",
    distance: float = 10.0,
    duration: float = 30.0,
    log_every: int = 10,
    seed: int = 1,
    name: str | None = None,
    **gains: Any,
) -> dict[str, Any]:
    """A large team (200 robots in a 398 m line by default) moving forward, short.

    The paper warns that "increasing robot number in a team will make swinging serious"; with
    feed-forward and exact linearization the error dynamics do not depend on N (every ring mode
    has ``k_p ≥ k_g``), so the team converges as fast as five robots do. Logged every 10th
    control tick to keep the files and the separation metric small.

    Examples
    --------
    >>> sc = large_team()
    >>> sc["robots"]["count"], sc["formation"]["shape"], sc["integration"]["log_every"]
    (200, 'line', 10)
    """
    extent = f" {(n_robots - 1) * SPACING_M:g} m wide" if shape == "line" else ""
    return {
        "name": _named("large-team", law, name),
        "description": (
            f"{n_robots} robots in a{extent} {shape}, {law} law{_gains_text(gains)}, forward "
            f"{distance:g} m from a perturbed start; logged every {log_every}th tick"
        ),
        "robots": _robots(n_robots),
        "law": _law(law, gains),
        "formation": {"shape": shape, "spacing": SPACING_M},
        "motion": {
            "kind": "path",
            "cruise_speed": CRUISE_SPEED,
            "max_accel": MAX_ACCEL,
            "path": [{"kind": "forward", "distance": float(distance)}],
        },
        "initial": {"position_noise": 0.2, "heading_noise": 0.1},
        "integration": {"duration": duration, "log_every": log_every},
        "seed": seed,
    }


def ring_delay_bound(
    n: int, kg: float = 1.0, dg: float = 2.0, kf: float = 0.5, df: float = 0.5
) -> tuple[float, float, int]:
    """Largest delay of the whole feedback that keeps the coupled law stable on a ring.

    With feed-forward, the error of ring mode k (λ_k = 2 − 2cos(2πk/n), k_p = k_g + k_f λ_k,
    k_d = d_g + d_f λ_k) obeys ``ë(t) = −k_p e(t − τ) − k_d ė(t − τ)``, stable iff
    ``τ < arctan(k_d ω/k_p)/ω`` with ``ω² = (k_d² + sqrt(k_d⁴ + 4k_p²))/2`` (docs/analysis.md).
    Scalar gains, a ring of n ≥ 3 distinct neighbours.

    Returns
    -------
    (tau, omega, k)
        The bound [s], the frequency [rad/s] at which mode k — the one that sets it —
        oscillates at the bound.

    Examples
    --------
    >>> tau, omega, k = ring_delay_bound(5)
    >>> round(tau, 4), round(omega, 3), k
    (0.3567, 3.877, 2)
    """
    best = (math.inf, math.nan, -1)
    for k in range(n // 2 + 1):
        lam = 2.0 - 2.0 * math.cos(2.0 * math.pi * k / n)
        kp, kd = kg + kf * lam, dg + df * lam
        omega = math.sqrt((kd * kd + math.sqrt(kd**4 + 4.0 * kp * kp)) / 2.0)
        tau = math.atan(kd * omega / kp) / omega
        if tau < best[0]:
            best = (tau, omega, k)
    return best


def delayed_mode_root(kp: float, kd: float, tau: float, omega: float | None = None) -> complex:
    """The oscillating root of ``s² + (k_d s + k_p) e^{−sτ} = 0`` nearest ``i·omega`` (Newton).

    Its real part is the decay rate [1/s] (> 0: growth), its imaginary part the frequency
    [rad/s] of a ring mode under a whole-feedback delay τ. ``omega`` defaults to the frequency
    at the delay bound.

    Examples
    --------
    >>> s = delayed_mode_root(2.809, 3.809, 0.35)
    >>> round(s.real, 3), round(s.imag, 2)
    (-0.042, 3.93)
    """
    if omega is None:
        omega = math.sqrt((kd * kd + math.sqrt(kd**4 + 4.0 * kp * kp)) / 2.0)
    s = complex(0.0, omega)
    for _ in range(100):
        e = cmath.exp(-s * tau)
        f = s * s + (kd * s + kp) * e
        step = f / (2.0 * s + kd * e - tau * (kd * s + kp) * e)
        s -= step
        if abs(step) < 1e-13:
            break
    return s


def latency_oscillation(
    law: str = "coupled",
    *,
    fraction: float = 0.98,
    n_robots: int = N_ROBOTS,
    duration: float = 60.0,
    seed: int = 1,
    name: str | None = None,
    **gains: Any,
) -> dict[str, Any]:
    """A line holding station with latency just below the coupled law's delay bound: it rings.

    Own and neighbour data are both delayed by τ, so the whole feedback is delayed (the
    feed-forward is not) and each ring mode obeys ``ë = −k_p e(t−τ) − k_d ė(t−τ)``. For the
    default gains and five robots the bound (:func:`ring_delay_bound`) is 0.357 s, set by the
    highest ring mode (λ = 3.62: neighbours moving against each other), which oscillates at
    3.88 rad/s (period 1.62 s) at the bound. τ is chosen so that τ plus half a control period
    (the zero-order hold's delay) is ``fraction`` (98 %) of the bound, rounded to the physics
    step: τ = 0.345 s. The perturbed start excites every mode; the low ones die out within
    about 10 s, the highest one keeps ringing with the root of :func:`delayed_mode_root` at
    τ + T/2 = 0.35 s: −0.042 ± 3.93i /s, i.e. a 1.60 s period whose amplitude shrinks by a
    factor 0.65 every 10 s (2 cm at 10 s, 4 mm at 50 s). A lightly damped, not a diverging,
    team; above the bound the oscillation grows.

    The formation holds station (``static`` motion) on purpose. The bound assumes ḧ = ν
    exactly, but the engine linearizes each robot with its own *delayed* measurement
    (θ, v, ω): at rest that changes nothing, while cruising it does — measured, a team
    cruising at 0.5 m/s diverges already at 80 % of the bound, while the team at rest follows
    the linear analysis (period and decay as predicted, see ``tests/test_catalogue.py``).

    Parameters
    ----------
    law : {"coupled"}
        The bound is computed for the coupled law (scalar gains).
    fraction : float
        Effective delay as a fraction of the bound, in (0, 1) for a ringing but stable team.
    n_robots : int
    duration : float
    seed : int
    name : str, optional
    **gains
        Coupled gains ``kg, dg, kf, df`` (scalars).

    Examples
    --------
    >>> sc = latency_oscillation()
    >>> sc["comms"]
    {'latency_own': 0.345, 'latency_neighbour': 0.345}
    """
    if law != "coupled":
        raise ConfigError("law", law, "'coupled' (the delay bound is the coupled law's)")
    defaults = {"kg": 1.0, "dg": 2.0, "kf": 0.5, "df": 0.5}
    unknown = sorted(set(gains) - set(defaults))
    if unknown:
        raise UnknownNameError("gains", unknown[0], defaults)
    values = {**defaults, **gains}
    for key, value in values.items():
        if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
            raise ConfigError(f"law.{key}", value, "a scalar gain ≥ 0 (the bound is for scalars)")
    tau_bound, omega, k = ring_delay_bound(n_robots, **values)
    lam = 2.0 - 2.0 * math.cos(2.0 * math.pi * k / n_robots)
    kp, kd = values["kg"] + values["kf"] * lam, values["dg"] + values["df"] * lam
    dt, control_period = 0.001, 0.01
    tau = round((fraction * tau_bound - control_period / 2.0) / dt) * dt
    tau = round(tau, 6)
    if tau <= 0:
        raise ConfigError("fraction", fraction, "a fraction of the delay bound giving τ > 0")
    root = delayed_mode_root(kp, kd, tau + control_period / 2.0, omega)
    return {
        "name": _named("latency-oscillation", law, name),
        "description": (
            f"{_count(n_robots)} robots hold a line with {tau:g} s own + neighbour latency, "
            f"{fraction:.0%} of the coupled law's delay bound {tau_bound:.3f} s: the highest "
            f"ring mode rings with a {2 * math.pi / root.imag:.2f} s period, amplitude "
            f"×{math.exp(10.0 * root.real):.2f} per 10 s"
        ),
        "robots": _robots(n_robots),
        "law": _law(law, gains),
        "formation": {"shape": "line", "spacing": SPACING_M},
        "motion": {"kind": "static"},
        "initial": {"position_noise": 0.3, "heading_noise": 0.1},
        "comms": {"latency_own": tau, "latency_neighbour": tau},
        "integration": {"dt": dt, "control_period": control_period, "duration": duration},
        "seed": seed,
    }


# --------------------------------------------------------------------------------------------
# The catalogue
# --------------------------------------------------------------------------------------------


def catalogue_entries() -> dict[str, dict[str, Any]]:
    """Every built-in scenario generated from these builders, by catalogue name.

    ``scripts/make_catalogue.py`` writes each as ``formationlab/scenarios/<name>.yaml`` and
    ``tests/test_catalogue.py`` checks the shipped files still equal them. ``line-forward`` is
    hand-written (it equals ``behaviour("line", "forward")``) and not listed here.

    Examples
    --------
    >>> names = list(catalogue_entries())
    >>> len(names), names[:3], "line-forward" in names
    (23, ['door-crossing', 'door-crossing-passivity', 'door-crossing-saturated'], False)
    """
    out: dict[str, dict[str, Any]] = {}
    for builder in (door_crossing, obstacle_avoidance):
        for law in LAWS:
            sc = builder(law)
            out[sc["name"]] = sc
    for shape in FORMATIONS:
        for move in BEHAVIOURS:
            if (shape, move) == ("line", "forward"):
                continue
            sc = behaviour(shape, move)
            out[sc["name"]] = sc
    for sc in (large_team(), latency_oscillation()):
        out[sc["name"]] = sc
    return out
