"""The engine's plain tick for one team at a time, scalar, with the law and the model inlined.

:func:`~formationlab.engine.run_engine` runs a batch of fewer than
:data:`~formationlab.lanes.MIN_TEAMS` teams here when the lanes could run it but for their
number (:func:`solo_apply`): unicycle teams with exact ticks under a built-in law, without
latency, loss, noise, sequential updates, failures or joins — a single run from the CLI, a
live session, a small comparison. The general kernel calls the robot model and the law
through function pointers, with arrays crossing each call (their reference counts were 30 %
of a tick of five robots, docs/benchmarks.md); here every formula is inlined into one loop
per robot, each robot's values held in registers.

The results are the general kernel's (and the lanes'), bit for bit
(``tests/test_plain_kernels.py``): each value goes through the same compiled formulas in the
same order (:func:`~formationlab.engine.desired_point`, the laws' ``coupled_nu``,
``passivity_nu`` and ``saturated_nu``, :func:`~formationlab.models.unicycle.hand_kinematics`,
:func:`~formationlab.models.unicycle.inversion`, the lanes' quadrature row and
:func:`~formationlab.models.unicycle.held_xy`). A live session may therefore move between the
kernels from one chunk to the next.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from formationlab.engine import EngineCarry, EngineInputs, _offset_at, _trigger_met, desired_point
from formationlab.lanes import _PAR, MIN_TEAMS, _law_kind, _piece_row, _stage, lanes_apply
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
    TI_FEEDFORWARD,
    TI_FRAME,
    TI_N_SWITCH,
)
from formationlab.models.unicycle import hand_kinematics, held_xy, inversion

__all__ = ["run_solo", "solo_apply"]

_M, _J, _L, _FMAX, _TMAX, _MA, _JA, _LA = range(len(_PAR))


def solo_apply(inp: EngineInputs, carry: EngineCarry) -> bool:
    """Whether the batch ``inp``, resumed from ``carry``, runs here: what
    :func:`~formationlab.lanes.lanes_apply` asks of a batch, but fewer than
    :data:`~formationlab.lanes.MIN_TEAMS` teams.

    Examples
    --------
    >>> from formationlab.bench import Case, engine_inputs
    >>> from formationlab.engine import start_carry
    >>> one = engine_inputs(Case("single", n_robots=5, batch=1, duration=0.1, log_every=1),
    ...                     "coupled")
    >>> solo_apply(one, start_carry(one))
    True
    >>> lossy = engine_inputs(Case("single", n_robots=5, batch=1, duration=0.1, log_every=1,
    ...                            comms={"loss": 0.2}), "coupled")
    >>> solo_apply(lossy, start_carry(lossy))  # message loss: the general kernel
    False
    """
    return inp.team_int.shape[0] < MIN_TEAMS and lanes_apply(inp, carry, min_teams=1)


def run_solo(inp: EngineInputs, carry: EngineCarry, log: np.ndarray, k0: int, k1: int,
             r0: int) -> None:  # fmt: skip
    """Ticks ``k0 ≤ k < k1`` of every team of ``inp`` from ``carry`` (moved on in place, but
    for its tick and step) into ``log`` (the chunk's rows, from global row ``r0``), team after
    team: what the general kernel does for such a batch (:func:`solo_apply`), bit for bit.

    Examples
    --------
    What :func:`~formationlab.engine.run_engine` calls for one team of the benchmark's
    scenario (0.1 s):

    >>> from formationlab.bench import Case, engine_inputs
    >>> from formationlab.engine import _run_kernel, start_carry
    >>> from formationlab.layout import N_LOG
    >>> inp = engine_inputs(Case("single", n_robots=5, batch=1, duration=0.1, log_every=1),
    ...                     "coupled")
    >>> here, general = start_carry(inp), start_carry(inp)
    >>> log = np.empty((2, 1, inp.n_rows, 5, N_LOG))
    >>> run_solo(inp, here, log[0], 0, inp.n_ticks + 1, 0)
    >>> _run_kernel(inp, general, log[1], 0, inp.n_ticks + 1, 0)
    >>> bool(np.array_equal(here.state, general.state) and np.array_equal(log[0], log[1]))
    True
    """
    par = np.ascontiguousarray(np.asarray(inp.robot_par, dtype=np.float64)[:, :, list(_PAR)])
    runner = _RUNNERS[_law_kind(inp.law)]
    nbr_ptr = np.ascontiguousarray(inp.nbr_ptr, dtype=np.int64)  # (the teams share them)
    nbr_idx = np.ascontiguousarray(inp.nbr_idx, dtype=np.int64)
    for b in range(carry.state.shape[0]):
        runner(
            carry.state[b], par[b], np.ascontiguousarray(inp.law_params[b], dtype=np.float64),
            carry.law_state[b], nbr_ptr, nbr_idx,
            np.ascontiguousarray(inp.frames[int(inp.team_int[b, TI_FRAME])], dtype=np.float64),
            np.ascontiguousarray(inp.shapes[b], dtype=np.float64),
            np.ascontiguousarray(inp.sw_int[b], dtype=np.int64),
            np.ascontiguousarray(inp.sw_float[b], dtype=np.float64),
            np.ascontiguousarray(inp.sw_geom[b], dtype=np.float64),
            np.ascontiguousarray(inp.sw_robots[b], dtype=np.uint8),
            int(inp.team_int[b, TI_FEEDFORWARD]) != 0, int(inp.team_int[b, TI_N_SWITCH]),
            float(inp.team_float[b, TF_DIVERGENCE]), float(inp.dt),
            int(inp.steps_per_tick), int(inp.n_ticks), int(inp.log_every), int(k0), int(k1),
            int(carry.step), int(r0), log[b], carry.recv_h[b], carry.recv_v[b], carry.status[b],
            carry.fire_time[b],
        )  # fmt: skip
    carry.history[:, 0] = carry.state  # the latest measurement: the true state (no noise)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _solo_team(
    law_kind, st, par, gains, ls, nbr_ptr, nbr_idx, frame, shapes, sw_int, sw_float, sw_geom,
    sw_robots, feedforward, n_switch, divergence, dt, steps_per_tick, n_ticks, log_every, k0, k1,
    step0, r0, log, recv_h, recv_v, status, fire,
):  # fmt: skip
    """One team through the ticks under law ``law_kind`` (lanes._LAWS), in the general
    kernel's order of operations (engine._run_team's plain tick); ``st (N, S)`` its state.

    Inlined into one runner per law, ``law_kind`` a constant there."""
    n = st.shape[0]
    n_rows = log.shape[0]
    n_frame_steps = frame.shape[0] - 1
    h = steps_per_tick * dt
    active = status[ST_DIVERGED] <= 0.0
    n_fired = 0
    while n_fired < fire.shape[0] and not np.isnan(fire[n_fired]):
        n_fired += 1
    # one row per quantity, the robots side by side: the held ticks' quadrature (most of a
    # tick's arithmetic) runs as the lanes' loop over them, which LLVM vectorises
    cos_ = np.empty(n)
    sin_ = np.empty(n)
    v_ = np.empty(n)
    w_ = np.empty(n)
    m_ = np.empty(n)
    j_ = np.empty(n)
    force_ = np.empty(n)
    torque_ = np.empty(n)
    dx_ = np.empty(n)
    dy_ = np.empty(n)
    piece = np.empty(n, dtype=np.bool_)
    for i in range(n):
        m_[i] = par[i, _M]
        j_[i] = par[i, _J]
    off = np.zeros((n, 6))
    hand = np.empty((n, 4))
    ref = np.empty((n, 6))
    # this tick's errors and the previous tick's: what each edge delivered last
    errors = np.zeros((2, n, 4))
    pos = np.empty((n, 2))
    off1 = np.empty(6)
    held = -2  # the settled stage the slots hold
    k_done = -1
    for k in range(k0, k1):
        if not active:
            break
        step = step0 + (k - k0) * steps_per_tick
        t = step * dt
        r = k // log_every - r0
        logging = k % log_every == 0 and 0 <= r < n_rows
        fr = frame[min(step, n_frame_steps)]
        psi = fr[FR_PSI]
        c_psi = math.cos(psi)
        s_psi = math.sin(psi)
        m = n_fired
        if m < n_switch and (m == 0 or t >= fire[m - 1] + sw_float[m - 1, SF_DURATION] - 0.5 * dt):
            for i in range(n):
                pos[i, 0] = st[i, 0]
                pos[i, 1] = st[i, 1]
            if _trigger_met(m, t, pos, sw_int, sw_float, sw_geom, sw_robots):
                fire[m] = t
                n_fired = m + 1
        now = _stage(t, fire, n_fired, sw_float)
        if now < -1 or now != held:
            for i in range(n):
                _offset_at(t, i, shapes, sw_int, sw_float, fire, n_fired, off1)
                for c in range(6):
                    off[i, c] = off1[c]
        held = now
        err = errors[(k - k0) % 2]
        k_done = k
        err2 = 0.0
        for i in range(n):
            theta = st[i, 2]
            c_th = math.cos(theta)
            s_th = math.sin(theta)
            cos_[i] = c_th
            sin_[i] = s_th
            v_[i] = st[i, 3]
            w_[i] = st[i, 4]
            hx, hy, hvx, hvy = hand_kinematics(st[i, 0], st[i, 1], st[i, 3], st[i, 4],
                                               par[i, _L], c_th, s_th)  # fmt: skip
            r_0, r_1, r_2, r_3, r_4, r_5 = desired_point(
                fr[FR_PX], fr[FR_PY], fr[FR_VX], fr[FR_VY], fr[FR_AX], fr[FR_AY],
                fr[FR_PSI_DOT], fr[FR_PSI_DDOT], c_psi, s_psi, off[i, 0], off[i, 1], off[i, 2],
                off[i, 3], off[i, 4], off[i, 5],
            )  # fmt: skip
            ex = hx - r_0
            ey = hy - r_1
            err2 += ex * ex + ey * ey
            err[i, 0] = ex
            err[i, 1] = ey
            err[i, 2] = hvx - r_2 if feedforward else hvx
            err[i, 3] = hvy - r_3 if feedforward else hvy
            hand[i, 0] = hx
            hand[i, 1] = hy
            hand[i, 2] = hvx
            hand[i, 3] = hvy
            ref[i, 0] = r_0
            ref[i, 1] = r_1
            ref[i, 2] = r_2
            ref[i, 3] = r_3
            ref[i, 4] = r_4
            ref[i, 5] = r_5
        if logging:
            for i in range(n):
                for c in range(5):
                    log[r, i, LOG_BODY + c] = st[i, c]
                for c in range(4):
                    log[r, i, LOG_HAND + c] = hand[i, c]
                for c in range(6):
                    log[r, i, LOG_DESIRED + c] = ref[i, c]
            status[ST_ROWS] = r0 + r + 1
        e = math.sqrt(err2 / n)
        if not e <= divergence:  # also catches NaN
            status[ST_DIVERGED] = 1.0
            status[ST_DIVERGED_AT] = t
            active = False
            if k > k0:  # (else the carry holds them)
                _delivered(recv_h, recv_v, nbr_idx, errors[(k - k0 + 1) % 2])
            break
        integrate = k < n_ticks
        for i in range(n):
            if law_kind == 2:  # Σ_j tanh(k (h̃_i − h̃_j)), per axis
                d0 = 0.0
                d1 = 0.0
                for e_ in range(nbr_ptr[i], nbr_ptr[i + 1]):
                    j = nbr_idx[e_]
                    d0 += math.tanh(gains[3] * (err[i, 0] - err[j, 0]))
                    d1 += math.tanh(gains[3] * (err[i, 1] - err[j, 1]))
                d2 = d3 = 0.0
            else:  # Σ_j (e_i − e_j) = deg·e_i − Σ_j e_j
                deg = nbr_ptr[i + 1] - nbr_ptr[i]
                d0 = deg * err[i, 0]
                d1 = deg * err[i, 1]
                d2 = deg * err[i, 2]
                d3 = deg * err[i, 3]
                for e_ in range(nbr_ptr[i], nbr_ptr[i + 1]):
                    j = nbr_idx[e_]
                    d0 -= err[j, 0]
                    d1 -= err[j, 1]
                    d2 -= err[j, 2]
                    d3 -= err[j, 3]
            if law_kind == 0:
                nx, ny = coupled_nu(gains, err[i, 0], err[i, 1], err[i, 2], err[i, 3], d0, d1,
                                    d2, d3)  # fmt: skip
            elif law_kind == 1:
                nx, ny, y0, y1 = passivity_nu(gains, err[i, 0], err[i, 1], err[i, 2], err[i, 3],
                                              d0, d1, ls[i, 0], ls[i, 1])  # fmt: skip
                ls[i, 0] = y0
                ls[i, 1] = y1
            else:
                nx = saturated_nu(gains, err[i, 0], err[i, 2], d0)
                ny = saturated_nu(gains, err[i, 1], err[i, 3], d1)
            if feedforward:
                nx = nx + ref[i, 4]
                ny = ny + ref[i, 5]
            force, torque = inversion(nx, ny, v_[i], w_[i], cos_[i], sin_[i], par[i, _MA],
                                      par[i, _JA], par[i, _LA])  # fmt: skip
            force = min(par[i, _FMAX], max(-par[i, _FMAX], force))
            torque = min(par[i, _TMAX], max(-par[i, _TMAX], torque))
            force_[i] = force
            torque_[i] = torque
            if logging:
                log[r, i, LOG_F] = force
                log[r, i, LOG_TAU] = torque
                log[r, i, LOG_NU] = nx
                log[r, i, LOG_NU + 1] = ny
        if integrate:
            _piece_row(v_, w_, cos_, sin_, m_, j_, force_, torque_, h, dx_, dy_, piece)
            for i in range(n):
                acc = force_[i] / m_[i]
                alpha = torque_[i] / j_[i]
                th0 = st[i, 2]
                v0 = v_[i]
                w0 = w_[i]
                if piece[i]:
                    dx = dx_[i]
                    dy = dy_[i]
                else:
                    dx, dy = held_xy(cos_[i], sin_[i], th0, v0, w0, acc, alpha, 0.0, h)
                st[i, 0] += dx
                st[i, 1] += dy
                st[i, 2] = th0 + h * (w0 + 0.5 * alpha * h)
                st[i, 3] = v0 + acc * h
                st[i, 4] = w0 + alpha * h
        status[ST_TICKS] = k
    if active and k_done >= k0:
        _delivered(recv_h, recv_v, nbr_idx, errors[(k_done - k0) % 2])


@nb.njit(cache=True, inline="always", error_model="numpy")
def _delivered(recv_h, recv_v, nbr_idx, err):
    """The team's messages as each edge delivered them: the errors ``err`` (no loss: every
    message arrives)."""
    for e in range(nbr_idx.shape[0]):
        j = nbr_idx[e]
        recv_h[e, 0] = err[j, 0]
        recv_h[e, 1] = err[j, 1]
        recv_v[e, 0] = err[j, 2]
        recv_v[e, 1] = err[j, 3]


# One compiled runner per law: the law is a constant in each (as in the lanes). Without the
# GIL: a live session sums the last chunk's metrics in its own thread meanwhile.
@nb.njit(cache=True, nogil=True, error_model="numpy")
def _solo_coupled(st, par, gains, ls, nbr_ptr, nbr_idx, frame, shapes, sw_int, sw_float,
                  sw_geom, sw_robots, feedforward, n_switch, divergence, dt, steps_per_tick,
                  n_ticks, log_every, k0, k1, step0, r0, log, recv_h, recv_v, status,
                  fire):  # fmt: skip
    _solo_team(0, st, par, gains, ls, nbr_ptr, nbr_idx, frame, shapes, sw_int, sw_float,
               sw_geom, sw_robots, feedforward, n_switch, divergence, dt, steps_per_tick,
               n_ticks, log_every, k0, k1, step0, r0, log, recv_h, recv_v, status,
               fire)  # fmt: skip


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _solo_passivity(st, par, gains, ls, nbr_ptr, nbr_idx, frame, shapes, sw_int, sw_float,
                    sw_geom, sw_robots, feedforward, n_switch, divergence, dt, steps_per_tick,
                    n_ticks, log_every, k0, k1, step0, r0, log, recv_h, recv_v, status,
                    fire):  # fmt: skip
    _solo_team(1, st, par, gains, ls, nbr_ptr, nbr_idx, frame, shapes, sw_int, sw_float,
               sw_geom, sw_robots, feedforward, n_switch, divergence, dt, steps_per_tick,
               n_ticks, log_every, k0, k1, step0, r0, log, recv_h, recv_v, status,
               fire)  # fmt: skip


@nb.njit(cache=True, nogil=True, error_model="numpy")
def _solo_saturated(st, par, gains, ls, nbr_ptr, nbr_idx, frame, shapes, sw_int, sw_float,
                    sw_geom, sw_robots, feedforward, n_switch, divergence, dt, steps_per_tick,
                    n_ticks, log_every, k0, k1, step0, r0, log, recv_h, recv_v, status,
                    fire):  # fmt: skip
    _solo_team(2, st, par, gains, ls, nbr_ptr, nbr_idx, frame, shapes, sw_int, sw_float,
               sw_geom, sw_robots, feedforward, n_switch, divergence, dt, steps_per_tick,
               n_ticks, log_every, k0, k1, step0, r0, log, recv_h, recv_v, status,
               fire)  # fmt: skip


_RUNNERS = (_solo_coupled, _solo_passivity, _solo_saturated)
