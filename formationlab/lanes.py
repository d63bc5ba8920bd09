"""The engine's plain tick with the teams side by side in SIMD lanes, for the common batch.

:func:`~formationlab.engine.run_engine` runs a batch here instead of through the general
kernel when every team is a unicycle team (each tick solved exactly) under a built-in law
(coupled, passivity, saturated), without latency, message loss, sensor noise, sequential
updates, failures or joins: what a Monte Carlo over seeds or a sweep of a law's gains and
formations mostly is. Planned formation switches, feed-forward on or off, per-team gains,
robots, frames and divergence are all kept.

The state of up to :data:`WIDTH` teams is held as one ``(…, N, W)`` array per quantity, the
teams innermost, and every pass over them is a loop over a few one-dimensional rows (robot
i's x across the teams, …) that LLVM vectorises. What cannot vectorise runs lane by lane
beside it: the cosine and sine of each heading (libm, as the general kernel), the saturated
law's tanh, the slot offsets of a morph, the triggers of a switch and the log's stores.

The results are the general kernel's, bit for bit (``tests/test_plain_kernels.py``): each value goes
through the same operations in the same order, mostly through the same compiled formulas
(:func:`~formationlab.engine.desired_point`, the laws' ``coupled_nu``, ``passivity_nu`` and
``saturated_nu``, :func:`~formationlab.models.unicycle.hand_kinematics`,
:func:`~formationlab.models.unicycle.inversion` and the unicycle's exact tick). A run can
therefore move between the two kernels from one chunk to the next (a live session whose
latency is set to zero) without a trace.
"""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from formationlab.engine import EngineCarry, EngineInputs, _offset_at, _trigger_met, desired_point
from formationlab.lane_metrics import (
    LANE_SCRATCH,
    input_sums,
    no_shared,
    no_sums,
    shared_sums,
    state_sums,
    store_sums,
    team_sums,
)
from formationlab.laws.coupled import coupled_nu
from formationlab.laws.passivity import passivity_nu
from formationlab.laws.saturated import saturated_nu
from formationlab.layout import (
    FR_AX,
    FR_AY,
    FR_PSI,
    FR_PSI_DDOT,
    FR_PSI_DOT,
    FR_PX,
    FR_PY,
    FR_VX,
    FR_VY,
    LOG_BODY,
    LOG_DESIRED,
    LOG_F,
    LOG_HAND,
    LOG_NU,
    LOG_TAU,
    SF_DURATION,
    ST_DIVERGED,
    ST_DIVERGED_AT,
    ST_ROWS,
    ST_TICKS,
    TF_DIVERGENCE,
    TF_LOSS,
    TF_NOISE,
    TI_FEEDFORWARD,
    TI_FRAME,
    TI_LAT_NBR,
    TI_LAT_OWN,
    TI_N_SWITCH,
    TI_RESILIENT,
    TI_SEQUENTIAL,
)
from formationlab.models.unicycle import (
    MAX_PIECE_BEND,
    MAX_PIECE_TURN,
    P_EXACT,
    P_FMAX,
    P_J,
    P_JA,
    P_L,
    P_LA,
    P_M,
    P_MA,
    P_TMAX,
    _held_piece,
    hand_kinematics,
    held_xy,
    inversion,
)

__all__ = ["MIN_TEAMS", "WIDTH", "lanes_apply", "run_lanes"]

#: Teams per group of lanes (one parallel task; its arrays stay in the L1/L2 caches).
WIDTH = 64
#: Smaller batches run in the general kernel (a lane group of a few teams gains little).
MIN_TEAMS = 8

# the robot parameters a lane group reads, in this order
_PAR = (P_M, P_J, P_L, P_FMAX, P_TMAX, P_MA, P_JA, P_LA)
_M, _J, _L, _FMAX, _TMAX, _MA, _JA, _LA = range(len(_PAR))
# the laws the lanes run, by their number in the kernel (_law_row)
_LAWS = ("coupled", "passivity", "saturated")
# the frame row's columns a lane group reads, in this order
_FRAME = (FR_PX, FR_PY, FR_VX, FR_VY, FR_AX, FR_AY, FR_PSI_DOT, FR_PSI_DDOT)


def lanes_apply(inp: EngineInputs, carry: EngineCarry, min_teams: int = MIN_TEAMS) -> bool:
    """Whether the batch ``inp``, resumed from ``carry``, runs in lanes (see the module
    docstring): at least ``min_teams`` unicycle teams with exact ticks under a built-in law
    (coupled, passivity, saturated), no latency, loss, noise, sequential updates, failures or
    joins, and a measurement ring of one slot (no latency earlier in the run either). The
    one-team path asks the same of a batch with ``min_teams=1``
    (:func:`formationlab.solo.solo_apply`).

    Examples
    --------
    >>> from formationlab.bench import Case, engine_inputs
    >>> from formationlab.engine import start_carry
    >>> batch = engine_inputs(Case("batch", n_robots=5, batch=16, duration=0.1, log_every=1),
    ...                       "coupled")
    >>> lanes_apply(batch, start_carry(batch))
    True
    >>> alone = engine_inputs(Case("batch", n_robots=5, batch=4, duration=0.1, log_every=1),
    ...                       "coupled")
    >>> lanes_apply(alone, start_carry(alone))  # fewer than MIN_TEAMS teams
    False
    """
    from formationlab.models import get_model

    ti, tf = inp.team_int, inp.team_float
    return bool(
        ti.shape[0] >= min_teams
        and inp.model is get_model("unicycle")
        and _law_kind(inp.law) >= 0
        and carry.history.shape[1] == 1
        and inp.robot_par.shape[2] > P_EXACT
        and np.all(inp.robot_par[..., P_EXACT] == 1.0)
        and not np.any(ti[:, [TI_LAT_OWN, TI_LAT_NBR, TI_SEQUENTIAL, TI_RESILIENT]])
        and not np.any(tf[:, TF_LOSS])
        and not np.any(tf[:, TF_NOISE : TF_NOISE + carry.state.shape[2]])
    )


def _law_kind(kernel) -> int:
    """The lanes' number for a law's kernel: 0 coupled, 1 passivity, 2 saturated, -1 none."""
    from formationlab.laws import get_law

    for kind, name in enumerate(_LAWS):
        if kernel is get_law(name).kernel:
            return kind
    return -1


def _grouped(a: np.ndarray, lanes: np.ndarray) -> np.ndarray:
    """Team-major ``(B, …)`` → ``(groups, …, W)`` C-contiguous, the teams of ``lanes``
    ``(groups, W)`` innermost (padding lanes repeat a team: they are never written back)."""
    g = a[lanes]  # (groups, W, …)
    return np.ascontiguousarray(np.moveaxis(g, 1, -1))


def run_lanes(inp: EngineInputs, carry: EngineCarry, log: np.ndarray, k0: int, k1: int,
              r0: int, sums: Any = None, t: np.ndarray | None = None) -> None:  # fmt: skip
    """Ticks ``k0 ≤ k < k1`` of every team of ``inp`` from ``carry`` (moved on in place, but
    for its tick and step) into ``log`` (the chunk's rows, from global row ``r0``): what the
    general kernel does for such a batch (:func:`lanes_apply`), bit for bit.

    With ``sums`` (a :class:`~formationlab.summaries.RunningMetrics` of the batch's runs, and
    ``t`` their logged times) the logged rows are also added to the runs' metrics
    (:mod:`formationlab.lane_metrics`): a sweep then passes a ``log`` of no rows, and none is
    written.

    Examples
    --------
    What :func:`~formationlab.engine.run_engine` calls for eight teams of the benchmark's
    scenario (0.1 s):

    >>> from formationlab.bench import Case, engine_inputs
    >>> from formationlab.engine import run_engine, start_carry
    >>> from formationlab.layout import N_LOG
    >>> inp = engine_inputs(Case("batch", n_robots=5, batch=8, duration=0.1, log_every=1),
    ...                     "coupled")
    >>> carry = start_carry(inp)
    >>> log = np.empty((8, inp.n_rows, 5, N_LOG))
    >>> run_lanes(inp, carry, log, 0, inp.n_ticks + 1, 0)
    >>> bool(np.array_equal(carry.state, run_engine(inp).state))
    True
    """
    n_teams, n, size = carry.state.shape
    threads = nb.get_num_threads()
    # as many groups for every thread, of at most WIDTH lanes, a multiple of 8 (one AVX-512
    # vector, two of AVX2): the padding lanes (computed, never kept) are fewer than 8 a group
    groups = threads * -(-n_teams // (threads * WIDTH))
    width = -(-n_teams // groups // 8) * 8
    groups = -(-n_teams // width)
    lanes = np.minimum(np.arange(groups * width), n_teams - 1).reshape(groups, width)
    real = (np.arange(groups * width) < n_teams).reshape(groups, width)
    state = _grouped(np.transpose(carry.state, (0, 2, 1)), lanes)  # (G, S, N, W)
    par = _grouped(np.transpose(inp.robot_par[:, :, list(_PAR)], (0, 2, 1)), lanes)
    gains = np.ascontiguousarray(np.asarray(inp.law_params, dtype=np.float64)[lanes])
    law_state = _grouped(np.transpose(carry.law_state, (0, 2, 1)), lanes)  # (G, L, N, W)
    fire = np.ascontiguousarray(carry.fire_time)
    if sums is None:
        grouped, shared = no_sums(groups), no_shared()
    else:
        sums.acc.reserve(-(-k1 // inp.log_every))
        grouped = tuple(_grouped(a, lanes) for a in team_sums(sums))
        shared = shared_sums(sums, t)
    nb.set_num_threads(max(1, min(threads, groups)))  # idle threads would spin
    try:
        _run_groups(
            state, par, gains, law_state, _law_kind(inp.law), lanes, real,
            np.ascontiguousarray(inp.nbr_ptr, dtype=np.int64),
            np.ascontiguousarray(inp.nbr_idx, dtype=np.int64),
            np.ascontiguousarray(inp.frames, dtype=np.float64),
            np.ascontiguousarray(inp.shapes, dtype=np.float64),
            np.ascontiguousarray(inp.sw_int, dtype=np.int64),
            np.ascontiguousarray(inp.sw_float, dtype=np.float64),
            np.ascontiguousarray(inp.sw_geom, dtype=np.float64),
            np.ascontiguousarray(inp.sw_robots, dtype=np.uint8),
            np.ascontiguousarray(inp.team_int, dtype=np.int64),
            np.ascontiguousarray(inp.team_float, dtype=np.float64), float(inp.dt),
            int(inp.steps_per_tick), int(inp.n_ticks), int(inp.log_every), int(k0), int(k1),
            int(carry.step), int(r0), log, carry.recv_h, carry.recv_v, carry.status, fire,
            grouped, shared,
        )  # fmt: skip
    finally:
        nb.set_num_threads(threads)
    if sums is not None:
        mf, touching, in_contact, ml, mi = (
            _team_major(grouped[k], n_teams) for k in (0, 2, 3, 4, 5)
        )
        store_sums(sums, mf, touching, in_contact, ml, mi, carry.status)
    flat = np.moveaxis(state, -1, 1).reshape(groups * width, size, n)[:n_teams]
    carry.state[:] = np.transpose(flat, (0, 2, 1))
    flat = np.moveaxis(law_state, -1, 1).reshape(groups * width, -1, n)[:n_teams]
    carry.law_state[:] = np.transpose(flat, (0, 2, 1))
    carry.history[:, 0] = carry.state  # the latest measurement: the true state (no noise)
    carry.fire_time[:] = fire


def _team_major(a: np.ndarray, n_teams: int) -> np.ndarray:
    """:func:`_grouped`'s inverse, for the real lanes (the first ``n_teams`` in order)."""
    flat = np.moveaxis(a, -1, 1)
    return flat.reshape(-1, *flat.shape[2:])[:n_teams]


@nb.njit(cache=True, parallel=True, error_model="numpy")
def _run_groups(
    state, par, gains, law_state, law_kind, lanes, real, nbr_ptr, nbr_idx, frames, shapes,
    sw_int, sw_float, sw_geom, sw_robots, team_int, team_float, dt, steps_per_tick, n_ticks,
    log_every, k0, k1, step0, r0, log, recv_h, recv_v, status, fire, sums, shared,
):  # fmt: skip
    recv = (recv_h, recv_v)
    for g in nb.prange(state.shape[0]):
        st, par_g, gains_g, ls = state[g], par[g], gains[g], law_state[g]
        # (one argument each: a call of more than 30 cannot be inlined)
        sums_g = (sums[0][g], sums[1][g], sums[2][g], sums[3][g], sums[4][g], sums[5][g])
        sums_g = sums_g + shared
        if law_kind == 0:
            _run_coupled(
                st, par_g, gains_g, ls, lanes[g], real[g], nbr_ptr, nbr_idx, frames, shapes,
                sw_int, sw_float, sw_geom, sw_robots, team_int, team_float, dt, steps_per_tick,
                n_ticks, log_every, k0, k1, step0, r0, log, recv, status, fire, sums_g,
            )  # fmt: skip
        elif law_kind == 1:
            _run_passivity(
                st, par_g, gains_g, ls, lanes[g], real[g], nbr_ptr, nbr_idx, frames, shapes,
                sw_int, sw_float, sw_geom, sw_robots, team_int, team_float, dt, steps_per_tick,
                n_ticks, log_every, k0, k1, step0, r0, log, recv, status, fire, sums_g,
            )  # fmt: skip
        else:
            _run_saturated(
                st, par_g, gains_g, ls, lanes[g], real[g], nbr_ptr, nbr_idx, frames, shapes,
                sw_int, sw_float, sw_geom, sw_robots, team_int, team_float, dt, steps_per_tick,
                n_ticks, log_every, k0, k1, step0, r0, log, recv, status, fire, sums_g,
            )  # fmt: skip


# One compiled group runner per law: the law is a constant in each, so the other laws' code is
# gone from its loops (one runner for the three ran the coupled law 10-15 % slower).
@nb.njit(cache=True, error_model="numpy")
def _run_coupled(
    st, par, gains, ls, lanes, real, nbr_ptr, nbr_idx, frames, shapes, sw_int, sw_float,
    sw_geom, sw_robots, team_int, team_float, dt, steps_per_tick, n_ticks, log_every, k0, k1,
    step0, r0, log, recv, status, fire, sums,
):  # fmt: skip
    _run_group(
        0, st, par, gains, ls, lanes, real, nbr_ptr, nbr_idx, frames, shapes, sw_int, sw_float,
        sw_geom, sw_robots, team_int, team_float, dt, steps_per_tick, n_ticks, log_every, k0,
        k1, step0, r0, log, recv, status, fire, sums,
    )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _run_passivity(
    st, par, gains, ls, lanes, real, nbr_ptr, nbr_idx, frames, shapes, sw_int, sw_float,
    sw_geom, sw_robots, team_int, team_float, dt, steps_per_tick, n_ticks, log_every, k0, k1,
    step0, r0, log, recv, status, fire, sums,
):  # fmt: skip
    _run_group(
        1, st, par, gains, ls, lanes, real, nbr_ptr, nbr_idx, frames, shapes, sw_int, sw_float,
        sw_geom, sw_robots, team_int, team_float, dt, steps_per_tick, n_ticks, log_every, k0,
        k1, step0, r0, log, recv, status, fire, sums,
    )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _run_saturated(
    st, par, gains, ls, lanes, real, nbr_ptr, nbr_idx, frames, shapes, sw_int, sw_float,
    sw_geom, sw_robots, team_int, team_float, dt, steps_per_tick, n_ticks, log_every, k0, k1,
    step0, r0, log, recv, status, fire, sums,
):  # fmt: skip
    _run_group(
        2, st, par, gains, ls, lanes, real, nbr_ptr, nbr_idx, frames, shapes, sw_int, sw_float,
        sw_geom, sw_robots, team_int, team_float, dt, steps_per_tick, n_ticks, log_every, k0,
        k1, step0, r0, log, recv, status, fire, sums,
    )  # fmt: skip


@nb.njit(cache=True, inline="always", error_model="numpy")
def _run_group(
    law_kind, st, par, gains, ls, lanes, real, nbr_ptr, nbr_idx, frames, shapes, sw_int,
    sw_float, sw_geom, sw_robots, team_int, team_float, dt, steps_per_tick, n_ticks, log_every,
    k0, k1, step0, r0, log, recv, status, fire, sums,
):  # fmt: skip
    """One group of lanes (teams ``lanes``, ``real`` marking those not padding) through the
    ticks under law ``law_kind`` (:data:`_LAWS`), in the general kernel's order of operations
    (engine._run_team's plain tick). ``recv`` holds the carry's ``recv_h, recv_v``. With
    ``sums`` of some size (this group's accumulators, then those all share:
    :mod:`formationlab.lane_metrics`), every logged tick is added to the runs' metrics rather
    than to ``log``.

    Inlined into one runner per law, ``law_kind`` a constant there.
    """
    n, width = st.shape[1], st.shape[2]
    n_rows = log.shape[1]
    n_frame_steps = frames.shape[1] - 1
    h = steps_per_tick * dt
    # per lane
    active = np.zeros(width, dtype=np.bool_)
    feedforward = np.zeros(width, dtype=np.bool_)
    n_fired = np.zeros(width, dtype=np.int64)
    # (zeros, not garbage, in the lanes that do not run: no denormals in the vector loops)
    row = np.zeros((len(_FRAME), width))
    c_psi = np.zeros(width)
    s_psi = np.zeros(width)
    err2 = np.empty(width)
    # per robot and lane
    cs = np.zeros((2, n, width))
    off = np.zeros((6, n, width))
    hand = np.empty((4, n, width))
    ref = np.empty((6, n, width))
    # this tick's errors and the previous tick's: what each edge delivered last, for a lane
    # that stops (written then) or runs to the end of the call (written then)
    errors = np.zeros((2, 4, n, width))
    nu = np.empty((2, n, width))
    u = np.empty((2, n, width))
    dxy = np.empty((2, width))
    d = np.empty((4, width))
    piece = np.empty(width, dtype=np.bool_)
    pos = np.empty((n, 2))
    off1 = np.empty(6)
    held = np.full(width, -2, dtype=np.int64)  # the settled stage each lane's slots hold
    # the metrics: which lanes add this tick's row (1; 2: the run diverged at it), scratch
    recv_h, recv_v = recv[0], recv[1]
    mf, radius, touching, in_contact, ml, mi = sums[0], sums[1], sums[2], sums[3], sums[4], sums[5]
    shared = sums[6:]
    summing = mf.shape[1] > 0
    rowing = np.zeros(width, dtype=np.int8)
    bad = np.zeros(width, dtype=np.bool_)
    need = np.zeros(width, dtype=np.bool_)
    scratch = np.empty(max(n, shared[5].shape[0]))
    lane_f = np.zeros((LANE_SCRATCH, width))
    lane_b = np.zeros((2, width), dtype=np.bool_)
    last_logged = (k1 - 1) // log_every * log_every  # the call's last logged tick
    one_frame = team_int[lanes[0], TI_FRAME]
    for q in range(width):
        b = lanes[q]
        if team_int[b, TI_FRAME] != one_frame:
            one_frame = -1
        active[q] = real[q] and status[b, ST_DIVERGED] <= 0.0
        feedforward[q] = team_int[b, TI_FEEDFORWARD] != 0
        fb = fire[b]
        while n_fired[q] < fb.shape[0] and not np.isnan(fb[n_fired[q]]):
            n_fired[q] += 1

    k_done = -1  # the last tick run
    for k in range(k0, k1):
        step = step0 + (k - k0) * steps_per_tick
        t = step * dt
        r = k // log_every - r0
        logging = k % log_every == 0 and 0 <= r < n_rows
        adding = summing and k % log_every == 0
        any_active = False
        # lane by lane: the frame row, the switches' triggers, the slots, cos/sin of headings
        frame_step = min(step, n_frame_steps)
        fr = frames[max(one_frame, 0), frame_step]
        c_one = s_one = 0.0
        if one_frame >= 0:  # every lane follows the same frame table: its row once
            psi = fr[FR_PSI]
            c_one = math.cos(psi)
            s_one = math.sin(psi)
        for q in range(width):
            if not active[q]:
                continue
            any_active = True
            b = lanes[q]
            if one_frame < 0:
                fr = frames[team_int[b, TI_FRAME], frame_step]
                for c in range(len(_FRAME)):
                    row[c, q] = fr[_FRAME[c]]
                psi = fr[FR_PSI]
                c_psi[q] = math.cos(psi)
                s_psi[q] = math.sin(psi)
            n_switch = team_int[b, TI_N_SWITCH]
            fb = fire[b]
            m = n_fired[q]
            if m < n_switch:
                swf = sw_float[b]
                if m == 0 or t >= fb[m - 1] + swf[m - 1, SF_DURATION] - 0.5 * dt:
                    for i in range(n):
                        pos[i, 0] = st[0, i, q]
                        pos[i, 1] = st[1, i, q]
                    if _trigger_met(m, t, pos, sw_int[b], swf, sw_geom[b], sw_robots[b]):
                        fb[m] = t
                        n_fired[q] = m + 1
            # the slots change only while a morph runs: after it (and before any switch) they
            # are what they were at the previous tick, to the bit
            now = _stage(t, fb, n_fired[q], sw_float[b])
            if now < -1 or now != held[q]:
                for i in range(n):
                    _offset_at(t, i, shapes[b], sw_int[b], sw_float[b], fb, n_fired[q], off1)
                    for c in range(6):
                        off[c, i, q] = off1[c]
            held[q] = now
            for i in range(n):
                # one value for both calls: LLVM makes them one sincos (not across the store)
                theta = st[2, i, q]
                c_th = math.cos(theta)
                s_th = math.sin(theta)
                cs[0, i, q] = c_th
                cs[1, i, q] = s_th
        if not any_active:
            break
        err = errors[(k - k0) % 2]
        k_done = k
        # the hand points, references, errors and the formation error, every lane at once
        # (small loops over a few rows each: LLVM vectorises those, not one over them all)
        err2[:] = 0.0
        for i in range(n):
            _hand_row(
                st[0, i], st[1, i], st[3, i], st[4, i], par[_L, i], cs[0, i], cs[1, i],
                hand[0, i], hand[1, i], hand[2, i], hand[3, i],
            )  # fmt: skip
            if one_frame >= 0:
                _desired_row(
                    fr[FR_PX], fr[FR_PY], fr[FR_VX], fr[FR_VY], fr[FR_AX], fr[FR_AY],
                    fr[FR_PSI_DOT], fr[FR_PSI_DDOT], c_one, s_one, off[0, i], off[1, i],
                    off[2, i], off[3, i], off[4, i], off[5, i], ref[0, i], ref[1, i],
                    ref[2, i], ref[3, i], ref[4, i], ref[5, i],
                )  # fmt: skip
            else:
                for q in range(width):
                    (ref[0, i, q], ref[1, i, q], ref[2, i, q], ref[3, i, q], ref[4, i, q],
                     ref[5, i, q]) = desired_point(
                        row[0, q], row[1, q], row[2, q], row[3, q], row[4, q], row[5, q],
                        row[6, q], row[7, q], c_psi[q], s_psi[q], off[0, i, q], off[1, i, q],
                        off[2, i, q], off[3, i, q], off[4, i, q], off[5, i, q],
                    )  # fmt: skip
            _errors_row(
                hand[0, i], hand[1, i], hand[2, i], hand[3, i], ref[0, i], ref[1, i],
                ref[2, i], ref[3, i], feedforward, err[0, i], err[1, i], err[2, i], err[3, i],
                err2,
            )  # fmt: skip
        # the log of the state, then the divergence check, lane by lane
        for q in range(width):
            rowing[q] = 0 if real[q] else -1  # (-1: padding, whose sums are never kept)
            if not active[q]:
                continue
            b = lanes[q]
            if logging:
                for i in range(n):
                    for c in range(5):
                        log[b, r, i, LOG_BODY + c] = st[c, i, q]
                    for c in range(4):
                        log[b, r, i, LOG_HAND + c] = hand[c, i, q]
                    for c in range(6):
                        log[b, r, i, LOG_DESIRED + c] = ref[c, i, q]
            if logging or adding:
                status[b, ST_ROWS] = r0 + r + 1
                rowing[q] = 1 if adding else 0
            e = math.sqrt(err2[q] / n)
            if not e <= team_float[b, TF_DIVERGENCE]:  # also catches NaN
                status[b, ST_DIVERGED] = 1.0
                status[b, ST_DIVERGED_AT] = t
                active[q] = False
                rowing[q] = 2 if adding else 0
                if k > k0:  # (else the carry holds them)
                    _delivered(recv_h, recv_v, b, q, nbr_idx, errors[(k - k0 + 1) % 2])
        if adding:  # the state's part of the row, before the law moves the state on
            state_sums(
                k // log_every, k == last_logged, rowing, lanes, st, hand, ref, err, err2,
                frames, team_int, frame_step, mf, radius, touching, in_contact, ml, mi, bad,
                need, scratch, lane_f, lane_b, shared,
            )  # fmt: skip
        # messages (every one arrives: no loss), Eq. 3, Eq. 2, the held tick
        integrate = k < n_ticks
        for i in range(n):
            if law_kind == 2:  # Σ_j tanh(k (h̃_i − h̃_j)), per axis
                for a in range(2):
                    for q in range(width):
                        d[a, q] = 0.0
                for e in range(nbr_ptr[i], nbr_ptr[i + 1]):
                    j = nbr_idx[e]
                    for a in range(2):
                        for q in range(width):
                            d[a, q] += math.tanh(gains[q, 3] * (err[a, i, q] - err[a, j, q]))
            else:  # Σ_j (e_i − e_j) = deg·e_i − Σ_j e_j
                deg = nbr_ptr[i + 1] - nbr_ptr[i]
                for a in range(4):
                    for q in range(width):
                        d[a, q] = deg * err[a, i, q]
                for e in range(nbr_ptr[i], nbr_ptr[i + 1]):
                    j = nbr_idx[e]
                    for a in range(4):
                        for q in range(width):
                            d[a, q] -= err[a, j, q]
            if law_kind == 0:
                _coupled_row(
                    gains, err[0, i], err[1, i], err[2, i], err[3, i], d[0], d[1], d[2], d[3],
                    ref[4, i], ref[5, i], feedforward, nu[0, i], nu[1, i],
                )  # fmt: skip
            elif law_kind == 1:
                _passivity_row(
                    gains, err[0, i], err[1, i], err[2, i], err[3, i], d[0], d[1], ls[0, i],
                    ls[1, i], ref[4, i], ref[5, i], feedforward, active, nu[0, i], nu[1, i],
                )  # fmt: skip
            else:
                _saturated_row(
                    gains, err[0, i], err[1, i], err[2, i], err[3, i], d[0], d[1], ref[4, i],
                    ref[5, i], feedforward, nu[0, i], nu[1, i],
                )  # fmt: skip
            _actuate_row(
                st[3, i], st[4, i], cs[0, i], cs[1, i], par[_MA, i], par[_JA, i], par[_LA, i],
                par[_FMAX, i], par[_TMAX, i], nu[0, i], nu[1, i], u[0, i], u[1, i],
            )  # fmt: skip
            if integrate:
                _piece_row(
                    st[3, i], st[4, i], cs[0, i], cs[1, i], par[_M, i], par[_J, i], u[0, i],
                    u[1, i], h, dxy[0], dxy[1], piece,
                )  # fmt: skip
                for q in range(width):
                    if not piece[q]:  # a fast turn: the tick in several pieces
                        acc = u[0, i, q] / par[_M, i, q]
                        alpha = u[1, i, q] / par[_J, i, q]
                        dxy[0, q], dxy[1, q] = held_xy(
                            cs[0, i, q], cs[1, i, q], st[2, i, q], st[3, i, q], st[4, i, q],
                            acc, alpha, 0.0, h,
                        )  # fmt: skip
                _advance_row(
                    st[0, i], st[1, i], st[2, i], st[3, i], st[4, i], par[_M, i], par[_J, i],
                    u[0, i], u[1, i], h, dxy[0], dxy[1], active,
                )  # fmt: skip
        if adding:
            input_sums(
                k // log_every, k == last_logged, rowing, lanes, u, nu, par[_FMAX], par[_TMAX],
                mf, ml, mi, bad, shared,
            )  # fmt: skip
        # the inputs' log, the ticks done
        for q in range(width):
            if not active[q]:
                continue
            b = lanes[q]
            if logging:
                for i in range(n):
                    log[b, r, i, LOG_F] = u[0, i, q]
                    log[b, r, i, LOG_TAU] = u[1, i, q]
                    log[b, r, i, LOG_NU] = nu[0, i, q]
                    log[b, r, i, LOG_NU + 1] = nu[1, i, q]
            status[b, ST_TICKS] = k
    for q in range(width):
        if active[q] and k_done >= k0:
            _delivered(recv_h, recv_v, lanes[q], q, nbr_idx, errors[(k_done - k0) % 2])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _delivered(recv_h, recv_v, b, q, nbr_idx, err):
    """Team b's messages as each edge delivered them: the errors ``err`` of lane q (no loss:
    every message arrives)."""
    for e in range(nbr_idx.shape[0]):
        j = nbr_idx[e]
        recv_h[b, e, 0] = err[0, j, q]
        recv_h[b, e, 1] = err[1, j, q]
        recv_v[b, e, 0] = err[2, j, q]
        recv_v[b, e, 1] = err[3, j, q]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _stage(t, fire, n_fired, sw_float):
    """Which settled slots engine._offset_at gives at time t: -1 the initial formation, s ≥ 0
    the target of switch s once its morph is over; -2 while a morph runs."""
    s = n_fired - 1
    while s >= 0 and fire[s] > t:
        s -= 1
    if s < 0:
        return -1
    if (t - fire[s]) / sw_float[s, SF_DURATION] >= 1.0:
        return s
    return -2


@nb.njit(cache=True, inline="always", error_model="numpy")
def _hand_row(x, y, v, w, L, c, s, hx, hy, hvx, hvy):
    """Robot i's hand point and velocity in every lane (the true state: no latency, no
    noise)."""
    for q in range(x.shape[0]):
        hx[q], hy[q], hvx[q], hvy[q] = hand_kinematics(x[q], y[q], v[q], w[q], L[q], c[q], s[q])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _desired_row(px, py, vx, vy, ax, ay, w, wd, c_psi, s_psi, o0, o1, o2, o3, o4, o5, r0, r1,
                 r2, r3, r4, r5):  # fmt: skip
    """Robot i's reference in every lane, all lanes following the same frame row."""
    for q in range(o0.shape[0]):
        r0[q], r1[q], r2[q], r3[q], r4[q], r5[q] = desired_point(
            px, py, vx, vy, ax, ay, w, wd, c_psi, s_psi, o0[q], o1[q], o2[q], o3[q], o4[q],
            o5[q],
        )  # fmt: skip


@nb.njit(cache=True, inline="always", error_model="numpy")
def _errors_row(hx, hy, hvx, hvy, r0, r1, r2, r3, feedforward, e0, e1, e2, e3, err2):
    """Robot i's errors in every lane (engine._errors: with feed-forward off, the velocity
    part is the absolute hand velocity) and its term of the formation error
    (engine._reference_error)."""
    for q in range(hx.shape[0]):
        ex = hx[q] - r0[q]
        ey = hy[q] - r1[q]
        err2[q] += ex * ex + ey * ey
        e0[q] = ex
        e1[q] = ey
        ff = feedforward[q]
        e2[q] = hvx[q] - r2[q] if ff else hvx[q]
        e3[q] = hvy[q] - r3[q] if ff else hvy[q]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _coupled_row(gains, e0, e1, e2, e3, d0, d1, d2, d3, ax, ay, feedforward, nux, nuy):
    """Eq. 3 for robot i in every lane, its lane's gains, then the feed-forward."""
    for q in range(e0.shape[0]):
        nx, ny = coupled_nu(gains[q], e0[q], e1[q], e2[q], e3[q], d0[q], d1[q], d2[q], d3[q])
        ff = feedforward[q]
        nux[q] = nx + ax[q] if ff else nx
        nuy[q] = ny + ay[q] if ff else ny


@nb.njit(cache=True, inline="always", error_model="numpy")
def _passivity_row(gains, e0, e1, e2, e3, d0, d1, x0, x1, ax, ay, feedforward, active, nux,
                   nuy):  # fmt: skip
    """Eq. 4 for robot i in every lane, its lane's gains, then the feed-forward; the filter
    state moves on in the lanes still running (a team stopped at this tick ran no law)."""
    for q in range(e0.shape[0]):
        nx, ny, y0, y1 = passivity_nu(gains[q], e0[q], e1[q], e2[q], e3[q], d0[q], d1[q], x0[q],
                                      x1[q])  # fmt: skip
        ff = feedforward[q]
        nux[q] = nx + ax[q] if ff else nx
        nuy[q] = ny + ay[q] if ff else ny
        run = active[q]
        x0[q] = y0 if run else x0[q]
        x1[q] = y1 if run else x1[q]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _saturated_row(gains, e0, e1, e2, e3, c0, c1, ax, ay, feedforward, nux, nuy):
    """Eq. 5 for robot i in every lane (``c`` the neighbour sums of tanh per axis), its lane's
    gains, then the feed-forward."""
    for q in range(e0.shape[0]):
        nx = saturated_nu(gains[q], e0[q], e2[q], c0[q])
        ny = saturated_nu(gains[q], e1[q], e3[q], c1[q])
        ff = feedforward[q]
        nux[q] = nx + ax[q] if ff else nx
        nuy[q] = ny + ay[q] if ff else ny


@nb.njit(cache=True, inline="always", error_model="numpy")
def _actuate_row(v, w, c, s, m, j, L, fmax, tmax, nux, nuy, force_out, torque_out):
    """Eq. 2 and the actuator limits for robot i in every lane (the unicycle's actuate)."""
    for q in range(v.shape[0]):
        force, torque = inversion(nux[q], nuy[q], v[q], w[q], c[q], s[q], m[q], j[q], L[q])
        force_out[q] = min(fmax[q], max(-fmax[q], force))
        torque_out[q] = min(tmax[q], max(-tmax[q], torque))


@nb.njit(cache=True, inline="always", error_model="numpy")
def _piece_row(v, w, c, s, m, j, force, torque, h, dx, dy, piece):
    """The held tick's displacement of robot i in every lane where one quadrature piece is
    exact (``piece``; unicycle.held_xy from the tick's start), branch-free."""
    for q in range(v.shape[0]):
        acc = force[q] / m[q]
        alpha = torque[q] / j[q]
        w_a = w[q] + alpha * 0.0
        v_a = v[q] + acc * 0.0
        turn = abs(w_a) * h
        bend = 0.5 * abs(alpha) * h * h
        piece[q] = turn <= MAX_PIECE_TURN and bend <= MAX_PIECE_BEND
        dx[q], dy[q] = _held_piece(c[q], s[q], w_a, v_a, acc, alpha, h)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _advance_row(x, y, th, v, w, m, j, force, torque, h, dx, dy, active):
    """The end of the held tick for robot i in every lane still running (the unicycle's exact
    tick)."""
    for q in range(x.shape[0]):
        acc = force[q] / m[q]
        alpha = torque[q] / j[q]
        x1 = x[q] + dx[q]
        y1 = y[q] + dy[q]
        th1 = th[q] + h * (w[q] + 0.5 * alpha * h)
        v1 = v[q] + acc * h
        w1 = w[q] + alpha * h
        keep = not active[q]
        x[q] = x[q] if keep else x1
        y[q] = y[q] if keep else y1
        th[q] = th[q] if keep else th1
        v[q] = v[q] if keep else v1
        w[q] = w[q] if keep else w1
