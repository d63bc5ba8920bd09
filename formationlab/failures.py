"""Robot failures and joins: how a team of the paper's robots notices them and closes ranks.

A scenario's ``events`` may make a robot fail (``{at: 20, robot: 3, fails: stop}``: it stops
dead, stays as an obstacle and sends nothing more; ``fails: vanish``: it leaves the world) or
join (``{at: 35, robot: 6, joins: [12, -3]}``: a robot listed in ``robots`` but absent until
then appears at rest at that point). Nothing tells the other robots. Each robot decides from
what reaches it, by a membership protocol of the SWIM family (docs/failures.md):

- every control tick each working robot broadcasts one message. Besides its formation error
  (what the laws use) it carries the robot's *membership vector*: one counter per robot of the
  roster, even while that robot is believed in the team, odd while it is believed out;
- a robot takes messages from its neighbours only — the neighbours of the topology (ring,
  chain, complete or explicit) laid over the robots *it* believes in the team — and merges
  their vectors into its own (element-wise maximum). A message is delivered unless it is lost
  (``comms.loss``, the same draws as the engine's) and arrives ``comms.latency_neighbour``
  late; it carries the vector its sender held when the message's data were measured, so news
  travels one hop per control tick at best;
- a robot that has heard nothing from a neighbour for ``recovery.timeout`` seconds declares it
  failed (its counter goes odd). That is the only detection there is: a robot with no link to
  the failed one learns of it through its neighbours' messages;
- a message from a robot believed out, sent to a robot that would be its neighbour with it
  back in, is a request to (re)join: its counter goes even. A robot that reads its own counter
  odd (a false alarm: its messages were lost for the whole timeout) raises it to even again;
- a robot's *view* is the set of robots it believes in. From its view alone it computes its
  neighbours (the ring closes over the gap) and the team's shape for that many robots, with a
  slot assignment that moves the team least (scipy's ``linear_sum_assignment``), and morphs
  from its old slot to its new one over ``recovery.transition`` seconds. Robots with the same
  view compute the same formation, whoever they are.

What the protocol does depends on who fails when, the topology, the losses and the latency,
not on where the robots are, so :func:`membership` runs it before the physics (compiled, one
pass over the ticks) and the engine is given each robot's view changes; the engine checks
nothing of it (``tests/test_failures.py`` replays the protocol's rules on the engine's log).
A robot steers round a stopped robot it knows of (its position rides on the failure notice)
with a bounded acceleration that grows as the gap between their discs falls below
``recovery.avoid_distance``, pushing away and along its desired velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numba as nb
import numpy as np

from formationlab.errors import ConfigError
from formationlab.layout import MODE_STOP, MODE_VANISH, N_ROSTER, RO_APPEAR, RO_FAIL, RO_MODE
from formationlab.rng import LOSS, uniform

if TYPE_CHECKING:
    from formationlab.scenario import Scenario

__all__ = [
    "MAX_ROBOTS",
    "FailurePlan",
    "RobotEvent",
    "failure_plan",
    "join_states",
    "membership",
    "robot_events",
    "view_neighbours",
]

#: Largest roster the membership protocol handles (a view is a 64-bit set of robots).
MAX_ROBOTS = 62

NEVER = np.iinfo(np.int64).max // 4

_TOPOLOGY_KIND = {"ring": 0, "chain": 1, "complete": 2}
_EXPLICIT = 3


@dataclass(frozen=True)
class RobotEvent:
    """One failure or join: its event number (1-based, as in ``events``), the robot
    (0-based), the control tick it acts at and what happens.

    Examples
    --------
    >>> RobotEvent(event=1, robot=2, tick=2000, kind="fails", mode="stop")
    RobotEvent(event=1, robot=2, tick=2000, kind='fails', mode='stop', at=None)
    """

    event: int
    robot: int
    tick: int
    kind: str  # "fails" | "joins"
    mode: str | None = None  # "stop" | "vanish" for a failure
    at: tuple[float, float] | None = None  # where a joining robot appears


def event_tick(at: float, control_period: float) -> int:
    """The first control tick whose time is ≥ ``at`` (a time that is a tick's, to rounding,
    is that tick).

    Examples
    --------
    >>> event_tick(20.0, 0.01), event_tick(20.004, 0.01), event_tick(0.0, 0.01)
    (2000, 2001, 0)
    """
    ticks = at / control_period
    return max(0, math.ceil(ticks - 1e-9 * max(1.0, ticks)))


def robot_events(sc: Scenario) -> list[RobotEvent]:
    """The scenario's failures and joins, checked, in time order.

    Raises :class:`~formationlab.errors.ConfigError` naming the event for a robot number out of
    range, a robot that fails or joins twice, fails before it joins, a team that would fall
    below two robots, or a roster larger than :data:`MAX_ROBOTS`.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 4}, "integration": {"duration": 5.0},
    ...                      "events": [{"at": 2.0, "robot": 3, "fails": "stop"}]})
    >>> robot_events(sc)
    [RobotEvent(event=1, robot=2, tick=200, kind='fails', mode='stop', at=None)]
    """
    n = sc.n_robots
    period = sc.integration.control_period
    out: list[RobotEvent] = []
    seen: dict[tuple[int, str], int] = {}
    for k, ev in enumerate(sc.events):
        if ev.kind == "set":
            continue
        where = f"events[{k + 1}].robot"
        if not 1 <= ev.robot <= n:
            raise ConfigError(where, ev.robot, f"a robot number from 1 to {n} (robots lists "
                              "every robot that ever takes part, joining ones too)")  # fmt: skip
        if (ev.robot, ev.kind) in seen:
            raise ConfigError(where, ev.robot, f"a robot that {ev.kind[:-1]}s once",
                              f"events[{seen[ev.robot, ev.kind]}] already says so")  # fmt: skip
        seen[ev.robot, ev.kind] = k + 1
        out.append(RobotEvent(
            event=k + 1, robot=ev.robot - 1, tick=event_tick(ev.at, period), kind=ev.kind,
            mode=ev.fails, at=None if ev.joins is None else (float(ev.joins[0]),
                                                              float(ev.joins[1])),
        ))  # fmt: skip
    if not out:
        return out
    if n > MAX_ROBOTS:
        raise ConfigError("robots", n, f"at most {MAX_ROBOTS} robots in a run with failures "
                          "or joins (a robot's view of the team is a 64-bit set)")  # fmt: skip
    joins = {e.robot: e for e in out if e.kind == "joins"}
    for e in out:
        if e.kind == "fails" and e.robot in joins and joins[e.robot].tick >= e.tick:
            raise ConfigError(f"events[{e.event}].at", sc.events[e.event - 1].at,
                              f"a time after robot {e.robot + 1} joins (events"
                              f"[{joins[e.robot].event}])")  # fmt: skip
    present = n - len(joins)
    if present < 2:
        raise ConfigError("robots", n, "at least 2 robots present at the start (the others "
                          "join later)")  # fmt: skip
    for e in sorted(out, key=lambda e: (e.tick, e.event)):
        present += 1 if e.kind == "joins" else -1
        if present < 1:
            raise ConfigError(f"events[{e.event}]", f"robot {e.robot + 1} fails",
                              "a team with a robot left")  # fmt: skip
    return sorted(out, key=lambda e: (e.tick, e.event))


def join_states(sc: Scenario, frame: np.ndarray, model: Any) -> np.ndarray:
    """``(N, S)``: each joining robot's state from the start until it joins — at rest where
    it appears, heading the way the formation frame heads when it does; NaN rows for the
    others.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 4}, "integration": {"duration": 3.0},
    ...                      "events": [{"at": 1.0, "robot": 4, "joins": [3.0, -2.0]}]})
    >>> c = sc.compile()
    >>> join_states(sc, c.frame, c.model)[3].tolist()
    [3.0, -2.0, 0.0, 0.0, 0.0]
    """
    out = np.full((sc.n_robots, model.state_size), np.nan)
    p = round(sc.integration.control_period / sc.integration.dt)
    for e in robot_events(sc):
        if e.kind != "joins":
            continue
        row = frame[min(e.tick * p, frame.shape[0] - 1)]
        state = np.zeros(model.state_size)
        state[0], state[1] = e.at
        if "theta" in model.state_columns:
            state[model.state_columns.index("theta")] = float(row[6])
        out[e.robot] = state
    return out


# --------------------------------------------------------------------------- the protocol


@nb.njit(cache=True, error_model="numpy")
def view_neighbours(kind, i, members, base_ptr, base_idx, out):
    """Robot i's neighbours in the topology laid over ``members`` (bool per robot) → ``out``;
    returns how many. ``kind``: 0 ring, 1 chain, 2 complete, 3 explicit (the lists
    ``base_idx[base_ptr[i]:base_ptr[i + 1]]``, in their order; an explicit topology is not
    healed, only thinned).

    With every robot a member this is :func:`formationlab.comms.build_topology`'s list, in
    its order (a ring of two lists its one neighbour twice).

    Examples
    --------
    >>> out = np.empty(5, dtype=np.int64)
    >>> members = np.array([True, True, False, True, True])
    >>> none = np.zeros(6, dtype=np.int64)
    >>> c = view_neighbours(0, 1, members, none, none, out)
    >>> out[:c].tolist()  # robot 2's ring closes over robot 3: robots 1 and 4
    [0, 3]
    """
    n = members.shape[0]
    count = 0
    if kind == 0 or kind == 1:
        size = 0
        for j in range(n):
            if members[j]:
                size += 1
        if size < 2:
            return 0
        prev = -1
        for step in range(1, n):
            j = (i - step) % n
            if members[j]:
                if kind == 0 or j < i:
                    prev = j
                break
        nxt = -1
        for step in range(1, n):
            j = (i + step) % n
            if members[j]:
                if kind == 0 or j > i:
                    nxt = j
                break
        if prev >= 0:
            out[count] = prev
            count += 1
        if nxt >= 0:
            out[count] = nxt
            count += 1
        return count
    if kind == 2:
        for j in range(n):
            if j != i and members[j]:
                out[count] = j
                count += 1
        return count
    for q in range(base_ptr[i], base_ptr[i + 1]):
        j = base_idx[q]
        if members[j]:
            out[count] = j
            count += 1
    return count


@nb.njit(cache=True, error_model="numpy")
def _members_of(counters, i, members):
    for r in range(counters.shape[1]):
        members[r] = counters[i, r] % 2 == 0
    members[i] = True
    mask = 0
    for r in range(counters.shape[1]):
        if members[r]:
            mask |= 1 << r
    return mask


@nb.njit(cache=True, error_model="numpy")
def membership(
    kind, base_ptr, base_idx, roster, initial, sup_ptr, sup_idx, sup_draw, n_ticks,
    steps_per_tick, lat_nbr, loss, seed, timeout_ticks,
):  # fmt: skip
    """Run the membership protocol (module docstring) over ticks ``0 … n_ticks``.

    ``roster (N, 3)``: appear step, fail step, mode; ``initial (N,)`` the counters at the
    start (0: in the team, 1: not yet joined); ``base_ptr``, ``base_idx``: the topology's CSR;
    ``sup_ptr``, ``sup_idx``: the complete graph's CSR, every edge of which draws its losses
    under the number ``sup_draw`` gives it (an edge of the topology under its own number
    there, so that the draws are the plain run's).

    Returns ``(ticks, robots, masks, declared)``: one row per change of a robot's view — the
    tick it acts from, the robot and its view as a bit set (bit r: robot r + 1 is in), the
    first row of every robot at tick 0 — and ``declared (N, N)``: the first tick robot i
    declared robot j failed (−1: never).

    Examples
    --------
    A ring of four; robot 1 stops at tick 10; no loss, no latency, a timeout of 5 ticks:

    >>> n = 4
    >>> roster = np.zeros((n, 3), dtype=np.int64); roster[:, 1] = NEVER
    >>> roster[0, 1] = 10 * 10  # the physics step it fails at (10 steps a tick)
    >>> ptr = np.arange(n + 1) * (n - 1)
    >>> idx = np.array([j for i in range(n) for j in range(n) if j != i])
    >>> none = np.zeros(n + 1, dtype=np.int64)  # a ring needs no lists
    >>> ticks, robots, masks, declared = membership(
    ...     0, none, none, roster, np.zeros(n, np.int64), ptr, idx, np.arange(len(idx)), 40, 10,
    ...     0, 0.0, np.uint64(1), 5)
    >>> [(int(k), int(i) + 1, bin(int(m))) for k, i, m in zip(ticks, robots, masks) if k]
    [(14, 2, '0b1110'), (14, 4, '0b1110'), (15, 3, '0b1110')]
    >>> declared[:, 0].tolist()  # robots 2 and 4 (its neighbours) declared it; 3 was told
    [-1, 14, -1, 14]
    """
    n = roster.shape[0]
    depth = lat_nbr // steps_per_tick + 3
    hist = np.zeros((depth, n, n), dtype=np.int64)
    counters = np.zeros((n, n), dtype=np.int64)
    for i in range(n):
        for r in range(n):
            counters[i, r] = initial[r]
    heard = np.zeros((n, n), dtype=np.int64)  # last tick robot i heard robot j
    declared = np.full((n, n), -1, dtype=np.int64)
    members = np.zeros(n, dtype=np.bool_)
    trial = np.zeros(n, dtype=np.bool_)
    nbrs = np.empty(n, dtype=np.int64)
    other = np.empty(n, dtype=np.int64)
    is_nbr = np.zeros(n, dtype=np.bool_)
    was_nbr = np.zeros((n, n), dtype=np.bool_)
    view = np.full(n, -1, dtype=np.int64)
    out_tick = []
    out_robot = []
    out_mask = []
    for i in range(n):  # who each robot listens to at the start
        _members_of(counters, i, members)
        c = view_neighbours(kind, i, members, base_ptr, base_idx, nbrs)
        for q in range(c):
            was_nbr[i, nbrs[q]] = True
    for k in range(n_ticks + 1):
        step = k * steps_per_tick
        hist[k % depth] = counters
        new = counters.copy()
        for i in range(n):
            if not (roster[i, RO_APPEAR] <= step < roster[i, RO_FAIL]):
                continue
            if step == roster[i, RO_APPEAR] and step > 0:
                for j in range(n):
                    heard[i, j] = k
            _members_of(counters, i, members)
            c = view_neighbours(kind, i, members, base_ptr, base_idx, nbrs)
            is_nbr[:] = False
            for q in range(c):
                is_nbr[nbrs[q]] = True
            for j in range(n):
                if is_nbr[j] and not was_nbr[i, j]:
                    heard[i, j] = k  # a new neighbour: its silence counts from now
                was_nbr[i, j] = is_nbr[j]
            at = max(step - lat_nbr, 0)
            sent = at // steps_per_tick
            for e in range(sup_ptr[i], sup_ptr[i + 1]):
                j = sup_idx[e]
                if not (roster[j, RO_APPEAR] <= at < roster[j, RO_FAIL]):
                    continue
                if k > 0 and loss > 0.0 and uniform(seed, LOSS, k, sup_draw[e]) < loss:
                    continue
                theirs = hist[sent % depth, j]
                accept = is_nbr[j]
                if not accept and counters[i, j] % 2 == 1:
                    # a join request: would i be j's neighbour with j back in?
                    for r in range(n):
                        trial[r] = members[r]
                    trial[j] = True
                    c2 = view_neighbours(kind, j, trial, base_ptr, base_idx, other)
                    for q in range(c2):
                        if other[q] == i:
                            accept = True
                    if accept:
                        new[i, j] = max(new[i, j], counters[i, j] + 1, theirs[j] + theirs[j] % 2)
                if not accept:
                    continue
                heard[i, j] = k
                for r in range(n):
                    if theirs[r] > new[i, r]:
                        new[i, r] = theirs[r]
            if new[i, i] % 2 == 1:
                new[i, i] += 1  # refute: i is here
            for q in range(c):
                j = nbrs[q]
                if k - heard[i, j] >= timeout_ticks and new[i, j] == counters[i, j]:
                    new[i, j] = counters[i, j] + 1
                    heard[i, j] = k
                    if declared[i, j] < 0:
                        declared[i, j] = k
        counters = new
        for i in range(n):
            if k > 0 and not (roster[i, RO_APPEAR] <= step < roster[i, RO_FAIL]):
                continue
            mask = _members_of(counters, i, members)
            if mask != view[i]:
                view[i] = mask
                out_tick.append(k)
                out_robot.append(i)
                out_mask.append(mask)
    return (
        np.array(out_tick, dtype=np.int64),
        np.array(out_robot, dtype=np.int64),
        np.array(out_mask, dtype=np.int64),
        declared,
    )


# --------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class FailurePlan:
    """What the engine needs to run a team through failures and joins, and what the report
    reads. ``V`` views (sets of robots believed in), ``K`` formation stages (the initial
    formation and each planned switch's), ``M`` the most view changes of a robot.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 5}, "integration": {"duration": 4.0},
    ...                      "events": [{"at": 1.0, "robot": 3, "fails": "stop"}]})
    >>> fp = sc.compile().failures
    >>> [sorted(fp.members(v)) for v in range(len(fp.views))]  # everyone, then robot 3 gone
    [[1, 2, 3, 4, 5], [1, 2, 4, 5]]
    >>> fp.learned(2)  # tick each robot learned robot 3 failed: its neighbours first
    [150, 149, None, 149, 150]
    """

    events: tuple[RobotEvent, ...]
    roster: np.ndarray  # (N, 3) appear step, fail step, mode
    views: np.ndarray  # (V,) bit sets
    view_tick: np.ndarray  # (N, M)
    view_id: np.ndarray  # (N, M)
    shapes: np.ndarray  # (V * K, N, 2): view v's stage s at row v * K + s
    view_ptr: np.ndarray  # (V, N + 1)
    view_idx: np.ndarray  # (V, E_max)
    view_edge: np.ndarray  # (V, E_max): the complete graph's edge of each
    sup_ptr: np.ndarray  # (N + 1,) the complete graph
    sup_idx: np.ndarray
    sup_draw: np.ndarray  # (E,) the number each complete-graph edge draws its losses under
    declared: np.ndarray  # (N, N) first tick i declared j failed, -1 never
    changes: tuple[tuple[int, int, int], ...] = field(default=())  # (tick, robot, view)

    def members(self, v: int) -> set[int]:
        """Robot numbers (1-based) of view ``v``."""
        mask = int(self.views[v])
        return {r + 1 for r in range(self.roster.shape[0]) if mask >> r & 1}

    def learned(self, robot: int) -> list[int | None]:
        """For each robot, the first tick its view left ``robot`` (0-based) out; None if it
        never did (or is that robot)."""
        return self._first_view(robot, holds=False)

    def learned_join(self, robot: int) -> list[int | None]:
        """For each robot, the first tick its view took ``robot`` (0-based) in."""
        return self._first_view(robot, holds=True)

    def _first_view(self, robot: int, holds: bool) -> list[int | None]:
        out: list[int | None] = [None] * self.roster.shape[0]
        for tick, i, v in self.changes:
            if (
                tick
                and i != robot
                and out[i] is None
                and bool(int(self.views[v]) >> robot & 1) == holds
            ):
                out[i] = tick
        return out


def _assign(old: np.ndarray, new: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Permutation p moving ``old[a]`` to ``new[p[a]]`` least (sum of squared distances),
    after the new shape's centroid is put on ``centre``."""
    from scipy.optimize import linear_sum_assignment

    shifted = new - new.mean(axis=0) + centre
    cost = ((old[:, None, :] - shifted[None, :, :]) ** 2).sum(axis=2)
    rows, cols = linear_sum_assignment(cost)
    perm = np.empty(len(old), dtype=np.int64)
    perm[rows] = cols
    return perm


def _stage_shapes(sc: Scenario, n_members: int, event: int | None) -> list[np.ndarray]:
    from formationlab.formations import shape_offsets

    out = []
    for k, f in enumerate(sc.formations()):
        try:
            out.append(shape_offsets(f.shape, n_members, f.spacing,
                                     half_angle_deg=f.half_angle_deg, offsets=f.offsets,
                                     centre=f.centre))  # fmt: skip
        except ConfigError as exc:
            where = "formation" if k == 0 else f"plan[{k}].formation"
            raise ConfigError(
                f"events[{event}]" if event else where,
                f"{n_members} robots",
                f"a team the shape {f.shape!r} of {where} can be formed by",
                exc.expected,
            ) from None
    return out


def failure_plan(sc: Scenario, timing: Any, topology: Any, base_shapes: tuple, frame: np.ndarray,
                 model: Any, robot_par: np.ndarray, seed: int) -> FailurePlan | None:  # fmt: skip
    """The :class:`FailurePlan` of a scenario with failures or joins; None without.

    ``base_shapes``: the formation stages' slots for the robots present at the start (a
    joining robot's row holds where it appears, in the frame at that time). Compiling a
    scenario calls it (``CompiledScenario.failures``).

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 4}, "integration": {"duration": 3.0},
    ...                      "events": [{"at": 1.0, "robot": 2, "fails": "stop"}]})
    >>> c = sc.compile()
    >>> fp = failure_plan(sc, c.timing, c.topology, c.shapes, c.frame, c.model, c.robot_par,
    ...                   int(c.team_int[4]))
    >>> fp.shapes.shape, [sorted(fp.members(v)) for v in range(len(fp.views))]
    ((2, 4, 2), [[1, 2, 3, 4], [1, 3, 4]])
    """
    events = robot_events(sc)
    if not events:
        return None
    for k, ev in enumerate(sc.events):
        for path in ev.set or {}:
            if path.startswith("comms.") or path == "integration.control_period":
                raise ConfigError(
                    f"events[{k + 1}].set", path, "no change of comms.* or "
                    "integration.control_period in a run with failures or joins (the "
                    "membership protocol runs on one message schedule)",
                )  # fmt: skip
    if sc.comms.order != "synchronous":
        raise ConfigError("comms.order", sc.comms.order,
                          "synchronous in a run with failures or joins")  # fmt: skip
    n = sc.n_robots
    p = timing.steps_per_tick
    roster = np.zeros((n, N_ROSTER), dtype=np.int64)
    roster[:, RO_FAIL] = NEVER
    initial = np.zeros(n, dtype=np.int64)
    for e in events:
        if e.kind == "joins":
            roster[e.robot, RO_APPEAR] = e.tick * p
            initial[e.robot] = 1
        else:
            roster[e.robot, RO_FAIL] = e.tick * p
            roster[e.robot, RO_MODE] = MODE_STOP if e.mode == "stop" else MODE_VANISH
    kind = _TOPOLOGY_KIND.get(sc.topology, _EXPLICIT) if isinstance(sc.topology, str) else _EXPLICIT
    base_ptr = np.ascontiguousarray(topology.ptr, dtype=np.int64)
    base_idx = np.ascontiguousarray(topology.idx, dtype=np.int64)
    sup_ptr = np.arange(n + 1, dtype=np.int64) * (n - 1)
    sup_idx = np.array([j for i in range(n) for j in range(n) if j != i], dtype=np.int64)
    # each edge of the complete graph draws its losses under the topology's number for it
    # (the first, for a pair listed twice), the others under numbers of their own
    sup_draw = len(base_idx) + np.arange(len(sup_idx), dtype=np.int64)
    for i in range(n):
        for q in range(base_ptr[i + 1] - 1, base_ptr[i] - 1, -1):
            j = int(base_idx[q])
            sup_draw[sup_ptr[i] + (j if j < i else j - 1)] = q
    timeout_ticks = max(1, round(sc.recovery.timeout / sc.integration.control_period))
    ticks, robots, masks, declared = membership(
        kind, base_ptr, base_idx, roster, initial, sup_ptr, sup_idx, sup_draw, timing.n_ticks, p,
        timing.latency_neighbour_steps, float(sc.comms.loss), np.uint64(seed), timeout_ticks,
    )  # fmt: skip

    # the views, in order of first appearance; each one's parent is the view the first robot
    # to hold it came from (what the team moves least from)
    order: dict[int, int] = {}
    parent: dict[int, int] = {}
    last: dict[int, int] = {}
    for i, mask in zip(robots.tolist(), masks.tolist(), strict=True):
        if mask not in order:
            order[mask] = len(order)
            parent[mask] = last.get(i, -1)
        last[i] = mask
    views = np.array(list(order), dtype=np.int64)
    stages = len(base_shapes)
    shapes = np.zeros((len(views) * stages, n, 2))
    slots: dict[int, list[np.ndarray]] = {}
    start_mask = int(views[0])
    for v, mask in enumerate(views.tolist()):
        ids = [r for r in range(n) if mask >> r & 1]
        if v == 0 or mask == start_mask:
            own = [np.array(s, dtype=float) for s in base_shapes]
        else:
            up = slots[parent[mask]] if parent[mask] in slots else slots[start_mask]
            up_mask = parent[mask] if parent[mask] in slots else start_mask
            event = next((e.event for e in events if (mask ^ up_mask) >> e.robot & 1), None)
            try:
                new = _stage_shapes(sc, len(ids), event)
            except ConfigError:
                if any(not up_mask >> r & 1 for r in ids):
                    raise  # a newcomer needs a slot of its own
                # too few robots left for the shape (one robot, a diamond of three): the
                # ones left keep the slots they had
                slots[mask] = up
                for s in range(stages):
                    shapes[v * stages + s] = up[s]
                continue
            # the formation stays where the robots that were in it are (a newcomer is not
            # one of them: it moves to the free slot nearest to it)
            stay = [r for r in ids if up_mask >> r & 1] or ids
            perm = _assign(up[0][ids], new[0], up[0][stay].mean(axis=0))
            own = []
            for s in range(stages):
                target = np.zeros((n, 2))
                moved = new[s][perm]
                target[ids] = moved - moved.mean(axis=0) + up[s][stay].mean(axis=0)
                others = [r for r in range(n) if r not in ids]
                target[others] = up[s][others]
                own.append(target)
        slots[mask] = own
        for s in range(stages):
            shapes[v * stages + s] = own[s]

    # each robot's view changes as (tick, view number)
    per_robot: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    changes = []
    for tick, i, mask in zip(ticks.tolist(), robots.tolist(), masks.tolist(), strict=True):
        per_robot[i].append((tick, order[mask]))
        changes.append((tick, i, order[mask]))
    width = max(len(c) for c in per_robot)
    view_tick = np.full((n, width), NEVER, dtype=np.int64)
    view_id = np.zeros((n, width), dtype=np.int64)
    for i, rows in enumerate(per_robot):
        for m, (tick, v) in enumerate(rows):
            view_tick[i, m], view_id[i, m] = tick, v

    # each view's neighbour lists, and the complete graph's edge of each
    members = np.zeros(n, dtype=np.bool_)
    out = np.empty(n, dtype=np.int64)
    lists = []
    for mask in views.tolist():
        members[:] = [bool(mask >> r & 1) for r in range(n)]
        lists.append([out[: view_neighbours(kind, i, members, base_ptr, base_idx, out)].tolist()
                      if members[i] else [] for i in range(n)])  # fmt: skip
    e_max = max(1, max(sum(len(x) for x in rows) for rows in lists))
    view_ptr = np.zeros((len(views), n + 1), dtype=np.int64)
    view_idx = np.zeros((len(views), e_max), dtype=np.int64)
    view_edge = np.zeros((len(views), e_max), dtype=np.int64)
    for v, rows in enumerate(lists):
        c = 0
        for i, row in enumerate(rows):
            view_ptr[v, i] = c
            for j in row:
                view_idx[v, c] = j
                view_edge[v, c] = i * (n - 1) + (j if j < i else j - 1)
                c += 1
        view_ptr[v, n] = c
    for arr in (roster, views, view_tick, view_id, shapes, view_ptr, view_idx, view_edge,
                sup_ptr, sup_idx, sup_draw, declared):  # fmt: skip
        arr.setflags(write=False)
    return FailurePlan(
        events=tuple(events), roster=roster, views=views, view_tick=view_tick, view_id=view_id,
        shapes=shapes, view_ptr=view_ptr, view_idx=view_idx, view_edge=view_edge,
        sup_ptr=sup_ptr, sup_idx=sup_idx, sup_draw=sup_draw, declared=declared,
        changes=tuple(changes),
    )  # fmt: skip


# --------------------------------------------------------------------------- the report


def _path_lengths(log: np.ndarray) -> np.ndarray:
    """Distance each robot's body travelled over the logged rows (NaN rows skipped)."""
    step = np.hypot(np.diff(log[:, :, 0], axis=0), np.diff(log[:, :, 1], axis=0))
    return np.nansum(step, axis=0)


def _min_gap(log: np.ndarray, radius: np.ndarray) -> float | None:
    p = log[:, :, :2]
    i, j = np.triu_indices(p.shape[1], 1)
    with np.errstate(invalid="ignore"):
        gap = np.hypot(p[:, i, 0] - p[:, j, 0], p[:, i, 1] - p[:, j, 1]) - (radius[i] + radius[j])
    value = np.nanmin(gap) if np.isfinite(gap).any() else np.nan
    return None if np.isnan(value) else float(value)


def failure_report(result: Any, reference: Any | None = None) -> list[dict[str, Any]]:
    """What each failure or join did to the team: one dict per robot event, in time order.

    Keys: ``event`` (1-based, as in ``events``), ``robot``, ``kind`` (``fails`` / ``joins``),
    ``at_s`` (the tick it acted at), ``detected_s`` (a failure: the first time a robot declared
    it failed; a join: the first time a robot took the newcomer in), ``known_by_all_s`` (every
    working robot's view holds it), ``detection_time_s`` (``detected_s − at_s``),
    ``reformed_s`` and ``time_to_reform_s`` (every working robot has morphed to its new slot
    and the formation error over them is inside ``metrics.settle_band`` from then until the
    next failure or join, or the end; None if not before then), ``min_separation_m``
    (smallest gap between robot discs from the event to the next one or the end, stopped
    robots included), ``extra_path_m`` (how much farther the robots that work throughout
    drove than in ``reference``, whole run).

    ``reference``: the same scenario run without the event (default: run now, its failures
    and joins moved past the end so that every loss and noise draw is the same).

    Examples
    --------
    >>> import formationlab as fl
    >>> res = fl.simulate({"robots": {"count": 5}, "formation": {"shape": "wedge"},
    ...                    "motion": {"kind": "constant_velocity", "velocity": [0.5, 0.0]},
    ...                    "integration": {"duration": 30.0},
    ...                    "events": [{"at": 10.0, "robot": 3, "fails": "stop"}]})
    >>> row, = failure_report(res)
    >>> row["detection_time_s"], row["time_to_reform_s"] < 15.0, row["min_separation_m"] > 0
    (0.49, True, True)
    """
    from formationlab.metrics import formation_error
    from formationlab.scenario import parse_scenario
    from formationlab.simulation import simulate

    sc = parse_scenario(result.scenario)
    plan = sc.compile().failures
    if plan is None:
        return []
    period = sc.integration.control_period
    t = result.t
    log = result.log
    e = formation_error(log)
    band = sc.metrics.settle_band
    if reference is None:
        data = sc.resolved()
        data["law"].pop("P", None)
        late = sc.integration.duration + 10.0 * period
        data["events"] = [ev if ev.get("set") is not None else {**ev, "at": late}
                          for ev in data["events"]]  # fmt: skip
        reference = simulate(data)
    extra_all = _path_lengths(log) - _path_lengths(reference.log)
    ends = [ev.tick for ev in plan.events[1:]] + [None]
    out = []
    for ev, end in zip(plan.events, ends, strict=True):
        at = ev.tick * period
        if ev.kind == "fails":
            learned = plan.learned(ev.robot)
            declared = [int(x) for x in plan.declared[:, ev.robot] if x >= 0]
            first = min(declared) if declared else None
        else:
            learned = plan.learned_join(ev.robot)
            seen = [x for x in learned if x is not None]
            first = min(seen) if seen else None
        working = [i for i in range(plan.roster.shape[0])
                   if plan.roster[i, RO_APPEAR] <= ev.tick * round(period / sc.integration.dt)
                   < plan.roster[i, RO_FAIL] and i != ev.robot]  # fmt: skip
        known = [learned[i] for i in working]
        all_known = None if not known or None in known else max(known) * period
        lo = int(np.searchsorted(t, at - 1e-9))
        hi = len(t) if end is None else int(np.searchsorted(t, end * period - 1e-9))
        # re-formed: every working robot has its new slot (its morph is over) and the error
        # is inside the band from then on
        morphed = None if all_known is None else all_known + sc.recovery.transition
        window = e[lo:hi]
        outside = np.nonzero(~(window <= band))[0]
        if morphed is None or len(window) == 0 or (len(outside) and outside[-1] == len(window) - 1):
            reformed = None
        else:
            settled = float(t[lo + outside[-1] + 1]) if len(outside) else at
            reformed = max(settled, morphed)
            if end is not None and reformed > end * period:
                reformed = None
        # the robots that work from the start to the end: the ones a reference run can match
        others = [i for i in range(log.shape[1]) if plan.roster[i, RO_APPEAR] == 0
                  and plan.roster[i, RO_FAIL] == NEVER]  # fmt: skip
        out.append({
            "event": ev.event,
            "robot": ev.robot + 1,
            "kind": ev.kind,
            "at_s": at,
            "detected_s": None if first is None else first * period,
            "known_by_all_s": all_known,
            "detection_time_s": None if first is None else round(first * period - at, 9),
            "reformed_s": reformed,
            "time_to_reform_s": None if reformed is None else reformed - at,
            "min_separation_m": _min_gap(log[lo:hi], np.asarray(result.radius)),
            "extra_path_m": float(np.sum(extra_all[others])),
        })  # fmt: skip
    return out
