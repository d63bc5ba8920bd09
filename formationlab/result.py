"""Results of a simulation: the logged arrays of one team, their metrics and their files.

:class:`SimulationResult` holds what the engine logged for one team plus the resolved
scenario; :meth:`SimulationResult.save` writes the public files (the README's "Files of a
run") into a directory and :meth:`SimulationResult.load` reads them back:
``SimulationResult.load(d) == r`` after ``r.save(d)``, and the loaded result's metrics are
those of ``metrics.json``.
:class:`BatchResult` is a sequence of them (one per team of a batch).

Files written by ``save(DIR)`` (names and columns are a public interface):

``trajectory.parquet``
    Long format, one row per robot per logged sample, ordered by ``t`` then ``robot``, columns
    :data:`TRAJECTORY_COLUMNS` (``robot`` int32 1-based, the rest float64), then, for a run
    with a world, :data:`CLEARANCE_COLUMN` (float64: the signed distance from the robot's disc
    to the nearest wall or obstacle, negative inside one). Zstd level 3, no
    timestamps: the same data give a byte-identical file. The rest of the result is stored as
    JSON under the key ``formationlab`` of the file's key-value schema metadata::

        {"format": "formationlab.trajectory", "version": 1, "n_robots": N, "n_rows": rows,
         "frame_columns": [...], "frame": [[...9 floats...] per row], "radius": [N floats],
         "edges": [[i, j], ...]  (1-based robots, like the robot column),
         "diverged": bool, "diverged_at": float | null, "switch_times": [float | null, ...],
         "event_times": [float | null, ...]}  (the key may be absent: no events)

    Floats are written with Python's shortest round-trip repr (exact); NaN and infinities,
    which JSON cannot hold, as the strings ``"nan"``, ``"inf"``, ``"-inf"``.
``metrics.json``
    ``{"robots": [...], "team": {...}}`` (:meth:`SimulationResult.metrics`), indent 2, sorted
    keys, NaN/inf written as ``null``, trailing newline.
``scenario.yaml``
    ``yaml.safe_dump(scenario, sort_keys=False)``.
``world.json``
    The world and plan (``world``), only when it is not None; indent 2, non-finite as ``null``.
    An auto-planned run (``motion.autoplan``) adds ``autoplan``: the planner's route, switches,
    reasons and expected clearances (:class:`formationlab.autoplan.PlanReport`).

The folder is written as one transaction (:class:`formationlab.rundir.RunDir`): checked and
locked first, staged inside the folder, swapped in at the end; a failure leaves the previous
files. A folder written before the clearance column existed is loaded with its clearances
recomputed from the scenario's world.
"""

from __future__ import annotations

import copy
import json
import math
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, overload

import numpy as np
import yaml

if TYPE_CHECKING:
    import pyarrow as pa

from formationlab.compiled import Thresholds
from formationlab.errors import ConfigError, UnknownNameError
from formationlab.layout import LOG_BODY
from formationlab.metrics import (
    FRAME_COLUMNS,
    LOG_COLUMNS,
    has_nonfinite,
    robot_metrics,
    team_metrics,
)

__all__ = [
    "CLEARANCE_COLUMN",
    "FRAME_COLUMNS",
    "LOG_COLUMNS",
    "METADATA_KEY",
    "METRICS_FILE",
    "SCENARIO_FILE",
    "TRAJECTORY_COLUMNS",
    "TRAJECTORY_FILE",
    "WORLD_FILE",
    "BatchResult",
    "SimulationResult",
    "run_team_metrics",
    "saturated_rows",
]

TRAJECTORY_FILE = "trajectory.parquet"
METRICS_FILE = "metrics.json"
SCENARIO_FILE = "scenario.yaml"
WORLD_FILE = "world.json"

#: Columns of ``trajectory.parquet``, in order.
TRAJECTORY_COLUMNS: tuple[str, ...] = ("t", "robot", *LOG_COLUMNS)

#: Optional last column of ``trajectory.parquet``: the world clearance of each robot and row.
CLEARANCE_COLUMN = "clearance"

#: Key of the parquet schema metadata holding the non-tabular part of a result.
METADATA_KEY = "formationlab"
_FORMAT = "formationlab.trajectory"
_VERSION = 1

# Long rows per parquet row group: bounds the memory of writing a large team.
_ROW_GROUP = 1 << 20
_COMPRESSION = "zstd"
_COMPRESSION_LEVEL = 3


# --------------------------------------------------------------------------- JSON helpers


def _encode_float(value: float) -> float | str:
    if math.isfinite(value):
        return value
    return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")


def _decode_float(value: float | str | None) -> float | None:
    return None if value is None else float(value)


def _encode_floats(values: np.ndarray) -> Any:
    """Nested lists of floats with non-finite values spelled as strings."""
    if values.ndim == 0:
        return _encode_float(float(values))
    if np.all(np.isfinite(values)):
        return values.tolist()
    return [_encode_floats(v) for v in values]


def _to_json(value: Any) -> Any:
    """Plain JSON data: numpy scalars and arrays unwrapped, non-finite floats as None."""
    if isinstance(value, dict):
        return {str(k): _to_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_to_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return _to_json(value.tolist())
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def _json_text(value: Any, sort_keys: bool) -> str:
    return json.dumps(_to_json(value), indent=2, sort_keys=sort_keys, allow_nan=False) + "\n"


# --------------------------------------------------------------------------- array checks


def _float_array(name: str, value: Any, ndim: int) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.ndim != ndim:
        raise ConfigError(name, array.shape, f"a {ndim}-D float array")
    return array


def _same_array(a: np.ndarray | None, b: np.ndarray | None) -> bool:
    """Same dtype, shape and values: exact (no tolerance, the sign of zeros counts), NaN equal
    to NaN whatever its payload."""
    if a is None or b is None:
        return a is b
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if not np.issubdtype(a.dtype, np.floating):
        return bool(np.array_equal(a, b))
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    if not np.array_equal(nan_a, nan_b):
        return False
    keep = ~nan_a
    return bool(
        np.array_equal(a[keep], b[keep])
        and np.array_equal(np.signbit(a[keep]), np.signbit(b[keep]))
    )


def _same_data(a: Any, b: Any) -> bool:
    """Plain data equal, with NaN equal to NaN (``nan != nan`` in Python)."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return list(a) == list(b) and all(_same_data(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return (
            type(a) is type(b)
            and len(a) == len(b)
            and all(_same_data(x, y) for x, y in zip(a, b, strict=True))
        )
    return type(a) is type(b) and a == b


#: The log's body columns x, y, theta, v, omega.
BODY = slice(LOG_BODY, LOG_BODY + 5)

# --------------------------------------------------------------------------- result


@dataclass(eq=False, repr=False)
class SimulationResult:
    """What the engine logged for one team, with the resolved scenario.

    Parameters
    ----------
    t : numpy.ndarray
        ``(rows,)`` seconds of the logged control ticks (rows >= 1).
    log : numpy.ndarray
        ``(rows, N, 19)`` with the columns :data:`LOG_COLUMNS`.
    frame : numpy.ndarray
        ``(rows, 9)`` formation frame with the columns :data:`FRAME_COLUMNS`.
    radius : numpy.ndarray
        ``(N,)`` robot disc radii in metres.
    edges : numpy.ndarray
        ``(E, 2)`` 0-based robot pairs of the topology (stored as int64).
    diverged : bool
        The engine stopped the team (its rows end at ``diverged_at``).
    diverged_at : float or None
        When it stopped.
    switch_times : list of float or None
        Firing time of each planned formation switch, None for one that never fired.
    scenario : dict
        The fully resolved scenario as plain YAML-able data.
    world : dict or None
        GeoJSON-style world and plan, written as ``world.json``; kept as plain JSON data
        (tuples become lists, non-finite numbers None, as in the file).
    clearance : numpy.ndarray or None
        ``(rows, N)`` robot-disc-to-world clearances (the ``clearance`` column of the file).
    event_times : list of float or None
        The time each of the scenario's timed events (in time order) acted, None for one that
        did not (past the end, or after the team diverged).

    Notes
    -----
    Equality compares every field: arrays exactly (dtype, shape, values and the sign of
    zeros; NaN equals NaN), plain data with NaN equal to NaN. It holds for a round trip,
    ``SimulationResult.load(r.save(d)) == r``.

    Examples
    --------
    >>> log = np.zeros((3, 2, 19)); log[:, 1, 0] = 2.0
    >>> r = SimulationResult(t=np.linspace(0.0, 1.0, 3), log=log, frame=np.zeros((3, 9)),
    ...     radius=np.full(2, 0.25), edges=np.array([[0, 1]]), diverged=False,
    ...     diverged_at=None, switch_times=[], scenario={"seed": 1})
    >>> r.n_robots, r.n_rows, r.duration, r.column("x")[0].tolist()
    (2, 3, 1.0, [0.0, 2.0])
    >>> r.metrics()["team"]["min_separation_m"]
    1.5
    """

    t: np.ndarray
    log: np.ndarray
    frame: np.ndarray
    radius: np.ndarray
    edges: np.ndarray
    diverged: bool
    diverged_at: float | None
    switch_times: list[float | None]
    scenario: dict[str, Any]
    world: dict[str, Any] | None = None
    clearance: np.ndarray | None = None
    event_times: list[float | None] = field(default_factory=list)
    # metrics per (band, threshold): a run's files, report and summary table all need them
    _metrics: dict[tuple[float, float], dict[str, Any]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        self.log = _float_array("log", self.log, 3)
        rows, n = self.log.shape[:2]
        if rows < 1 or n < 1 or self.log.shape[2] != len(LOG_COLUMNS):
            raise ConfigError(
                "log", self.log.shape, f"an array of shape (rows>=1, N>=1, {len(LOG_COLUMNS)})"
            )
        self.t = _float_array("t", self.t, 1)
        if self.t.shape != (rows,):
            raise ConfigError("t", self.t.shape, f"shape ({rows},) like the log's rows")
        self.frame = _float_array("frame", self.frame, 2)
        if self.frame.shape != (rows, len(FRAME_COLUMNS)):
            raise ConfigError("frame", self.frame.shape, f"shape ({rows}, {len(FRAME_COLUMNS)})")
        self.radius = _float_array("radius", self.radius, 1)
        if self.radius.shape != (n,):
            raise ConfigError("radius", self.radius.shape, f"shape ({n},), one radius per robot")
        self.edges = self._checked_edges(self.edges, n)
        if self.clearance is not None:
            self.clearance = _float_array("clearance", self.clearance, 2)
            if self.clearance.shape != (rows, n):
                raise ConfigError("clearance", self.clearance.shape, f"shape ({rows}, {n})")
        self.diverged = bool(self.diverged)
        self.diverged_at = None if self.diverged_at is None else float(self.diverged_at)
        self.switch_times = [None if s is None else float(s) for s in self.switch_times]
        self.event_times = [None if s is None else float(s) for s in self.event_times]
        if not isinstance(self.scenario, dict):
            raise ConfigError("scenario", type(self.scenario).__name__, "a dict of plain data")
        if self.world is not None:
            if not isinstance(self.world, dict):
                raise ConfigError("world", type(self.world).__name__, "a dict of plain data")
            self.world = _to_json(self.world)
            report = (self.scenario.get("motion") or {}).get("autoplan")
            if report is not None and "autoplan" not in self.world:
                # an auto-planned run: the planner's report next to the plan (docs/planning.md)
                self.world["autoplan"] = _to_json(report)

    @staticmethod
    def _checked_edges(edges: Any, n: int) -> np.ndarray:
        array = np.asarray(edges)
        if array.size == 0:
            return np.zeros((0, 2), dtype=np.int64)
        if (
            array.ndim != 2
            or array.shape[1] != 2
            or not np.issubdtype(array.dtype, np.integer)
            or array.min() < 0
            or array.max() >= n
        ):
            raise ConfigError("edges", array.tolist(), f"integer pairs (E, 2) of robots 0..{n - 1}")
        return array.astype(np.int64, copy=False)

    # ----------------------------------------------------------------------- views

    @property
    def n_robots(self) -> int:
        """Number of robots N."""
        return int(self.log.shape[1])

    @property
    def n_rows(self) -> int:
        """Number of logged rows."""
        return int(self.log.shape[0])

    @property
    def duration(self) -> float:
        """Logged time span ``t[-1] − t[0]`` in seconds (shorter than planned if diverged)."""
        return float(self.t[-1] - self.t[0])

    def column(self, name: str) -> np.ndarray:
        """A ``(rows, N)`` view of one log column.

        Parameters
        ----------
        name : str
            One of :data:`LOG_COLUMNS`.

        Returns
        -------
        numpy.ndarray
            A view (no copy) into the log.

        Raises
        ------
        UnknownNameError
            For a name that is not a log column (with a "did you mean").
        """
        try:
            index = LOG_COLUMNS.index(name)
        except ValueError:
            raise UnknownNameError("column", name, LOG_COLUMNS) from None
        return self.log[:, :, index]

    def plot(self, kind: str = "trajectories", **kwargs: Any):
        """A matplotlib Figure of this run: ``trajectories``, ``errors``, ``heading_speed`` or
        ``inputs`` (see :mod:`formationlab.viz.plots`)."""
        from formationlab.viz.plots import plot

        return plot(self, kind, **kwargs)

    @property
    def thresholds(self) -> Thresholds:
        """The run's own thresholds: its scenario's ``metrics`` section (defaults if absent)."""
        given = self.scenario.get("metrics") or {}
        default = Thresholds()
        return Thresholds(
            settle_band=float(given.get("settle_band", default.settle_band)),
            stable_threshold=float(given.get("stable_threshold", default.stable_threshold)),
            divergence_threshold=float(
                given.get("divergence_threshold", default.divergence_threshold)
            ),
        )

    def saturated(self) -> np.ndarray | None:
        """``(rows, N)`` True where a robot's logged command sat on an actuator limit, by its
        robot model's ``saturation`` (recomputed from the log, so a loaded run says the same);
        None when the model cannot tell or the scenario does not name the robots."""
        from formationlab.models import get_model
        from formationlab.scenario import Limits, Robot, RobotModelSection

        sc = self.scenario
        robots = sc.get("robots")
        if not isinstance(robots, list) or len(robots) != self.n_robots:
            return None
        section = RobotModelSection.model_validate(sc.get("model") or {})
        model = get_model(section.name)
        if model.saturation is None:
            return None
        par = model.pack(
            [Robot.model_validate(r) for r in robots],
            section.params(),
            Limits.model_validate(sc.get("limits") or {}),
        )
        cut = saturated_rows(model, par, self.log)
        # a timed event that changed the limits (or the robots' parameters) judges the rows
        # from its tick on by the parameters then in force
        for fired, later in self._changed_parameters():
            rows = self.t >= fired
            cut[rows] = saturated_rows(model, later, self.log[rows])
        return cut

    def _changed_parameters(self) -> list[tuple[float, np.ndarray]]:
        """``(time it acted, packed robot parameters from then on)`` of each timed event that
        set a limit, a model or a robot parameter and acted, in time order."""
        events = self.scenario.get("events") or []
        order = sorted(range(len(events)), key=lambda k: (events[k]["at"], k))
        sets = [k for k in order if events[k].get("set") is not None]
        touched = ("limits.", "model.", "robots.")
        if not any(p.startswith(touched) for k in sets for p in events[k]["set"]):
            return []
        from formationlab.scenario import parse_scenario

        acted = dict(zip(order, self.event_times, strict=False))  # in time order, as `order`
        data = {**self.scenario, "law": dict(self.scenario["law"])}
        data["law"].pop("P", None)  # derived from the gains, which the events may change
        segments = parse_scenario(data).compile().segments  # the set events, in time order
        return [(acted[k], team.robot_par) for k, (_, team) in zip(sets, segments, strict=True)
                if acted.get(k) is not None]  # fmt: skip

    def metrics(self, band: float | None = None, threshold: float | None = None) -> dict[str, Any]:
        """Team and per-robot metrics (:mod:`formationlab.metrics`).

        Parameters
        ----------
        band : float, optional
            Settling band in metres (default: the run's ``thresholds.settle_band``).
        threshold : float, optional
            Divergence threshold of the stable distance in metres (default: the run's
            ``thresholds.stable_threshold``).

        Returns
        -------
        dict
            ``{"team": team_metrics(...), "robots": robot_metrics(...)}``, each with
            ``saturated_fraction``: the share of logged ticks whose command an actuator limit
            cut, by the limits in force at that tick (a timed event that changes them counts
            from its tick on; None when the robot model cannot tell); with robot failures or
            joins also
            ``"failures"``: :func:`formationlab.failures.failure_report`.
        """
        own = self.thresholds
        band = own.settle_band if band is None else band
        threshold = own.stable_threshold if threshold is None else threshold
        key = (float(band), float(threshold))
        if key not in self._metrics:
            robots = robot_metrics(self.t, self.log, self.frame, band=band)
            saturated = self.saturated()
            for k, row in enumerate(robots):
                row["saturated_fraction"] = (
                    None if saturated is None else float(saturated[:, k].mean())
                )
            # the saturated rows once for both (with timed events they compile the scenario)
            team = run_team_metrics(self, saturated, band=band, threshold=threshold)
            self._metrics[key] = {"team": team, "robots": robots}
            if any(ev.get("set") is None for ev in self.scenario.get("events") or []):
                from formationlab.failures import failure_report

                self._metrics[key]["failures"] = failure_report(self)
        return copy.deepcopy(self._metrics[key])

    def team_metrics(
        self, band: float | None = None, threshold: float | None = None
    ) -> dict[str, Any]:
        """Team metrics only (:func:`formationlab.metrics.team_metrics`); see :meth:`metrics`."""
        own = self.thresholds
        return run_team_metrics(
            self,
            self.saturated(),
            band=own.settle_band if band is None else band,
            threshold=own.stable_threshold if threshold is None else threshold,
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, SimulationResult):
            return NotImplemented
        arrays = ("t", "log", "frame", "radius", "edges", "clearance")
        plain = ("diverged", "diverged_at", "switch_times", "event_times", "scenario", "world")
        return all(_same_array(getattr(self, k), getattr(other, k)) for k in arrays) and all(
            _same_data(getattr(self, k), getattr(other, k)) for k in plain
        )

    __hash__ = None  # type: ignore[assignment]  # mutable arrays inside

    def __repr__(self) -> str:
        return (
            f"SimulationResult(n_robots={self.n_robots}, n_rows={self.n_rows}, "
            f"duration={self.duration!r}, diverged={self.diverged})"
        )

    # ----------------------------------------------------------------------- files

    def save(
        self,
        directory: str | os.PathLike[str],
        *,
        band: float | None = None,
        threshold: float | None = None,
    ) -> Path:
        """Write the result's files (module docstring) into ``directory``, all or nothing.

        The folder is a :class:`~formationlab.rundir.RunDir` transaction: created if needed
        and locked, the files staged inside it and then swapped in, so a failure leaves the
        previous files as they were. Files formationlab writes that this result does not (a
        stale ``world.json``, the report and plots of an earlier run) are removed; other files
        are kept.

        Parameters
        ----------
        directory : path-like
            Output directory.
        band, threshold : float, optional
            Passed to :meth:`metrics` for ``metrics.json`` (default: the run's thresholds).

        Returns
        -------
        pathlib.Path
            The (absolute) output directory.
        """
        from formationlab.rundir import RunDir

        metrics = self.metrics(band=band, threshold=threshold)
        with RunDir(directory) as out:
            self.write_files(out.path, metrics=metrics)
        return out.target

    def write_files(
        self,
        directory: str | os.PathLike[str],
        *,
        band: float | None = None,
        threshold: float | None = None,
        metrics: dict[str, Any] | None = None,
    ) -> None:
        """Write the result's files into an existing folder as they are, no transaction (for a
        :class:`~formationlab.rundir.RunDir` that also holds plots and a report)."""
        root = Path(directory)
        if metrics is None:
            metrics = self.metrics(band=band, threshold=threshold)
        _write_trajectory(self, root / TRAJECTORY_FILE)
        _write_scenario(self.scenario, root / SCENARIO_FILE)
        if self.world is not None:
            _write_world(self.world, root / WORLD_FILE)
        _write_metrics(metrics, root / METRICS_FILE)

    def trajectory_table(self, every: int = 1) -> pa.Table:
        """The rows of ``trajectory.parquet`` — every ``every``-th logged row (rows 0, K, 2K,
        …) — as a pyarrow Table with the file's columns and types, without its metadata.

        Parameters
        ----------
        every : int
            Keep one logged row in ``every`` (≥ 1).

        Returns
        -------
        pyarrow.Table
            One row per robot per kept sample, ordered by ``t`` then ``robot``.

        Examples
        --------
        >>> from formationlab.simulation import simulate
        >>> res = simulate("line-forward", integration__duration=1.0)
        >>> table = res.trajectory_table(every=10)
        >>> table.column_names[:4], table.num_rows == len(res.t[::10]) * res.n_robots
        (['t', 'robot', 'x', 'y'], True)
        """
        import pyarrow as pa  # lazy: pyarrow adds 0.1 s to start-up

        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ConfigError("every", every, "a whole number ≥ 1")
        columns = _trajectory_arrays(self, slice(None, None, every))
        return pa.Table.from_arrays(
            [pa.array(c) for c in columns], schema=pa.schema(_trajectory_fields(self))
        )

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> SimulationResult:
        """Read a result saved by :meth:`save` (equal to the saved one, see the class).

        Parameters
        ----------
        directory : path-like
            A directory holding ``trajectory.parquet`` and ``scenario.yaml`` (and optionally
            ``world.json``).

        Returns
        -------
        SimulationResult
        """
        root = Path(directory)
        for name in (TRAJECTORY_FILE, SCENARIO_FILE):
            if not (root / name).is_file():
                raise ConfigError("directory", str(directory), f"a result directory with {name}")
        fields = _read_trajectory(root / TRAJECTORY_FILE)
        scenario = yaml.safe_load((root / SCENARIO_FILE).read_text(encoding="utf-8"))
        world_path = root / WORLD_FILE
        world = json.loads(world_path.read_text(encoding="utf-8")) if world_path.is_file() else None
        scenario = {} if scenario is None else scenario
        if fields["clearance"] is None and world is not None:
            fields["clearance"] = _recompute_clearance(scenario, fields["log"], fields["radius"])
        return cls(**fields, scenario=scenario, world=world)


# --------------------------------------------------------------------------- writers


def saturated_rows(model: Any, par: np.ndarray, log: np.ndarray) -> np.ndarray:
    """``(rows, N)`` True where a robot's logged command sat on an actuator limit: ``model``'s
    ``saturation`` on its packed parameters ``par`` and the log's body state, F, τ and ν.

    Examples
    --------
    >>> import formationlab as fl
    >>> sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> run, team = fl.simulate(sc), sc.compile()
    >>> cut = saturated_rows(team.model, team.robot_par, run.log)
    >>> cut.shape, bool(np.array_equal(cut, run.saturated()))
    ((101, 5), True)
    """
    nu = log[:, :, LOG_COLUMNS.index("nu_x") : LOG_COLUMNS.index("nu_y") + 1]
    F, tau = log[:, :, LOG_COLUMNS.index("F")], log[:, :, LOG_COLUMNS.index("tau")]
    return np.asarray(model.saturation(par, log[:, :, BODY], F, tau, nu=nu), dtype=bool)


def run_team_metrics(
    run: Any, saturated: np.ndarray | None, band: float, threshold: float
) -> dict[str, Any]:
    """The team metrics of a run's arrays (``t, log, frame, radius, edges, diverged,
    diverged_at, clearance``: a :class:`SimulationResult` or a sweep's
    :class:`~formationlab.simulation.TeamRun`), with ``saturated_fraction`` from the
    ``saturated`` rows (None: the model cannot tell) — the one definition both use.

    Examples
    --------
    >>> import formationlab as fl
    >>> run = fl.simulate("line-forward", integration__duration=1.0)
    >>> team = run_team_metrics(run, run.saturated(), band=0.05, threshold=1.0)
    >>> team == run.team_metrics(), team["saturated_fraction"]
    (True, 0.0)
    """
    team = team_metrics(
        run.t,
        run.log,
        run.frame,
        run.radius,
        run.edges,
        diverged=run.diverged,
        diverged_at=run.diverged_at,
        clearance=run.clearance,
        band=band,
        threshold=threshold,
    )
    team["saturated_fraction"] = None if saturated is None else float(saturated.mean())
    return team


def _trajectory_schema(result: SimulationResult) -> pa.Schema:
    import pyarrow as pa  # lazy: pyarrow adds 0.1 s to start-up

    meta = {
        "format": _FORMAT,
        "version": _VERSION,
        "n_robots": result.n_robots,
        "n_rows": result.n_rows,
        "frame_columns": list(FRAME_COLUMNS),
        "frame": _encode_floats(result.frame),
        "radius": _encode_floats(result.radius),
        "edges": (result.edges + 1).tolist(),
        "diverged": result.diverged,
        "diverged_at": None if result.diverged_at is None else _encode_float(result.diverged_at),
        "switch_times": [None if s is None else _encode_float(s) for s in result.switch_times],
        "event_times": [None if s is None else _encode_float(s) for s in result.event_times],
    }
    text = json.dumps(meta, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return pa.schema(_trajectory_fields(result), metadata={METADATA_KEY: text})


def _trajectory_fields(result: SimulationResult) -> list[pa.Field]:
    """The columns of ``trajectory.parquet`` for this result: :data:`TRAJECTORY_COLUMNS`, then
    :data:`CLEARANCE_COLUMN` when the run has a world."""
    import pyarrow as pa  # lazy: pyarrow adds 0.1 s to start-up

    fields = [pa.field("t", pa.float64(), nullable=False), pa.field("robot", pa.int32(), False)]
    fields += [pa.field(name, pa.float64(), nullable=False) for name in LOG_COLUMNS]
    if result.clearance is not None:
        fields.append(pa.field(CLEARANCE_COLUMN, pa.float64(), nullable=False))
    return fields


def _trajectory_arrays(result: SimulationResult, rows: slice) -> list[np.ndarray]:
    """The long-format columns of the logged rows ``rows`` (one entry per row and robot, ordered
    by ``t`` then ``robot``), in the order of :func:`_trajectory_fields`."""
    t, block = result.t[rows], result.log[rows]
    count, n = block.shape[0], result.n_robots
    robot = np.arange(1, n + 1, dtype=np.int32)
    columns = [np.repeat(t, n), np.tile(robot, count)]
    columns += [np.ascontiguousarray(block[:, :, k]).reshape(-1) for k in range(block.shape[2])]
    if result.clearance is not None:
        columns.append(np.ascontiguousarray(result.clearance[rows]).reshape(-1))
    return columns


def _write_trajectory(result: SimulationResult, path: Path) -> None:
    import pyarrow as pa  # lazy: pyarrow adds 0.1 s to start-up
    import pyarrow.parquet as pq

    schema = _trajectory_schema(result)
    rows, n = result.n_rows, result.n_robots
    step = max(1, _ROW_GROUP // n)
    with pq.ParquetWriter(
        path,
        schema,
        compression=_COMPRESSION,
        compression_level=_COMPRESSION_LEVEL,
        version="2.6",
        use_dictionary=["robot"],
        write_statistics=True,
    ) as writer:
        for start in range(0, rows, step):
            columns = _trajectory_arrays(result, slice(start, start + step))
            table = pa.Table.from_arrays([pa.array(c) for c in columns], schema=schema)
            writer.write_table(table, row_group_size=len(columns[0]))


def _write_metrics(metrics: dict[str, Any], path: Path) -> None:
    path.write_text(_json_text(metrics, sort_keys=True), encoding="utf-8")


def _write_scenario(scenario: dict[str, Any], path: Path) -> None:
    path.write_text(yaml.safe_dump(scenario, sort_keys=False), encoding="utf-8")


def _write_world(world: dict[str, Any], path: Path) -> None:
    path.write_text(_json_text(world, sort_keys=False), encoding="utf-8")


def _read_trajectory(path: Path) -> dict[str, Any]:
    import pyarrow.parquet as pq

    table = pq.read_table(path)
    names = tuple(table.column_names)
    if names not in (TRAJECTORY_COLUMNS, (*TRAJECTORY_COLUMNS, CLEARANCE_COLUMN)):
        raise ConfigError(
            str(path),
            table.column_names,
            f"the columns {', '.join(TRAJECTORY_COLUMNS)} (and optionally {CLEARANCE_COLUMN})",
        )
    raw = (table.schema.metadata or {}).get(METADATA_KEY.encode())
    if raw is None:
        raise ConfigError(str(path), "no metadata", f"schema metadata under {METADATA_KEY!r}")
    meta = json.loads(raw)
    if meta.get("format") != _FORMAT or meta.get("version") != _VERSION:
        raise ConfigError(str(path), meta.get("version"), f"{_FORMAT} version {_VERSION}")
    n, rows = int(meta["n_robots"]), int(meta["n_rows"])
    if table.num_rows != n * rows:
        raise ConfigError(str(path), table.num_rows, f"{n} robots x {rows} rows")
    robot = table.column("robot").to_numpy().reshape(rows, n)
    if not np.array_equal(robot, np.broadcast_to(np.arange(1, n + 1), (rows, n))):
        raise ConfigError(str(path), "robot column", "rows ordered by t then robot 1..N")
    log = np.empty((rows, n, len(LOG_COLUMNS)))
    for k, name in enumerate(LOG_COLUMNS):
        log[:, :, k] = table.column(name).to_numpy().reshape(rows, n)
    t = np.ascontiguousarray(table.column("t").to_numpy().reshape(rows, n)[:, 0])
    edges = np.asarray(meta["edges"], dtype=np.int64).reshape(-1, 2) - 1
    gap = None
    if CLEARANCE_COLUMN in names:
        gap = np.ascontiguousarray(table.column(CLEARANCE_COLUMN).to_numpy().reshape(rows, n))
    return {
        "t": t,
        "log": log,
        "frame": _decode_array(meta["frame"]).reshape(rows, len(FRAME_COLUMNS)),
        "radius": _decode_array(meta["radius"]).reshape(n),
        "edges": edges,
        "diverged": bool(meta["diverged"]),
        "diverged_at": _decode_float(meta["diverged_at"]),
        "switch_times": [_decode_float(s) for s in meta["switch_times"]],
        "event_times": [_decode_float(s) for s in meta.get("event_times", [])],
        "clearance": gap,
    }


def _recompute_clearance(
    scenario: dict[str, Any], log: np.ndarray, radius: np.ndarray
) -> np.ndarray | None:
    """Clearances of a folder saved without them, from its scenario's world (None if its
    scenario is not a valid one, or has no world)."""
    from formationlab.scenario import parse_scenario
    from formationlab.world import clearance, compile_world

    try:
        geometry = compile_world(parse_scenario(scenario).world)
    except ConfigError:
        return None
    if geometry.empty:
        return None
    return np.asarray(clearance(geometry, log[:, :, BODY][:, :, :2], radius), dtype=np.float64)


def _decode_array(values: Any) -> np.ndarray:
    # numpy parses the strings "nan", "inf", "-inf" written for non-finite values.
    return np.asarray(values, dtype=np.float64)


# --------------------------------------------------------------------------- batches


class BatchResult(Sequence[SimulationResult]):
    """The results of a batch of teams, in batch order (a read-only sequence).

    Parameters
    ----------
    results : iterable of SimulationResult

    Examples
    --------
    >>> log = np.zeros((2, 1, 19))
    >>> one = SimulationResult(np.array([0.0, 1.0]), log, np.zeros((2, 9)), np.ones(1),
    ...     np.zeros((0, 2), int), False, None, [], {})
    >>> batch = BatchResult([one, one])
    >>> len(batch), batch.any_diverged, [row["index"] for row in batch.metrics_table()]
    (2, False, [0, 1])
    """

    def __init__(self, results: Iterable[SimulationResult]):
        self._results = tuple(results)
        for k, result in enumerate(self._results):
            if not isinstance(result, SimulationResult):
                raise ConfigError(f"results[{k}]", type(result).__name__, "a SimulationResult")

    def __len__(self) -> int:
        return len(self._results)

    @overload
    def __getitem__(self, index: int) -> SimulationResult: ...
    @overload
    def __getitem__(self, index: slice) -> BatchResult: ...
    def __getitem__(self, index: int | slice) -> SimulationResult | BatchResult:
        if isinstance(index, slice):
            return BatchResult(self._results[index])
        return self._results[index]

    def __iter__(self) -> Iterator[SimulationResult]:
        return iter(self._results)

    def __repr__(self) -> str:
        return f"BatchResult({len(self)} teams, any_diverged={self.any_diverged})"

    @property
    def any_diverged(self) -> bool:
        """Whether any team diverged (engine flag or non-finite logged values)."""
        return any(r.diverged or has_nonfinite(r.log) for r in self._results)

    def metrics_table(self, band: float = 0.05, threshold: float = 1.0) -> list[dict[str, Any]]:
        """Team metrics of every team, one dict each with its batch ``index`` first.

        Parameters
        ----------
        band, threshold : float
            As in :meth:`SimulationResult.metrics`.

        Returns
        -------
        list of dict
        """
        return [
            {"index": index, **result.team_metrics(band, threshold)}
            for index, result in enumerate(self._results)
        ]
