"""The environments' compiled step: one control tick of many teams, each at its own tick.

:func:`tick_teams` is the engine's control tick (:mod:`formationlab.engine`) cut where the law
would run: *observe* (planning, true hand points and references, divergence, every robot's
delayed and noisy measurement, the messages delivered over each edge) and *act* (feed-forward,
the robot model's linearization and limits, the held-tick integration and the measurements it
records). It is assembled from the engine's own compiled pieces (``_sample``, ``_receive``,
``_actuate``, ``_integrate``, ``_store_measurement``, ``_offset_at``, ``_reference_error``,
``_trigger_met``) and the robot model's four functions passed as first-class function values,
in the engine's order, so the arithmetic is the engine's operation for operation:
``tests/test_envs.py`` checks a rollout of a registered law through the environment against
:func:`formationlab.simulate`, to the bit.

Unlike the engine, every team carries its own tick and physics step (``tick (B,)``,
``step (B,)``): a vector environment resets the teams that finished while the others go on.
Only the synchronous order exists here (every robot acts on one snapshot, as the agents of a
parallel environment do).

Per team ``b`` with ``mode[b]``:

``START`` (1)
    a new episode at tick 0: record the initial measurement, then observe tick 0;
``ACT`` (2)
    apply ``action[b]`` (ν, or the model's native inputs when ``native``) at the current tick,
    integrate the tick, then observe the next one;
``SKIP`` (0)
    leave the team alone.

and then the team's reward for the acted tick and whether its episode ends (``team_out``).
:func:`tick_teams` runs the teams in parallel (``prange``), :func:`tick_teams_serial` on the
calling thread (for a single team a parallel region costs more than the tick).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numba import types

from formationlab.engine import (
    _actuate,
    _integrate,
    _offset_at,
    _receive,
    _reference_error,
    _sample,
    _store_measurement,
    _trigger_met,
)
from formationlab.layout import (
    FR_PSI,
    SF_DURATION,
    TF_DIVERGENCE,
    TF_LOSS,
    TF_NOISE,
    TI_FEEDFORWARD,
    TI_FRAME,
    TI_LAT_NBR,
    TI_LAT_OWN,
    TI_N_SWITCH,
    TI_SEED,
    U_F,
    U_IN0,
    U_IN1,
    U_SATURATED,
    U_TAU,
)
from formationlab.models.base import (
    ACTUATE_SIGNATURE,
    ADVANCE_SIGNATURE,
    HAND_SIGNATURE,
    VIEW_SIGNATURE,
)
from formationlab.world import _signed_distance

__all__ = [
    "ACT",
    "N_OWN",
    "N_SLOT",
    "N_TEAM_OUT",
    "SKIP",
    "START",
    "TICK_SIGNATURE",
    "tick_teams",
    "tick_teams_serial",
]

SKIP = 0
START = 1
ACT = 2

#: Observation columns of a robot's own measurement: ``eh_x, eh_y, ev_x, ev_y``.
N_OWN = 4
#: Columns per neighbour slot: ``present, eh_x, eh_y, ev_x, ev_y`` (the message received).
N_SLOT = 5

# team_out columns
TO_ERROR = 0  # formation error e = sqrt(mean ‖h − h^d‖²) at the observed tick [m]
TO_DIVERGED = 1  # 1.0 when e is NaN, inf or above the divergence threshold
TO_TERMINATED = 2  # 1.0 when the episode ends here: diverged (or a contact, when asked)
TO_TRUNCATED = 3  # 1.0 when the tick is the scenario's last and the team did not terminate
N_TEAM_OUT = 4

_f8_1 = types.float64[::1]
_f8_2 = types.float64[:, ::1]
_f8_3 = types.float64[:, :, ::1]
_f8_4 = types.float64[:, :, :, ::1]
_i8_1 = types.int64[::1]
_i8_3 = types.int64[:, :, ::1]
_u1_1 = types.uint8[::1]
_u1_2 = types.uint8[:, ::1]
_u1_3 = types.uint8[:, :, ::1]

TICK_SIGNATURE = types.void(
    _u1_1,  # mode (B): SKIP, START or ACT
    types.int64,  # native: 1 the actions are the model's native inputs, 0 they are ν
    _f8_3,  # action (B, N, 2)
    _f8_3,  # state (B, N, S), true robot states, advanced in place
    _f8_3,  # robot_par (B, N, P)
    types.FunctionType(HAND_SIGNATURE),
    types.FunctionType(ACTUATE_SIGNATURE),
    types.FunctionType(ADVANCE_SIGNATURE),
    types.FunctionType(VIEW_SIGNATURE),
    _i8_1,  # nbr_ptr (N + 1)
    _i8_1,  # nbr_idx (E)
    _f8_3,  # frames (F, n_steps + 1, N_FRAME)
    _f8_4,  # shapes (B, K, N, 2)
    _i8_3,  # sw_int (B, S, N_SW_INT)
    _f8_3,  # sw_float (B, S, N_SW_FLOAT)
    _f8_4,  # sw_geom (B, S, G, 4)
    _u1_3,  # sw_robots (B, S, N)
    types.int64[:, ::1],  # team_int (B, N_TEAM_INT)
    _f8_2,  # team_float (B, N_TEAM_FLOAT)
    types.float64,  # dt
    types.int64,  # steps per tick
    types.int64,  # n_ticks of an episode (the last tick is observed, never acted on)
    _i8_1,  # tick (B), in/out
    _i8_1,  # step (B), in/out: the physics step of the tick
    _f8_4,  # history (B, depth, N, S): the measurement ring over physics steps
    _f8_3,  # recv_h (B, E, 2): position errors delivered over each edge (held when lost)
    _f8_3,  # recv_v (B, E, 2)
    _f8_2,  # fire_time (B, S): NaN for a switch that has not fired
    _f8_3,  # own_meas (B, N, S): each robot's measured state at the tick (linearization)
    _f8_3,  # ref_now (B, N, 6): desired hand point, velocity, acceleration at the tick
    _f8_3,  # own_err (B, N, 4): each robot's own measured errors
    _f8_3,  # nb_err (B, N, 4): what each robot sends (scratch)
    _f8_3,  # nb_meas (B, N, S) (scratch)
    _f8_3,  # hv_all (B, N, 4) (scratch)
    _f8_4,  # trace (B, N, P or 0, S) (scratch)
    _f8_2,  # scratch (B, 16)
    _f8_3,  # out: hand_now (B, N, 4), true hand point and velocity at the observed tick
    _f8_3,  # out: body (B, N, 5), the model's view of the true state at the observed tick
    _f8_2,  # out: err_sq (B, N), ‖h_i − h_i^d‖² at the observed tick
    _f8_3,  # out: nu (B, N, 2), ν with feed-forward as applied (NaN for native inputs)
    _f8_3,  # out: u (B, N, N_U), the inputs held over the acted tick
    _f8_3,  # out: obs (B, N, N_OWN + N_SLOT · max_degree)
    _f8_2,  # radius (B, N) of the robots' discs
    _f8_1,  # weights (4): error, effort, collision, divergence (the reward's)
    types.float64,  # control period T
    types.int64,  # stop_on_contact: 1 a contact terminates the episode
    _f8_2,  # world: solid segments (G, 4)
    _f8_2,  # world: obstacle ring vertices (R, 2)
    _i8_1,  # world: ring pointers (K + 1)
    types.int64,  # has_world: 1 to count contacts with the world
    _f8_3,  # pos (B, N, 2) (scratch)
    _f8_2,  # clear (B, N) (scratch): signed distance of each centre to the world
    _f8_2,  # out: contact (B, N), discs (other robots', the world's) overlapping robot i's
    _f8_2,  # out: reward (B, N) of the acted tick (0 after a start)
    _f8_2,  # out: team_out (B, N_TEAM_OUT)
)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _tick_one(
    b, mode, native, action, hand, actuate, advance, view, team, plan, clock, work, outs, world
):
    """Team b's start or acted tick, then its observation, reward and episode flags (the
    kernels' arguments in groups: CPython passes a call of more than 30 arguments as *args,
    which numba cannot inline, and inlined this runs as the engine's loop body would)."""
    state, robot_par, hist_all, recv_h_all, recv_v_all, fire_time, tick, step_of = team
    nbr_ptr, nbr_idx, frames, shapes, sw_int, sw_float, sw_geom, sw_robots = plan[:8]
    team_int, team_float, radius = plan[8:]
    dt, steps_per_tick, n_ticks, period, stop_on_contact, has_world = clock
    own_meas_all, ref_now_all, own_err_all, nb_err_all, nb_meas_all = work[:5]
    hv_all_all, trace_all, scratch, pos, clear = work[5:]
    hand_now_all, body_all, err_sq, nu_all, u_all, obs, contact, reward, team_out = outs
    segments, ring_xy, ring_ptr, weights = world
    n = state.shape[1]
    n_state = state.shape[2]
    n_frame_steps = frames.shape[1] - 1
    depth = hist_all.shape[1]
    buffered = depth > 1
    max_degree = (obs.shape[2] - N_OWN) // N_SLOT
    what = mode[b]
    seed = np.uint64(team_int[b, TI_SEED])
    feedforward = team_int[b, TI_FEEDFORWARD] != 0
    lat_own = team_int[b, TI_LAT_OWN]
    lat_nbr = team_int[b, TI_LAT_NBR]
    frame_id = team_int[b, TI_FRAME]
    n_switch = team_int[b, TI_N_SWITCH]
    loss = team_float[b, TF_LOSS]
    threshold = team_float[b, TF_DIVERGENCE]
    noise = team_float[b, TF_NOISE : TF_NOISE + n_state]
    noisy = False
    for c in range(n_state):
        if noise[c] > 0.0:
            noisy = True
    st = state[b]
    rp = robot_par[b]
    hist = hist_all[b]
    recv_h = recv_h_all[b]
    recv_v = recv_v_all[b]
    fire_b = fire_time[b]
    shapes_b = shapes[b]
    swi = sw_int[b]
    swf = sw_float[b]
    own_meas = own_meas_all[b]
    ref_now = ref_now_all[b]
    own_err = own_err_all[b]
    nb_err = nb_err_all[b]
    nb_meas = nb_meas_all[b]
    hv_all = hv_all_all[b]
    trace = trace_all[b]
    hand_now = hand_now_all[b]
    body = body_all[b]
    nu = nu_all[b]
    u = u_all[b]
    off = scratch[b, 0:6]
    ref = scratch[b, 6:12]
    hv = scratch[b, 12:16]
    k = tick[b]
    step = step_of[b]

    if what == START:
        for i in range(n):
            _store_measurement(hist, 0, i, st[i], noise, noisy, seed, 0)
    else:
        # act at tick k: the engine's steps 3./4. after the law, with ν (or the inputs) given
        if native != 0:
            for i in range(n):
                u[i, U_IN0] = action[b, i, 0]
                u[i, U_IN1] = action[b, i, 1]
                u[i, U_F] = action[b, i, 0]
                u[i, U_TAU] = action[b, i, 1]
                u[i, U_SATURATED] = 0.0
                nu[i, 0] = np.nan
                nu[i, 1] = np.nan
        else:
            for i in range(n):
                nu[i, 0] = action[b, i, 0]
                nu[i, 1] = action[b, i, 1]
            _actuate(0, n, nu, ref_now, own_meas, rp, u, feedforward, actuate)
        if k < n_ticks:
            _integrate(0, n, st, rp, u, advance, dt, steps_per_tick, step, hist, depth, trace,
                       buffered, noise, noisy, seed)  # fmt: skip
        k += 1
        step += steps_per_tick
        tick[b] = k
        step_of[b] = step

    # observe tick k: the engine's steps 1., 2. and the messages of 3.
    t = step * dt
    row = frames[frame_id, min(step, n_frame_steps)]
    c_psi = math.cos(row[FR_PSI])
    s_psi = math.sin(row[FR_PSI])
    n_fired = 0
    while n_fired < fire_b.shape[0] and not np.isnan(fire_b[n_fired]):
        n_fired += 1
    if n_fired < n_switch:
        armed = n_fired == 0 or t >= fire_b[n_fired - 1] + swf[n_fired - 1, SF_DURATION] - 0.5 * dt
        # the trigger reads columns 0, 1 of each row: the body's x, y
        if armed and _trigger_met(n_fired, t, st, swi, swf, sw_geom[b], sw_robots[b]):
            fire_b[n_fired] = t
            n_fired += 1
    err2 = 0.0
    hand(rp, st, 0, n, hand_now)
    view(rp, st, 0, n, body)
    for i in range(n):
        _offset_at(t, i, shapes_b, swi, swf, fire_b, n_fired, off)
        d2 = _reference_error(i, row, c_psi, s_psi, off, ref, ref_now, hand_now)
        err_sq[b, i] = d2
        err2 += d2
        _sample(
            i, max(step - lat_own, 0), step, noisy, feedforward, hist, depth, rp, hand, st,
            hand_now, ref_now, frames, frame_id, n_frame_steps, dt, shapes_b, swi, swf, fire_b,
            n_fired, off, ref, hv_all, hv, own_err, own_meas,
        )  # fmt: skip
        if lat_nbr == lat_own:
            for q in range(4):
                nb_err[i, q] = own_err[i, q]
        else:
            _sample(
                i, max(step - lat_nbr, 0), step, noisy, feedforward, hist, depth, rp, hand, st,
                hand_now, ref_now, frames, frame_id, n_frame_steps, dt, shapes_b, swi, swf,
                fire_b, n_fired, off, ref, hv_all, hv, nb_err, nb_meas,
            )  # fmt: skip
    e = math.sqrt(err2 / n)
    diverged = not e <= threshold  # NaN diverges too
    team_out[b, TO_ERROR] = e
    for i in range(n):
        for edge in range(nbr_ptr[i], nbr_ptr[i + 1]):
            _receive(edge, nbr_idx[edge], k, loss, nb_err, recv_h, recv_v, seed)
    # the observation: own errors, then one slot per incoming edge in CSR order
    for i in range(n):
        o = obs[b, i]
        for q in range(N_OWN):
            o[q] = own_err[i, q]
        p0 = nbr_ptr[i]
        deg = nbr_ptr[i + 1] - p0
        for s in range(max_degree):
            base = N_OWN + N_SLOT * s
            if s < deg:
                edge = p0 + s
                o[base] = 1.0
                o[base + 1] = recv_h[edge, 0]
                o[base + 2] = recv_h[edge, 1]
                o[base + 3] = recv_v[edge, 0]
                o[base + 4] = recv_v[edge, 1]
            else:
                for q in range(N_SLOT):
                    o[base + q] = 0.0
    # contacts: robot discs overlapping each other (metrics: a gap < 0) or the world
    touched = False
    if weights[2] > 0.0 or stop_on_contact != 0:
        for i in range(n):
            contact[b, i] = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                dx = st[i, 0] - st[j, 0]
                dy = st[i, 1] - st[j, 1]
                if math.sqrt(dx * dx + dy * dy) - radius[b, i] - radius[b, j] < 0.0:
                    contact[b, i] += 1.0
                    contact[b, j] += 1.0
        if has_world != 0:
            for i in range(n):
                pos[b, i, 0] = body[i, 0]
                pos[b, i, 1] = body[i, 1]
            _signed_distance(pos[b], segments, ring_xy, ring_ptr, clear[b])
            for i in range(n):
                if clear[b, i] - radius[b, i] < 0.0:
                    contact[b, i] += 1.0
        for i in range(n):
            if contact[b, i] > 0.0:
                touched = True
    # reward of the acted tick: −T (w_e ‖h̃‖² + w_u (F² + τ²) + w_c contacts), or the
    # divergence penalty at the tick the team diverges (finite where the formula may not be)
    for i in range(n):
        if what == START:
            reward[b, i] = 0.0
        elif diverged:
            reward[b, i] = -weights[3]
        else:
            cost = weights[0] * err_sq[b, i] + weights[1] * (
                u[i, U_F] * u[i, U_F] + u[i, U_TAU] * u[i, U_TAU]
            )
            if weights[2] > 0.0:
                cost += weights[2] * contact[b, i]
            reward[b, i] = -period * cost
    if diverged:
        # a team that blew up within the tick: its last observation reports 0 where the
        # measurement is not a number (the episode ends here)
        for i in range(n):
            for q in range(obs.shape[2]):
                if not math.isfinite(obs[b, i, q]):
                    obs[b, i, q] = 0.0
    terminated = diverged or (stop_on_contact != 0 and touched)
    team_out[b, TO_DIVERGED] = 1.0 if diverged else 0.0
    team_out[b, TO_TERMINATED] = 1.0 if terminated else 0.0
    team_out[b, TO_TRUNCATED] = 1.0 if (k >= n_ticks and not terminated) else 0.0


#: Teams per chunk of the parallel kernel (a chunk is one call of :func:`_tick_range`).
CHUNK = 16


@nb.njit(cache=True, error_model="numpy")
def _tick_range(
    b0, b1,
    mode, native, action, state, robot_par, hand, actuate, advance, view, nbr_ptr, nbr_idx,
    frames, shapes, sw_int, sw_float, sw_geom, sw_robots, team_int, team_float, dt,
    steps_per_tick, n_ticks, tick, step_of, hist_all, recv_h_all, recv_v_all, fire_time,
    own_meas_all, ref_now_all, own_err_all, nb_err_all, nb_meas_all, hv_all_all, trace_all,
    scratch, hand_now_all, body_all, err_sq, nu_all, u_all, obs, radius, weights, period,
    stop_on_contact, segments, ring_xy, ring_ptr, has_world, pos, clear, contact, reward,
    team_out,
):  # fmt: skip
    """Teams ``b0 ≤ b < b1`` one after the other. The arguments are grouped into tuples for
    :func:`_tick_one` here, in serial code: with the tuples built outside a ``prange`` loop and
    :func:`_tick_one` inlined into its body, some writes were lost (numba 0.68: a team's tick
    or episode flags not updated), so the parallel kernel calls this per chunk of teams.
    ``tests/test_envs.py`` checks the parallel and serial kernels give the same numbers."""
    team = (state, robot_par, hist_all, recv_h_all, recv_v_all, fire_time, tick, step_of)
    plan = (nbr_ptr, nbr_idx, frames, shapes, sw_int, sw_float, sw_geom, sw_robots, team_int,
            team_float, radius)  # fmt: skip
    clock = (dt, steps_per_tick, n_ticks, period, stop_on_contact, has_world)
    work = (own_meas_all, ref_now_all, own_err_all, nb_err_all, nb_meas_all, hv_all_all,
            trace_all, scratch, pos, clear)  # fmt: skip
    outs = (hand_now_all, body_all, err_sq, nu_all, u_all, obs, contact, reward, team_out)
    world = (segments, ring_xy, ring_ptr, weights)
    for b in range(b0, b1):
        if mode[b] != SKIP:
            _tick_one(
                b, mode, native, action, hand, actuate, advance, view, team, plan, clock, work,
                outs, world,
            )  # fmt: skip


@nb.njit(TICK_SIGNATURE, cache=True, parallel=True, error_model="numpy")
def tick_teams(
    mode, native, action, state, robot_par, hand, actuate, advance, view, nbr_ptr, nbr_idx,
    frames, shapes, sw_int, sw_float, sw_geom, sw_robots, team_int, team_float, dt,
    steps_per_tick, n_ticks, tick, step_of, hist_all, recv_h_all, recv_v_all, fire_time,
    own_meas_all, ref_now_all, own_err_all, nb_err_all, nb_meas_all, hv_all_all, trace_all,
    scratch, hand_now_all, body_all, err_sq, nu_all, u_all, obs, radius, weights, period,
    stop_on_contact, segments, ring_xy, ring_ptr, has_world, pos, clear, contact, reward,
    team_out,
):  # fmt: skip
    """Every team whose ``mode`` is not SKIP, in parallel over chunks of :data:`CHUNK` teams."""
    n_teams = mode.shape[0]
    for c in nb.prange((n_teams + CHUNK - 1) // CHUNK):
        _tick_range(
            c * CHUNK, min(n_teams, (c + 1) * CHUNK),
            mode, native, action, state, robot_par, hand, actuate, advance, view, nbr_ptr,
            nbr_idx, frames, shapes, sw_int, sw_float, sw_geom, sw_robots, team_int,
            team_float, dt, steps_per_tick, n_ticks, tick, step_of, hist_all, recv_h_all,
            recv_v_all, fire_time, own_meas_all, ref_now_all, own_err_all, nb_err_all,
            nb_meas_all, hv_all_all, trace_all, scratch, hand_now_all, body_all, err_sq,
            nu_all, u_all, obs, radius, weights, period, stop_on_contact, segments, ring_xy,
            ring_ptr, has_world, pos, clear, contact, reward, team_out,
        )  # fmt: skip


@nb.njit(TICK_SIGNATURE, cache=True, error_model="numpy")
def tick_teams_serial(
    mode, native, action, state, robot_par, hand, actuate, advance, view, nbr_ptr, nbr_idx,
    frames, shapes, sw_int, sw_float, sw_geom, sw_robots, team_int, team_float, dt,
    steps_per_tick, n_ticks, tick, step_of, hist_all, recv_h_all, recv_v_all, fire_time,
    own_meas_all, ref_now_all, own_err_all, nb_err_all, nb_meas_all, hv_all_all, trace_all,
    scratch, hand_now_all, body_all, err_sq, nu_all, u_all, obs, radius, weights, period,
    stop_on_contact, segments, ring_xy, ring_ptr, has_world, pos, clear, contact, reward,
    team_out,
):  # fmt: skip
    """:func:`tick_teams` on the calling thread: no parallel region to enter (a few teams)."""
    _tick_range(
        0, mode.shape[0],
        mode, native, action, state, robot_par, hand, actuate, advance, view, nbr_ptr,
        nbr_idx, frames, shapes, sw_int, sw_float, sw_geom, sw_robots, team_int,
        team_float, dt, steps_per_tick, n_ticks, tick, step_of, hist_all, recv_h_all,
        recv_v_all, fire_time, own_meas_all, ref_now_all, own_err_all, nb_err_all,
        nb_meas_all, hv_all_all, trace_all, scratch, hand_now_all, body_all, err_sq,
        nu_all, u_all, obs, radius, weights, period, stop_on_contact, segments, ring_xy,
        ring_ptr, has_world, pos, clear, contact, reward, team_out,
    )  # fmt: skip
