"""A live simulation session: what the dashboard drives, with no web code in it.

A :class:`Session` holds one team running in the resumable engine: it advances a few control
ticks at a time (:meth:`Session.advance`), takes parameter changes while it runs
(:meth:`Session.set`: they act at the next control tick and are recorded as the scenario's
timed events), says at once what the linear model predicts for the setting in force
(:meth:`Session.verdict`), keeps up to four pinned runs for comparison (:meth:`Session.pin`)
and saves the scenario with every change made (:meth:`Session.scenario_data`), so that
``formationlab run saved.yaml`` reproduces the session's trajectory bit for bit.

A change of a field that is fixed for a run (the number of robots, the motion, the world, …)
cannot act mid-run: :meth:`Session.set` then restarts the session from t = 0 with the change
applied, and says so (``Change.restarted``).

Examples
--------
>>> s = Session("line-forward")
>>> float(s.advance(100).t[-1])               # ticks 0 … 99 of 10 ms
0.99
>>> change = s.set("law.kf", 1.0)
>>> change.restarted, change.at, s.verdict().verdict
(False, 1.0, 'converges')
>>> s.scenario_data()["events"]
[{'at': 1.0, 'set': {'law.kf': 1.0}}]
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numba as nb
import numpy as np

from formationlab.compiled import CompiledScenario, event_field_error
from formationlab.engine import EngineCarry, history_depth, log_rows, run_engine, start_carry
from formationlab.errors import ConfigError
from formationlab.layout import (
    FRAME_COLUMNS,
    LOG_BODY,
    LOG_HAND,
    MODE_VANISH,
    N_LOG,
    RO_APPEAR,
    RO_FAIL,
    RO_MODE,
    ST_DIVERGED,
    ST_DIVERGED_AT,
)
from formationlab.scenario import Scenario, normalise_path, parse_scenario
from formationlab.summaries import RunningMetrics

__all__ = ["MAX_PINS", "Change", "Chunk", "Control", "Pin", "Pose", "Session", "controls"]

_PSI, _VX, _VY = (FRAME_COLUMNS.index(c) for c in ("psi", "vx", "vy"))

#: Pinned runs kept for comparison.
MAX_PINS = 4

#: A chunk of at least this many robot-rows has its running metrics summed in the session's own
#: thread, beside what the caller does next (a hand-off costs ~50 µs: smaller ones are summed
#: at once).
BESIDE_ROBOT_ROWS = 2_000

#: How far back a live session keeps every measurement [s]: a latency plus a control period up
#: to this long can be set while the session runs (a file's events have no such limit).
HISTORY_S = 2.5


@dataclass(frozen=True)
class Chunk:
    """The log rows one :meth:`Session.advance` produced: ``t (rows,)``, ``log (rows, N,
    19)``, ``frame (rows, 9)`` (the formation frame at those rows).

    Examples
    --------
    >>> s = Session("line-forward")
    >>> chunk = s.advance(10)  # ten control ticks, one logged row each
    >>> chunk.t.tolist()[:3], chunk.log.shape, chunk.frame.shape
    ([0.0, 0.01, 0.02], (10, 5, 19), (10, 9))
    """

    t: np.ndarray
    log: np.ndarray
    frame: np.ndarray


@dataclass(frozen=True)
class Pose:
    """Where the team is at time ``t``: ``body (N, 5)`` (x, y, θ, v, ω: the robot model's
    view of its state) and ``hand (N, 2)`` (the hand points); NaN for a robot not in the
    world (not joined yet, or gone).

    Examples
    --------
    >>> s = Session("large-team")  # logged every 10th tick
    >>> _ = s.advance(3)
    >>> pose = s.pose()  # the team after 3 ticks, though no row logged it
    >>> round(pose.t, 2), pose.body.shape, pose.hand.shape
    (0.03, (200, 5), (200, 2))
    """

    t: float
    body: np.ndarray
    hand: np.ndarray


@dataclass(frozen=True)
class Change:
    """What :meth:`Session.set` did: the field, its new value, the time it acts from, and
    whether the session had to restart (a field fixed for a run).

    Examples
    --------
    >>> s = Session("line-forward")
    >>> _ = s.advance(50)
    >>> s.set("law.kg", 2.0)  # a gain acts on the running team, from the next tick
    Change(path='law.kg', value=2.0, at=0.5, restarted=False)
    >>> s.set("robots.count", 4)  # the team itself cannot change mid-run: start again
    Change(path='robots.count', value=4, at=0.0, restarted=True)
    """

    path: str
    value: Any
    at: float
    restarted: bool


@dataclass(frozen=True)
class Pin:
    """A run kept for comparison: its label, and its logged times and formation error so far
    (what the page overlays; not its log, which an hour of a large team makes gigabytes).

    Examples
    --------
    >>> s = Session("line-forward")
    >>> _ = s.advance(20)
    >>> pin = s.pin("default gains")
    >>> pin.label, pin.t.shape, pin.error.shape
    ('default gains', (20,), (20,))
    """

    label: str
    t: np.ndarray
    error: np.ndarray


class Session:
    """One team running live (see the module docstring).

    Parameters
    ----------
    scenario : Scenario, dict, path or built-in name
        What to run; its own timed events, if any, are dropped (the session records its own).

    Examples
    --------
    >>> s = Session("line-forward")
    >>> _ = s.advance(100)
    >>> round(s.time, 2), s.finished, s.diverged
    (1.0, False, False)
    >>> _ = s.set("comms.latency_own", 0.1)
    >>> s.verdict().verdict
    'converges'
    >>> s.reset()
    >>> s.tick
    0
    """

    def __init__(self, scenario: Scenario | dict | str | Path):
        from formationlab.simulation import to_scenario

        self.pins: list[Pin] = []
        self._metrics_thread: ThreadPoolExecutor | None = None
        self._summing: Any = None  # (the sum of the last chunk's metrics, its log) not done
        self._load(to_scenario(scenario))
        self._origin = self._base.scenario  # what reset() goes back to

    # ----------------------------------------------------------------------- state

    def _load(self, scenario: Scenario) -> None:
        from formationlab.simulation import engine_inputs

        if any(e.kind == "set" for e in scenario.events):  # the session records its own
            data = scenario.resolved()
            # robot failures and joins stay: they are the run's, not changes of parameters
            data["events"] = [e for e in data["events"] if e.get("set") is None]
            data["law"].pop("P", None)
            scenario = parse_scenario(data, previous=scenario.compile())
        self._base: CompiledScenario = scenario.compile()
        self._current = self._base
        self._events: list[dict[str, Any]] = []
        self._frames = engine_inputs([self._base]).frames
        self._inputs = self._inputs_for(self._base, 0, 0)
        # A latency set later must read what an uninterrupted run with that event would read:
        # the measurements of up to HISTORY_S back. Keeping every physics step's measurement
        # costs a team without latency two thirds of its tick (each step of the exact tick
        # solved and stored), so such a team runs with the latest measurement only, and keeps
        # marks to run its last HISTORY_S again with the whole ring when a latency comes
        # (_deepen; counter-based noise makes the two rings hold the same numbers).
        g = self._base.timing
        self._capacity = max(self._need(self._base), round(HISTORY_S / g.dt) + 1)
        depth = self._capacity if self._need(self._base) > 1 else 1
        self._carry: EngineCarry = start_carry(self._inputs, depth=depth)
        self._marks: list[_Mark] = [_Mark(self._carry.copy(), self._inputs)]
        # No log is kept: 5 robots "as fast as possible" log ~600 MB a second, and writing
        # fresh memory cost the kernel a third of its speed. What the rows were is what the
        # inputs in force from each tick make of them again (logged(), result()).
        self._history: list[_Segment] = [_Segment(0, 0, self._inputs, self._need(self._base))]
        self._last_row: np.ndarray | None = None
        self._rows = _Rows(max(1, self._inputs.n_rows))
        self._settle()  # (into the metrics about to be dropped)
        self._running = RunningMetrics([self._base], max(1, self._inputs.n_rows))

    @property
    def _shallow(self) -> bool:
        """The run keeps only its latest measurement (no latency in force)."""
        return self._carry.history.shape[1] == 1

    def _mark(self, inputs: Any) -> None:
        """Note where the run is and the inputs in force from here, and forget the marks
        _deepen can no longer need (those before the last one a ring's length back)."""
        carry = self._carry
        if self._marks[-1].carry.tick == carry.tick:  # two changes at one tick
            self._marks[-1] = _Mark(self._marks[-1].carry, inputs)
        else:
            self._marks.append(_Mark(carry.copy(), inputs))
        back = carry.step - (self._capacity - 1)
        first = max((k for k, m in enumerate(self._marks) if m.carry.step <= back), default=0)
        del self._marks[:first]

    def _deepen(self) -> None:
        """Give the run its whole measurement ring, as if it had kept it all along: run again
        from the first mark (at least a ring's length back, or the start) with it, through
        the inputs each mark put in force. The run's state must come out the same, bit for
        bit; a difference is a bug of the engine's resumption, not of the user's input."""
        now = self._carry
        carry = _with_depth(self._marks[0].carry, self._capacity)
        ends = [m.carry.tick for m in self._marks[1:]] + [now.tick]
        for mark, end in zip(self._marks, ends, strict=True):
            if end > carry.tick:
                run_engine(mark.inputs, carry=carry, ticks=end - carry.tick, advance_carry=True)
        same = (carry.tick, carry.step) == (now.tick, now.step) and all(
            np.array_equal(getattr(carry, name), getattr(now, name), equal_nan=True)
            for name in ("state", "law_state", "recv_h", "recv_v", "status", "fire_time")
        )
        if not same:  # pragma: no cover - would be a bug of the engine's resumption
            raise RuntimeError(f"run again to t = {self.time:g} s, the session differs")
        self._carry = carry
        self._marks = []  # none is needed while the ring is whole

    @staticmethod
    def _need(compiled: CompiledScenario) -> int:
        """Ring slots the setting needs: its largest latency plus a control period."""
        g = compiled.timing
        return history_depth(max(g.latency_own_steps, g.latency_neighbour_steps), g.steps_per_tick)

    def _inputs_for(self, compiled: CompiledScenario, tick: int, step: int) -> Any:
        """Kernel inputs of ``compiled`` on the base reference, ending where the run ends."""
        from formationlab.simulation import engine_inputs

        per = compiled.timing.steps_per_tick
        n_ticks = tick + max(0, -(-(self._base.timing.n_steps - step) // per))
        return dataclasses.replace(engine_inputs([compiled], self._frames), n_ticks=n_ticks)

    @property
    def scenario(self) -> Scenario:
        """The scenario in force now (the base with every change so far)."""
        return self._current.scenario

    @property
    def loaded(self) -> CompiledScenario:
        """The compiled scenario as loaded (its world, topology and reference hold the run)."""
        return self._base

    @property
    def switch_times(self) -> list[float]:
        """Firing times of the planned switches that have fired so far [s]."""
        fired = self._carry.fire_time[0]
        return [float(t) for t in fired[~np.isnan(fired)]]

    def logged(self) -> Chunk | None:
        """Every row logged so far (None before the first advance): the session keeps no
        log, so the run is made again from t = 0 with the inputs in force from each tick
        (the same rows bit for bit: resuming is exact; 0.2–0.6 s for an hour of 5 robots).
        """
        if self._carry.tick == 0:  # nothing run yet
            return None
        n = self._rows.n
        return Chunk(self._rows.t[:n].copy(), self._run_again()[0], self._frame_rows())

    def _run_again(self) -> tuple[np.ndarray, Any]:
        """The rows logged so far and the last kernel output, run again from t = 0 through
        the inputs each change put in force. The first latency reads up to a ring's length
        back: the run takes the whole measurement ring that long before it and keeps it (a
        ring deeper than needed changes no number; the latest measurement alone is a third
        of the cost before)."""
        first_deep = next((seg.step for seg in self._history if seg.need > 1), None)
        deep_from = None if first_deep is None else first_deep - (self._capacity - 1)
        shallow = deep_from is None or deep_from > 0
        carry = start_carry(self._history[0].inputs, depth=1 if shallow else self._capacity)
        every = self._base.timing.log_every
        ends = [segment.tick for segment in self._history[1:]] + [self._carry.tick]
        # one log for the whole run, each call writing its rows in place (no copies)
        n = self._base.n_robots
        log = np.empty((1, log_rows(0, self._carry.tick, every)[1], n, N_LOG))
        out = None
        for segment, end in zip(self._history, ends, strict=True):
            while carry.tick < end:
                k0, ticks = carry.tick, end - carry.tick
                if shallow and deep_from is not None:
                    ahead = (deep_from - carry.step) // segment.inputs.steps_per_tick
                    if ahead <= 0:
                        carry, shallow = _with_depth(carry, self._capacity), False
                    else:
                        ticks = min(ticks, ahead)
                r0, r1 = log_rows(k0, k0 + ticks, every)
                out = run_engine(segment.inputs, log[:, r0:r1], carry=carry, ticks=ticks,
                                 advance_carry=True)  # fmt: skip
        rows = int(out.rows[0]) if out is not None else 0
        log = log[0, :rows]
        if rows != self._rows.n:  # pragma: no cover - would be a bug of the resumption
            raise RuntimeError(f"run again to t = {self.time:g} s, the session differs")
        return log, out

    def _frames_at(self, steps: np.ndarray, stride: int | None = None) -> np.ndarray:
        """The frame table's rows at ``steps``, the last row past its end (as the kernels
        read it). With ``stride`` (the steps are every ``stride``-th, one chunk's): a view of
        the table where it reaches that far, rather than a gather of ~1 MB a call "as fast
        as possible"."""
        table = self._frames[0]
        if stride is not None and len(steps) and steps[-1] < len(table):
            return table[steps[0] : steps[-1] + 1 : stride]
        return table[np.minimum(steps, len(table) - 1)]

    def _frame_rows(self) -> np.ndarray:
        """The frame table's rows at the rows logged so far (a control period changed
        mid-run makes their steps uneven: gathered)."""
        return self._frames_at(self._rows.steps[: self._rows.n])

    def pose(self) -> Pose:
        """The team where the run stands now: at the next control tick, logged or not (a
        scenario logging every 10th tick is drawn at every tick), or at the last row logged
        once the run has ended (it stops where it diverged, or at its duration)."""
        if self.finished and self._last_row is not None:
            last = self._last_row
            t = float(self._rows.t[self._rows.n - 1])
            return Pose(t, last[:, LOG_BODY : LOG_BODY + 5].copy(),
                        last[:, LOG_HAND : LOG_HAND + 2].copy())  # fmt: skip
        cs = self._current
        state = np.ascontiguousarray(self._carry.state[0])
        par = np.array(cs.robot_par, dtype=np.float64)  # the kernel takes writable arrays
        body = np.empty((len(state), 5))
        cs.model.view_kernel(par, state, 0, len(state), body)
        hand = cs.model.hand(par, state)[:, :2]
        step = self._carry.step
        roster = self._inputs.roster
        if roster is not None:  # the engine's own rule for a logged row
            ro = roster[0]
            gone = (ro[:, RO_APPEAR] > step) | (
                (step >= ro[:, RO_FAIL]) & (ro[:, RO_MODE] == MODE_VANISH)
            )
            body[gone] = np.nan
            hand[gone] = np.nan
        return Pose(self.time, body, hand)

    @property
    def tick(self) -> int:
        """The next control tick to run."""
        return self._carry.tick

    @property
    def time(self) -> float:
        """Simulated time of the next control tick [s]."""
        return self._carry.step * self._base.timing.dt

    @property
    def finished(self) -> bool:
        """The run reached its duration, or the team diverged."""
        return self._carry.tick > self._inputs.n_ticks or self.diverged

    @property
    def diverged(self) -> bool:
        return bool(self._carry.status[0, ST_DIVERGED] > 0)

    @property
    def diverged_at(self) -> float | None:
        """Simulated time at which the team diverged [s] (None while it has not): the run
        stops there, though the kernel call that found it ran on to its end."""
        return float(self._carry.status[0, ST_DIVERGED_AT]) if self.diverged else None

    # ----------------------------------------------------------------------- running

    def advance(self, ticks: int = 1, out: np.ndarray | None = None) -> Chunk:
        """Run ``ticks`` control ticks (fewer at the end of the run) and return their rows.

        ``out``: a float64 buffer of shape ``(rows, N, 19)`` with room for the rows, which
        are then written into it (the chunk's log is a view of ``out``, good until the
        buffer is written again) rather than into fresh memory. A caller running chunk after
        chunk reuses one: 5 robots "as fast as possible" log ~10 MB a call, and fresh pages
        cost the server a third of its time in page faults (docs/benchmarks.md).

        Examples
        --------
        >>> s = Session("line-forward")
        >>> buffer = np.empty((50, 5, 19))
        >>> chunk = s.advance(20, out=buffer)  # 20 rows, written into the buffer
        >>> np.shares_memory(chunk.log, buffer), chunk.log.shape
        (True, (20, 5, 19))
        """
        if not isinstance(ticks, int) or isinstance(ticks, bool) or ticks < 1:
            raise ConfigError("ticks", ticks, "a whole number ≥ 1")
        g = self._base.timing
        n = self._base.n_robots
        if self.finished:
            empty = np.empty((0, n, N_LOG))
            return Chunk(np.empty(0), empty, np.empty((0, self._frames.shape[-1])))
        k0, s0 = self._carry.tick, self._carry.step
        buffer = None
        if out is not None:
            r0, r1 = log_rows(k0, min(self._inputs.n_ticks + 1, k0 + ticks), g.log_every)
            fits = (
                isinstance(out, np.ndarray) and out.dtype == np.float64 and out.ndim == 3
                and out.shape[1:] == (n, N_LOG) and len(out) >= r1 - r0
                and out.flags.c_contiguous and out.flags.writeable
            )  # fmt: skip
            if not fits:
                got = getattr(out, "shape", type(out).__name__)
                raise ConfigError("out", got, f"a writable C-ordered float64 array of shape "
                                  f"(≥ {r1 - r0}, {n}, {N_LOG})")  # fmt: skip
            buffer = out[None, : r1 - r0]
            self._settle(out)  # the last chunk's sum may still read it
        if self._shallow and s0 - self._marks[-1].carry.step >= self._capacity // 2:
            self._mark(self._inputs)
        ran = run_engine(self._inputs, buffer, carry=self._carry, ticks=ticks,
                         advance_carry=True)  # fmt: skip
        self._carry = ran.carry
        r0, r1 = log_rows(k0, self._carry.tick, g.log_every)
        rows = max(0, min(r1, int(ran.rows[0])) - r0)
        steps = s0 + (np.arange(r0, r0 + rows) * g.log_every - k0) * self._inputs.steps_per_tick
        log = ran.log[0, :rows]
        frame = self._frames_at(steps, g.log_every * self._inputs.steps_per_tick)
        t = steps * g.dt
        if rows:
            self._last_row = log[-1].copy()
            r0 = self._rows.n
            self._rows.extend(t, steps, self._frames[0])
            one = np.zeros(1, dtype=np.int64)  # the session's one team, on frame table 0
            job = partial(self._running.add, np.ascontiguousarray(log[None]), one + rows, r0,
                          self._rows.t, self._rows.psi, one, self._current.robot_par)  # fmt: skip
            self._settle()  # the sums go in order, chunk after chunk
            if rows * n < BESIDE_ROBOT_ROWS:
                job()
            else:  # summed beside the next chunk's ticks (see _settle)
                self._summing = (self._summer().submit(job), log)
        return Chunk(t, log, frame)

    def _summer(self) -> ThreadPoolExecutor:
        """The session's thread for the running metrics (made when first needed)."""
        if self._metrics_thread is None:
            self._metrics_thread = ThreadPoolExecutor(1, "formationlab-session-metrics")
        return self._metrics_thread

    def _settle(self, buffer: np.ndarray | None = None) -> None:
        """Wait for the running metrics of the last chunk (with ``buffer``: only if they read
        it). A large chunk's rows are summed in the session's own thread (compiled, without
        the GIL) while the caller goes on, usually to run the next chunk's ticks: "as fast
        as possible" then runs 1.3–1.5× faster where a second core is free. Anything that
        reads the metrics, or writes the buffer they read, waits here first."""
        if self._summing is None:
            return
        future, log = self._summing
        if buffer is None or np.may_share_memory(buffer, log):
            self._summing = None
            future.result()

    def reset(self) -> None:
        """Back to t = 0 with the scenario as loaded (the changes, the failures made with
        :meth:`fail` and the run are dropped)."""
        self._load(self._origin)

    # ----------------------------------------------------------------------- changes

    def set(self, path: str, value: Any) -> Change:
        """Change one field; it acts at the next control tick.

        A run-time field (a gain, comms, noise, limits, the formation, …) joins the running
        simulation and is recorded as a timed event. Any other field, and any change once the
        run has ended (reached its duration or diverged), restarts the session from t = 0
        with the setting in force and the change (``Change.restarted``). A bad value raises
        the scenario's ConfigError and changes nothing.
        """
        norm = normalise_path(path)
        at = self.time
        # A run that has ended (its duration, or diverged) has no next tick to take the
        # change: it runs again from t = 0 with it, like a field fixed for a run.
        if self.finished or event_field_error(norm, len(self._events) + 1) is not None:
            data = self._current.scenario.resolved()
            data["events"] = []
            data["law"].pop("P", None)
            restarted = parse_scenario(data).with_overrides({norm: value})
            self._load(restarted)
            self._origin = self._base.scenario
            return Change(norm, value, 0.0, True)
        new = self._current.scenario.with_overrides({norm: value}).compile()
        if self._need(new) > self._capacity:
            raise ConfigError(
                norm, value,
                f"a latency plus control period up to {HISTORY_S:g} s in a live session",
                "set it in the scenario file instead (or as an event)",
            )  # fmt: skip
        self._current = new
        self._inputs = self._inputs_for(new, self._carry.tick, self._carry.step)
        segment = _Segment(self._carry.tick, self._carry.step, self._inputs, self._need(new))
        if self._history[-1].tick == segment.tick:  # two changes at one tick
            self._history[-1] = segment
        else:
            self._history.append(segment)
        if self._need(new) > 1 and self._shallow:
            self._deepen()
        elif self._need(new) == 1 and not self._shallow:
            # the latest measurement is all the setting reads; the whole ring stays as the
            # first mark, for a latency set again soon
            self._marks = [_Mark(self._carry, self._inputs)]
            self._carry = _with_depth(self._carry, 1)
        elif self._shallow:
            self._mark(self._inputs)
        if self._events and self._events[-1]["at"] == at:
            self._events[-1]["set"][norm] = value  # two changes at one tick: one event
        else:
            self._events.append({"at": at, "set": {norm: value}})
        return Change(norm, value, at, False)

    def fail(self, robot: int, how: str = "stop") -> Change:
        """Make ``robot`` (1-based) fail at the next control tick: ``stop`` (it stops dead and
        stays, an obstacle) or ``vanish`` (docs/failures.md). The others find out from the
        messages that stop arriving and close ranks.

        The failure is recorded as a timed event like a change. A team whose robots can fail
        hears over the complete graph, so the session runs again from t = 0 with the failure
        in its scenario and every change so far at its tick, up to now: the same rows as
        before (bit for bit; a run with failures equals the plain run until the first), then
        the failure. A bad robot number raises the scenario's ConfigError and changes
        nothing.

        Examples
        --------
        >>> s = Session("wedge-forward")
        >>> _ = s.advance(500)
        >>> before = s.logged().log.copy()
        >>> s.fail(3).at, s.tick
        (5.0, 500)
        >>> bool(np.array_equal(s.logged().log, before))  # what ran stays what it was
        True
        >>> _ = s.advance(200)
        >>> [e for e in s.scenario_data()["events"] if "fails" in e]
        [{'at': 5.0, 'robot': 3, 'fails': 'stop'}]
        """
        if self.finished:
            raise ConfigError("robot", robot, "a session still running (reset to start again)")
        at, tick = self.time, self.tick
        base = self._base.scenario.resolved()
        base["law"].pop("P", None)
        base["events"] = [*base["events"], {"at": at, "robot": robot, "fails": how}]
        loaded = parse_scenario(base)  # the robot, the mode, the team left: checked here
        changes = [dict(e) for e in self._events]
        if changes:  # the same changes on the new team (comms.* cannot change with failures)
            data = loaded.resolved()
            data["law"].pop("P", None)
            data["events"] = [*data["events"], *changes]
            parse_scenario(data).compile()
        pins = self.pins
        self._load(loaded)
        self.pins = pins
        for change in changes:
            ahead = self._ticks_to(change["at"])
            if ahead > 0:
                self.advance(ahead)
            for path, value in change["set"].items():
                self.set(path, value)
        if tick > self.tick:
            self.advance(tick - self.tick)
        return Change(f"robots[{robot}]", f"fails: {how}", at, False)

    def _ticks_to(self, at: float) -> int:
        """Control ticks from now to the one at time ``at`` (the period in force holds until
        the next change)."""
        g = self._current.timing
        return max(0, round((at - self.time) / (g.dt * g.steps_per_tick)))

    def verdict(self) -> Any:
        """The linear model's prediction for the setting in force
        (:func:`formationlab.analysis.predict`: verdict, decay rate, which factor is to blame)."""
        from formationlab.analysis import predict

        return predict(self._current.scenario)

    # ----------------------------------------------------------------------- results

    def result(self) -> Any:
        """The run so far as a :class:`~formationlab.result.SimulationResult`."""
        from formationlab.simulation import _result

        if self._carry.tick == 0:  # nothing run yet
            raise ConfigError("session", "not started", "at least one advance() first")
        log, out = self._run_again()
        steps = self._rows.steps[: self._rows.n].copy()
        team = parse_scenario(self.scenario_data(), previous=self._base).compile()
        times = [e["at"] for e in self.scenario_data()["events"]]
        return _result(team, log, self._frames[0], steps, out, 0, times)

    def team_metrics(self) -> dict[str, Any]:
        """The run's team metrics so far: ``result().team_metrics()``, bit for bit, kept up
        to date as the run goes (each advance reads its own rows once), so that asking costs
        a few passes over the per-row errors instead of the whole log's metrics (seconds,
        an hour into a run).

        Examples
        --------
        >>> s = Session("line-forward")
        >>> _ = s.advance(150)
        >>> s.team_metrics() == s.result().team_metrics()
        True
        """
        if self._carry.tick == 0:  # nothing run yet
            raise ConfigError("session", "not started", "at least one advance() first")
        self._settle()
        n = self._rows.n
        return self._running.team_metrics(
            0, self._rows.t[:n], None, diverged=self.diverged, path=self._rows.path[:n],
            diverged_at=self.diverged_at,
        )  # fmt: skip

    def scenario_data(self) -> dict[str, Any]:
        """The session as a scenario: the loaded one with every change as a timed event
        (``formationlab run`` of it reproduces the session's trajectory)."""
        data = self._base.scenario.resolved()
        data["law"].pop("P", None)
        failures = [e for e in data["events"] if e.get("set") is None]
        data["events"] = [{"at": e["at"], "set": dict(e["set"])} for e in self._events]
        data["events"] = sorted([*failures, *data["events"]], key=lambda e: e["at"])
        return data

    def pin(self, label: str | None = None) -> Pin:
        """Keep the run so far for comparison (the oldest pin goes beyond :data:`MAX_PINS`)."""
        if self._carry.tick == 0:  # nothing run yet
            raise ConfigError("pin", "nothing run yet", "at least one advance() first")
        self._settle()
        n = self._rows.n  # the running metrics' formation error by row: the log is not read
        pin = Pin(label or f"run {len(self.pins) + 1}", self._rows.t[:n].copy(),
                  self._running.acc.e[0, :n].copy())  # fmt: skip
        self.pins = [*self.pins, pin][-MAX_PINS:]
        return pin


class _Rows:
    """What a session keeps of each row logged so far, in buffers that double as they fill:
    its time, physics step, frame heading (the running metrics read them by row) and the
    reference's distance travelled by then (:func:`~formationlab.metrics.reference_distance`,
    summed row by row as the whole run's cumulative sum sums it: the same bits). 32 bytes a
    row; the frame rows themselves (72) are the frame table's at those steps."""

    def __init__(self, capacity: int):
        self.n = 0
        self.t = np.empty(capacity)
        self.steps = np.empty(capacity, dtype=np.int64)
        self.psi = np.empty((1, capacity))  # (frame tables, rows): the session has one
        self.path = np.empty(capacity)
        self._speed = np.nan  # the reference's speed at the last row

    def extend(self, t: np.ndarray, steps: np.ndarray, table: np.ndarray) -> None:
        """Keep rows at times ``t`` and physics ``steps`` of the run on frame ``table``."""
        end = self.n + len(t)
        if end > len(self.t):
            size = max(end, 2 * len(self.t))
            self.t = np.resize(self.t, size)
            self.steps = np.resize(self.steps, size)
            self.psi = np.resize(self.psi, (1, size))
            self.path = np.resize(self.path, size)
        self._speed = _keep_rows(t, steps, table, self.n, self._speed, self.t, self.steps,
                                 self.psi[0], self.path)  # fmt: skip
        self.n = end


@nb.njit(cache=True, error_model="numpy")
def _keep_rows(t, steps, table, n, speed, out_t, out_steps, out_psi, out_path):
    """Rows ``n …`` of a session's kept rows (see _Rows) from a chunk's times and steps on
    frame ``table`` (read at the last row past its end, as the kernels read it); ``speed``
    is the reference's speed at row ``n − 1``. Returns the speed at the chunk's last row.
    The distance is :func:`~formationlab.metrics.reference_distance`'s trapezoid sum, each
    row's step computed as there and added in order: the whole run's cumulative sum, bit for
    bit (one pass, not a dozen NumPy calls a chunk: 40 ns a row)."""
    last = table.shape[0] - 1
    for k in range(t.shape[0]):
        row = min(steps[k], last)
        now = math.hypot(table[row, _VX], table[row, _VY])
        r = n + k
        out_t[r] = t[k]
        out_steps[r] = steps[k]
        out_psi[r] = table[row, _PSI]
        out_path[r] = (
            0.0 if r == 0 else out_path[r - 1] + 0.5 * (now + speed) * (t[k] - out_t[r - 1])
        )
        speed = now
    return speed


@dataclass(frozen=True)
class _Segment:
    """The kernel inputs in force from control tick ``tick`` (physics step ``step``) on, and
    the measurement ring slots they need (what :meth:`Session._run_again` runs through)."""

    tick: int
    step: int
    inputs: Any
    need: int


@dataclass(frozen=True)
class _Mark:
    """Where a session's run stood (a copy of its carry) and the inputs in force from there."""

    carry: EngineCarry
    inputs: Any


def _with_depth(carry: EngineCarry, depth: int) -> EngineCarry:
    """A copy of ``carry`` whose measurement ring has ``depth`` slots, holding what the old
    ring held of the last ``min(old, new)`` physics steps (slot ``step % depth``)."""
    old = carry.history
    ring = np.zeros((old.shape[0], depth, *old.shape[2:]))
    for step in range(max(0, carry.step - min(old.shape[1], depth) + 1), carry.step + 1):
        ring[:, step % depth] = old[:, step % old.shape[1]]
    return EngineCarry(carry.tick, carry.step, carry.state.copy(), carry.law_state.copy(), ring,
                       carry.recv_h.copy(), carry.recv_v.copy(), carry.status.copy(),
                       carry.fire_time.copy())  # fmt: skip


@dataclass(frozen=True)
class Control:
    """One parameter a user can change: its dotted path, kind (``number``, ``choice`` or
    ``bool``), current value, the choices or lower bound, its documentation, and whether a
    change acts on the running simulation (``live``) or restarts it.

    Examples
    --------
    >>> s = Session("line-forward")
    >>> kg = next(c for c in controls(s.scenario) if c.path == "law.kg")
    >>> kg.kind, kg.value, kg.live, kg.minimum, kg.exclusive_minimum  # k_G > 0, changed live
    ('number', 1.0, True, 0.0, True)
    >>> next(c for c in controls(s.scenario) if c.path == "law.name").choices
    ('coupled', 'passivity', 'saturated')
    """

    path: str
    kind: str
    value: Any
    doc: str
    live: bool
    choices: tuple[Any, ...] = ()
    minimum: float | None = None
    exclusive_minimum: bool = False


#: The scenario sections whose fields are offered as controls (generated from the schema).
CONTROL_SECTIONS = ("formation", "motion", "comms", "noise", "limits", "integration", "metrics")


def controls(scenario: Scenario) -> list[Control]:
    """The controls of ``scenario``, generated from the schema and the registries: the law and
    its declared gains, the robot model and its parameters, and the scalar fields of
    :data:`CONTROL_SECTIONS` — never a hand-written list per law.

    Examples
    --------
    >>> from formationlab.catalogue import get_scenario
    >>> paths = [c.path for c in controls(get_scenario("door-crossing"))]
    >>> [p for p in paths if p.startswith("law.")]
    ['law.name', 'law.feedforward', 'law.kg', 'law.dg', 'law.kf', 'law.df']
    """
    from formationlab.formations import shape_names
    from formationlab.laws import get_law, law_names
    from formationlab.models import get_model, model_names

    out = [
        Control("law.name", "choice", scenario.law.name, "the control law", False,
                tuple(law_names())),
        Control("law.feedforward", "bool", scenario.law.feedforward,
                "add ḧ^d and damp the error velocity", True),
    ]  # fmt: skip
    gains = scenario.law.gains()
    for spec in get_law(scenario.law.name).gains:
        value = gains[spec.name]
        if isinstance(value, np.ndarray):
            continue  # a full 2×2 matrix is edited in the YAML, not with a slider
        bound = _GAIN_BOUNDS[spec.require]
        out.append(Control(f"law.{spec.name}", "number", float(value), spec.doc, True, (),
                           *bound))  # fmt: skip
    out.append(Control("model.name", "choice", scenario.model.name, "the robot model", False,
                       tuple(model_names())))  # fmt: skip
    params = scenario.model.params()
    for key, info in get_model(scenario.model.name).params.model_fields.items():
        out += _field_controls(f"model.{key}", info, getattr(params, key))
    for section in CONTROL_SECTIONS:
        model = getattr(scenario, section)
        for key, info in type(model).model_fields.items():
            path = f"{section}.{key}"
            if path == "formation.shape":
                out.append(Control(path, "choice", model.shape, info.description or "", True,
                                   tuple(shape_names())))  # fmt: skip
                continue
            out += _field_controls(path, info, getattr(model, key))
    return out


_GAIN_BOUNDS = {
    "pd": (0.0, True), "positive": (0.0, True), "psd": (0.0, False),
    "nonnegative": (0.0, False), "hurwitz": (None, False),
}  # fmt: skip


def _field_controls(path: str, info: Any, value: Any) -> list[Control]:
    """A control for one scalar schema field (nothing for lists, tuples, mappings)."""
    import typing

    live = event_field_error(path, 1) is None
    doc = info.description or ""
    annotation, metadata = info.annotation, list(info.metadata)
    if typing.get_origin(annotation) is typing.Literal:
        return [Control(path, "choice", value, doc, live, typing.get_args(annotation))]
    options = [a for a in typing.get_args(annotation) if a is not type(None)] or [annotation]
    base = options[0] if len(options) == 1 else annotation
    if typing.get_origin(base) is typing.Annotated:  # an optional number with its own bounds
        base, *inner = typing.get_args(base)
        metadata += [m for field in inner for m in getattr(field, "metadata", [field])]
    if base is bool:
        return [Control(path, "bool", value, doc, live)]
    if base not in (int, float):
        return []
    minimum, exclusive = None, False
    for meta in metadata:
        if getattr(meta, "gt", None) is not None:
            minimum, exclusive = float(meta.gt), True
        elif getattr(meta, "ge", None) is not None:
            minimum, exclusive = float(meta.ge), False
    return [Control(path, "number", value, doc, live, (), minimum, exclusive)]
