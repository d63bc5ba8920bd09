"""The stepping kernel: a batch of teams, each moved by its robot model under a sampled controller.

One compiled function, :func:`_run_teams`, runs every team of a batch in parallel (``prange``
over teams, each team's run :func:`_run_team`, which a batch of one team calls directly; a
team is simulated serially, so its random stream is deterministic whatever the thread count).
The law and the robot model's four functions are passed in as first-class function values, so
the kernel is compiled once with an explicit signature, cached on disk, and shared by every law
and every model. Array layouts are in :mod:`formationlab.layout`.

Per control tick ``k`` (physics step ``n = k·P``, ``P = control_period/dt``):

1. evaluate the next armed formation switch on the robots' true positions;
2. compute every robot's desired hand point, velocity and acceleration (frame table + slot
   offsets, morphing when a switch is under way) and check for divergence;
3. for each robot: read its own (possibly delayed, noisy) measurement and the errors its
   neighbours sent (delayed, possibly lost → hold last value), call the law, add the
   feed-forward, linearize at the measured state and clip to the actuator limits (the
   robot model's ``actuate``);
4. integrate with the inputs held (the robot model's ``advance``). ``synchronous``: every
   robot's measurement and message is taken first, from one snapshot, then the team goes
   through law → linearization → integration in cache-sized blocks; ``sequential``: each robot
   measures, reads and moves in turn, so later robots see the earlier ones moved.

The engine knows arrays only; :mod:`formationlab.compiled` builds them from a scenario.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
from numba import types
from numba.core.errors import NumbaPerformanceWarning
from numba.core.types import WrapperAddressProtocol

from formationlab.laws.base import LAW_SIGNATURE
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
    MAX_STATE,
    MODE_STOP,
    MODE_VANISH,
    N_LOG,
    N_STATUS,
    N_U,
    RO_APPEAR,
    RO_FAIL,
    RO_MODE,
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
    ST_DIVERGED,
    ST_DIVERGED_AT,
    ST_ROWS,
    ST_TICKS,
    SW_NEAR,
    SW_TIME,
    TF_AVOID_ACCEL,
    TF_AVOID_DIST,
    TF_DIVERGENCE,
    TF_LOSS,
    TF_NOISE,
    TF_REFORM,
    TF_REST,
    TI_FEEDFORWARD,
    TI_FRAME,
    TI_LAT_NBR,
    TI_LAT_OWN,
    TI_N_STAGES,
    TI_N_SWITCH,
    TI_RESILIENT,
    TI_SEED,
    TI_SEQUENTIAL,
    U_F,
    U_TAU,
)
from formationlab.models.base import (
    ACTUATE_SIGNATURE,
    ADVANCE_SIGNATURE,
    HAND_SIGNATURE,
    VIEW_SIGNATURE,
)
from formationlab.rng import LOSS, NOISE, normal, uniform

__all__ = [
    "KERNEL_SIGNATURE",
    "EngineCarry",
    "EngineInputs",
    "EngineOutputs",
    "desired_rows",
    "history_depth",
    "kernel_for",
    "log_rows",
    "run_engine",
    "start_carry",
]

_f8_2 = types.float64[:, ::1]
_f8_3 = types.float64[:, :, ::1]
_f8_4 = types.float64[:, :, :, ::1]
_i8_1 = types.int64[::1]
_i8_2 = types.int64[:, ::1]
_i8_3 = types.int64[:, :, ::1]
_u1_3 = types.uint8[:, :, ::1]

KERNEL_SIGNATURE = types.void(
    _f8_3,  # state (B, N, S), in: initial, out: final
    _f8_3,  # robot_par (B, N, P): the robot model's packed parameters
    types.FunctionType(HAND_SIGNATURE),  # robot model: hand point and velocity
    types.FunctionType(ACTUATE_SIGNATURE),  # robot model: linearization + limits
    types.FunctionType(ADVANCE_SIGNATURE),  # robot model: integration with held inputs
    types.FunctionType(VIEW_SIGNATURE),  # robot model: the log's body columns
    types.FunctionType(LAW_SIGNATURE),  # law
    _f8_2,  # law_params (B, P)
    _f8_3,  # law_state (B, N, S)
    _i8_1,  # nbr_ptr (N + 1)
    _i8_1,  # nbr_idx (E)
    _f8_3,  # frames (F, n_steps + 1, N_FRAME)
    _f8_4,  # shapes (B, K, N, 2)
    _i8_3,  # sw_int (B, S, N_SW_INT)
    _f8_3,  # sw_float (B, S, N_SW_FLOAT)
    _f8_4,  # sw_geom (B, S, G, 4) segments x0, y0, x1, y1
    _u1_3,  # sw_robots (B, S, N)
    _i8_2,  # team_int (B, N_TEAM_INT)
    _f8_2,  # team_float (B, N_TEAM_FLOAT)
    types.float64,  # dt
    types.int64,  # steps per tick
    types.int64,  # n_ticks of the whole run (the last tick logs but does not integrate)
    types.int64,  # log_every
    types.int64,  # k0: the first control tick to run
    types.int64,  # k1: run ticks k0 ≤ k < k1 (k1 ≤ n_ticks + 1)
    types.int64,  # step0: the physics step of tick k0
    types.int64,  # r0: the global log row of log[:, 0]
    _f8_4,  # log (B, rows, N, N_LOG), rows r0 … r0 + rows − 1
    _f8_4,  # carried: measurement history (B, depth, N, S), a ring over physics steps
    _f8_3,  # carried: received position errors (B, E, 2), held when a message is lost
    _f8_3,  # carried: received velocity errors (B, E, 2)
    _f8_2,  # carried: status (B, N_STATUS)
    _f8_2,  # carried: fire_time (B, S), NaN for a switch that has not fired
    _i8_3,  # view_tick (B, N, M): the ticks each robot's view of the team changes at
    _i8_3,  # view_id (B, N, M): the view from then on
    _i8_3,  # view_ptr (B, V, N + 1): each view's neighbour lists (CSR) …
    _i8_3,  # view_idx (B, V, E_max)
    _i8_3,  # view_edge (B, V, E_max): … and the edge of nbr_idx each is received over
    _i8_2,  # view_mask (B, V): the robots each view holds in the team (bit r: robot r)
    _i8_3,  # roster (B, N, 3): step a robot appears at, step it fails at, how it fails
    _f8_3,  # radius (B, N, 2): disc radius, and it plus the hand's offset from the body
    _i8_2,  # edge_draw (B, E): the number each edge of nbr_idx draws its losses under
)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _quintic(u):
    """C² smoothstep σ = 10u³ − 15u⁴ + 6u⁵ and its first two derivatives."""
    if u <= 0.0:
        return 0.0, 0.0, 0.0
    if u >= 1.0:
        return 1.0, 0.0, 0.0
    u2 = u * u
    return (
        u2 * u * (10.0 + u * (-15.0 + 6.0 * u)),
        30.0 * u2 * (1.0 - u) * (1.0 - u),
        60.0 * u * (1.0 - u) * (1.0 - 2.0 * u),
    )


@nb.njit(cache=True, inline="always", error_model="numpy")
def _offset_at(t, j, shapes_b, sw_int_b, sw_float_b, fire_b, n_fired, out):
    """Slot offset of robot j at time t and its two time derivatives → out[0:6]."""
    s = n_fired - 1
    while s >= 0 and fire_b[s] > t:
        s -= 1
    if s < 0:
        out[0] = shapes_b[0, j, 0]
        out[1] = shapes_b[0, j, 1]
        out[2] = out[3] = out[4] = out[5] = 0.0
        return
    to = sw_int_b[s, SI_TARGET]
    frm = sw_int_b[s - 1, SI_TARGET] if s > 0 else 0
    duration = sw_float_b[s, SF_DURATION]
    sig, dsig, ddsig = _quintic((t - fire_b[s]) / duration)
    for a in range(2):
        delta = shapes_b[to, j, a] - shapes_b[frm, j, a]
        out[a] = shapes_b[frm, j, a] + sig * delta
        out[2 + a] = dsig / duration * delta
        out[4 + a] = ddsig / (duration * duration) * delta


@nb.njit(cache=True, inline="always", error_model="numpy")
def desired_point(px, py, vx, vy, ax_f, ay_f, w, wd, c, s, d0, d1, d2, d3, d4, d5):
    """Desired hand point, velocity, acceleration ``(6 values)`` of the frame point ``p`` with
    its velocity and acceleration, heading ``ψ`` (``c, s = cos ψ, sin ψ``), turn rate and
    acceleration ``w, wd``, and a slot offset ``d`` with its two time derivatives:

    h^d = p + R d;  ḣ^d = ṗ + ψ̇ R J d + R ḋ;
    ḧ^d = p̈ + ψ̈ R J d − ψ̇² R d + 2 ψ̇ R J ḋ + R d̈   (J = rotation by +90°).

    The one formula of the plain tick (:func:`_desired`) and of the lanes' tick
    (:mod:`formationlab.lanes`).
    """
    rx = c * d0 - s * d1
    ry = s * d0 + c * d1
    qx = c * d2 - s * d3
    qy = s * d2 + c * d3
    ax = c * d4 - s * d5
    ay = s * d4 + c * d5
    return (
        px + rx,
        py + ry,
        vx - w * ry + qx,
        vy + w * rx + qy,
        ax_f - wd * ry - w * w * rx - 2.0 * w * qy + ax,
        ay_f + wd * rx - w * w * ry + 2.0 * w * qx + ay,
    )


@nb.njit(cache=True, inline="always", error_model="numpy")
def _desired(row, c, s, off, out):
    """Desired hand point, velocity, acceleration from the frame row and a slot offset
    (:func:`desired_point`) → ``out[0:6]``."""
    out[0], out[1], out[2], out[3], out[4], out[5] = desired_point(
        row[FR_PX], row[FR_PY], row[FR_VX], row[FR_VY], row[FR_AX], row[FR_AY],
        row[FR_PSI_DOT], row[FR_PSI_DDOT], c, s, off[0], off[1], off[2], off[3], off[4],
        off[5],
    )  # fmt: skip


@nb.njit(cache=True, inline="always", error_model="numpy")
def _reference_error(i, row, c, s, off, ref, ref_now, hand_now):
    """Robot i's desired hand point, velocity and acceleration (:func:`_desired`) into
    ``ref_now[i]``; returns its squared hand-point error (a term of the formation error)."""
    _desired(row, c, s, off, ref)
    for q in range(6):
        ref_now[i, q] = ref[q]
    ex = hand_now[i, 0] - ref[0]
    ey = hand_now[i, 1] - ref[1]
    return ex * ex + ey * ey


@nb.njit(cache=True, error_model="numpy")
def desired_rows(frame, offsets):
    """Desired hand point, velocity, acceleration ``(R, N, 6)`` for static offsets ``(N, 2)``
    at frame rows ``(R, N_FRAME)``: the kernel's own formula, for code outside the kernel.

    Examples
    --------
    >>> from formationlab.layout import FR_PSI, FR_PSI_DOT, FR_PX, N_FRAME
    >>> frame = np.zeros((1, N_FRAME))
    >>> frame[0, FR_PX], frame[0, FR_PSI], frame[0, FR_PSI_DOT] = 1.0, np.pi / 2, 0.5
    >>> desired_rows(frame, np.array([[2.0, 0.0]])).round(12).tolist()  # h_d, its velocity, accel
    [[[1.0, 2.0, -1.0, 0.0, -0.0, -0.5]]]
    """
    out = np.empty((frame.shape[0], offsets.shape[0], 6))
    off = np.zeros(6)
    for r in range(frame.shape[0]):
        row = frame[r]
        c = math.cos(row[FR_PSI])
        s = math.sin(row[FR_PSI])
        for j in range(offsets.shape[0]):
            off[0] = offsets[j, 0]
            off[1] = offsets[j, 1]
            _desired(row, c, s, off, out[r, j])
    return out


@nb.njit(cache=True, error_model="numpy")
def _point_segments_distance(px, py, geom, n_geom):
    best = math.inf
    for g in range(n_geom):
        x0 = geom[g, 0]
        y0 = geom[g, 1]
        ex = geom[g, 2] - x0
        ey = geom[g, 3] - y0
        length2 = ex * ex + ey * ey
        u = 0.0
        if length2 > 0.0:
            u = min(1.0, max(0.0, ((px - x0) * ex + (py - y0) * ey) / length2))
        dx = px - x0 - u * ex
        dy = py - y0 - u * ey
        best = min(best, math.sqrt(dx * dx + dy * dy))
    return best


@nb.njit(cache=True, error_model="numpy")
def _trigger_met(s, t, pos, sw_int_b, sw_float_b, sw_geom_b, sw_robots_b):
    """Whether switch s's trigger holds at time t for the robots at ``pos``."""
    return _trigger_holds(s, t, pos, sw_robots_b[s], sw_int_b, sw_float_b, sw_geom_b)


@nb.njit(cache=True, error_model="numpy")
def _trigger_holds(s, t, pos, robots, sw_int_b, sw_float_b, sw_geom_b):
    """Switch s's trigger tested on the robots k with ``robots[k]`` set."""
    kind = sw_int_b[s, SI_KIND]
    if kind == SW_TIME:
        return t >= sw_float_b[s, SF_TIME]
    radius = sw_float_b[s, SF_RADIUS]
    for k in range(pos.shape[0]):
        if robots[k] == 0:
            continue
        if kind == SW_NEAR:
            d = _point_segments_distance(pos[k, 0], pos[k, 1], sw_geom_b[s], sw_int_b[s, SI_NGEOM])
            if not d <= radius:
                return False
        else:
            along = (pos[k, 0] - sw_float_b[s, SF_PX]) * sw_float_b[s, SF_NX] + (
                pos[k, 1] - sw_float_b[s, SF_PY]
            ) * sw_float_b[s, SF_NY]
            if not along >= radius:
                return False
    return True


@nb.njit(cache=True, inline="always", error_model="numpy")
def _integrate(i0, i1, st, rp, u, advance, dt, steps, step, hist, depth, trace, buffered, noise,
               noisy, seed):  # fmt: skip
    """Advance robots i0…i1−1 over one control period with their inputs held (zero-order
    hold), and record what their sensors report: every physics step with latency, else the
    final state."""
    advance(rp, st, u, dt, steps, i0, i1, trace)
    for i in range(i0, i1):
        if buffered:
            for q in range(steps):
                at = step + q + 1
                _store_measurement(hist, at % depth, i, trace[i, q], noise, noisy, seed, at)
        else:
            _store_measurement(hist, 0, i, st[i], noise, noisy, seed, step + steps)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _store_measurement(hist, slot, i, state, noise, noisy, seed, at):
    """What robot i's sensors report at physics step ``at``: the true state plus Gaussian
    noise, a pure function of (seed, at, i, column) (:mod:`formationlab.rng`)."""
    for c in range(state.shape[0]):
        hist[slot, i, c] = state[c]
    if noisy:
        for c in range(state.shape[0]):
            if noise[c] > 0.0:
                hist[slot, i, c] += noise[c] * normal(seed, NOISE, at, i * MAX_STATE + c)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _measure(j, at, now, noisy, hist, depth, rp, hand, st, hand_now, hv_all, hv, meas):
    """Robot j's sensors at physics step ``at`` → its state meas[j] and hand point hv."""
    if at == now and not noisy:
        # the measurement is the true state at this tick: reuse what the tick computed
        for c in range(st.shape[1]):
            meas[j, c] = st[j, c]
        for q in range(4):
            hv[q] = hand_now[j, q]
    else:
        slot = at % depth
        for c in range(st.shape[1]):
            meas[j, c] = hist[slot, j, c]
        hand(rp, meas, j, j + 1, hv_all)
        for q in range(4):
            hv[q] = hv_all[j, q]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _errors(j, hv, ref, feedforward, err):
    """Robot j's errors from its measured hand point and its reference → err[j]. With
    feed-forward off the velocity part is the absolute hand velocity (the literal paper form)."""
    err[j, 0] = hv[0] - ref[0]
    err[j, 1] = hv[1] - ref[1]
    if feedforward:
        err[j, 2] = hv[2] - ref[2]
        err[j, 3] = hv[3] - ref[3]
    else:
        err[j, 2] = hv[2]
        err[j, 3] = hv[3]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _sample(
    j, at, now, noisy, feedforward, hist, depth, rp, hand, st, hand_now, ref_now, frames,
    frame_id, n_frame_steps, dt, shapes_b, sw_int_b, sw_float_b, fire_b, n_fired, off, ref,
    hv_all, hv, err, meas,
):  # fmt: skip
    """Robot j's measurement at physics step ``at`` → its state meas[j] and errors err[j].

    Samples from before t = 0 are the initial measurement.
    """
    _measure(j, at, now, noisy, hist, depth, rp, hand, st, hand_now, hv_all, hv, meas)
    if at == now:
        for q in range(4):
            ref[q] = ref_now[j, q]
    else:
        row = frames[frame_id, min(at, n_frame_steps)]
        _offset_at(at * dt, j, shapes_b, sw_int_b, sw_float_b, fire_b, n_fired, off)
        _desired(row, math.cos(row[FR_PSI]), math.sin(row[FR_PSI]), off, ref)
    _errors(j, hv, ref, feedforward, err)


#: Robots per block in the synchronous law/actuate/integrate pass (fits the L1/L2 caches).
_BLOCK = 256


@nb.njit(cache=True, inline="always", error_model="numpy")
def _receive(edge, j, k, loss, nb_err, recv_h, recv_v, seed):
    """Robot j's message over ``edge`` at tick k arrives, unless lost (then the last one is
    kept); whether it is lost is a pure function of (seed, k, edge)."""
    if k == 0 or loss <= 0.0 or uniform(seed, LOSS, k, edge) >= loss:
        recv_h[edge, 0] = nb_err[j, 0]
        recv_h[edge, 1] = nb_err[j, 1]
        recv_v[edge, 0] = nb_err[j, 2]
        recv_v[edge, 1] = nb_err[j, 3]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _receive_drawn(edge, draw, j, k, loss, nb_err, recv_h, recv_v, seed):
    """:func:`_receive`, its loss drawn under the number ``draw`` (a team with failures
    receives over the complete graph; each edge of its topology keeps the plain run's draws)."""
    if k == 0 or loss <= 0.0 or uniform(seed, LOSS, k, draw) >= loss:
        recv_h[edge, 0] = nb_err[j, 0]
        recv_h[edge, 1] = nb_err[j, 1]
        recv_v[edge, 0] = nb_err[j, 2]
        recv_v[edge, 1] = nb_err[j, 3]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _log_inputs(log, b, r, u, nu):
    """The tick's inputs of every robot of team b into log row r: F, τ and ν."""
    for i in range(u.shape[0]):
        log[b, r, i, LOG_F] = u[i, U_F]
        log[b, r, i, LOG_TAU] = u[i, U_TAU]
        log[b, r, i, LOG_NU] = nu[i, 0]
        log[b, r, i, LOG_NU + 1] = nu[i, 1]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _own_errors(i, own_err, eh, ev):
    eh[i, 0] = own_err[i, 0]
    eh[i, 1] = own_err[i, 1]
    ev[i, 0] = own_err[i, 2]
    ev[i, 1] = own_err[i, 3]


@nb.njit(cache=True, inline="always", error_model="numpy")
def _actuate(i0, i1, nu, ref_now, own_meas, rp, u, feedforward, actuate):
    """Feed-forward, then the robot model's linearization at the measured states and limits."""
    if feedforward:
        for q in range(i0, i1):
            nu[q, 0] += ref_now[q, 4]
            nu[q, 1] += ref_now[q, 5]
    actuate(rp, own_meas, nu, u, i0, i1)


# --------------------------------------------------------------------------- failures and joins
# (formationlab.failures): each robot follows its own view of the team — its slot in that
# view's formation, its neighbours in that view's topology — from the tick the membership
# protocol says its view changed; a robot that has failed or not yet joined is not driven.


@nb.njit(cache=True, inline="always", error_model="numpy")
def _view_offset(t, j, m, vt, vi, n_stages, reform, period, shapes_b, swi, swf, fire_b,
                 n_fired, out, tmp):  # fmt: skip
    """Robot j's slot offset and derivatives at t in its view entry m, morphing (quintic,
    over ``reform`` seconds) from the previous view's slot after a change."""
    v = vi[j, m]
    _offset_at(t, j, shapes_b[v * n_stages : (v + 1) * n_stages], swi, swf, fire_b, n_fired,
               out)  # fmt: skip
    if m == 0:
        return
    u = (t - vt[j, m] * period) / reform
    if u >= 1.0:
        return
    pv = vi[j, m - 1]
    _offset_at(t, j, shapes_b[pv * n_stages : (pv + 1) * n_stages], swi, swf, fire_b, n_fired,
               tmp)  # fmt: skip
    sig, dsig, ddsig = _quintic(u)
    for a in range(2):
        d0 = out[a] - tmp[a]
        d1 = out[2 + a] - tmp[2 + a]
        d2 = out[4 + a] - tmp[4 + a]
        out[a] = tmp[a] + sig * d0
        out[2 + a] = tmp[2 + a] + dsig / reform * d0 + sig * d1
        out[4 + a] = (
            tmp[4 + a] + ddsig / (reform * reform) * d0 + 2.0 * dsig / reform * d1 + sig * d2
        )


@nb.njit(cache=True, error_model="numpy")
def _view_sample(
    j, at, now, m_now, noisy, feedforward, hist, depth, rp, hand, st, hand_now, ref_now,
    frames, frame_id, n_frame_steps, dt, steps_per_tick, shapes_b, swi, swf, fire_b, n_fired,
    vt, vi, n_stages, reform, off, tmp, ref, hv_all, hv, err, meas,
):  # fmt: skip
    """:func:`_sample` for a robot following its own view: the reference of a delayed sample
    is its slot in the view it held then."""
    _measure(j, at, now, noisy, hist, depth, rp, hand, st, hand_now, hv_all, hv, meas)
    if at == now:
        for q in range(4):
            ref[q] = ref_now[j, q]
    else:
        m = m_now
        while m > 0 and vt[j, m] * steps_per_tick > at:
            m -= 1
        row = frames[frame_id, min(at, n_frame_steps)]
        _view_offset(at * dt, j, m, vt, vi, n_stages, reform, dt * steps_per_tick, shapes_b,
                     swi, swf, fire_b, n_fired, off, tmp)  # fmt: skip
        _desired(row, math.cos(row[FR_PSI]), math.sin(row[FR_PSI]), off, ref)
    _errors(j, hv, ref, feedforward, err)


@nb.njit(cache=True, error_model="numpy")
def _trigger_met_working(s, t, pos, working, sw_int_b, sw_float_b, sw_geom_b, sw_robots_b):
    """:func:`_trigger_met` over the listed robots that still work; over every working robot
    when none of the listed ones does (a failed robot never reaches the door)."""
    robots = np.zeros(pos.shape[0], dtype=np.uint8)
    listed = False
    for k in range(pos.shape[0]):
        if sw_robots_b[s, k] != 0 and working[k]:
            robots[k] = 1
            listed = True
    if not listed:
        for k in range(pos.shape[0]):
            robots[k] = 1 if working[k] else 0
    return _trigger_holds(s, t, pos, robots, sw_int_b, sw_float_b, sw_geom_b)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _avoid(i, n, st, own_err, ref_now, feedforward, ro, step, mask, radius, reach, accel, nu):
    """Keep robot i clear of every stopped robot its view leaves out.

    A safety filter on the hand point (its disc, grown by the hand's offset from the body,
    ``radius[i, 1]``, must stay off the stopped robot's disc): with h the gap and ḣ its rate,
    the smallest change of ν that gives ḧ ≥ −2λḣ − λ²h (a second-order control barrier
    function, λ² = 2·accel/reach), so the gap cannot close; and, inside ``reach``, a push of
    at most ``accel`` along the obstacle, the way robot i wants to go, so it goes round.
    """
    lam = math.sqrt(2.0 * accel / reach)
    hx = own_err[i, 0] + ref_now[i, 0]
    hy = own_err[i, 1] + ref_now[i, 1]
    hvx = own_err[i, 2] + (ref_now[i, 2] if feedforward else 0.0)
    hvy = own_err[i, 3] + (ref_now[i, 3] if feedforward else 0.0)
    for f in range(n):
        if f == i or ro[f, RO_MODE] != MODE_STOP or step < ro[f, RO_FAIL] or (mask >> f) & 1:
            continue
        dx = hx - st[f, 0]
        dy = hy - st[f, 1]
        dist = math.sqrt(dx * dx + dy * dy)
        if not dist > 0.0:
            continue
        nx = dx / dist
        ny = dy / dist
        gap = dist - radius[i, 1] - radius[f, 0]
        rate = hvx * nx + hvy * ny
        total = (nu[i, 0] + ref_now[i, 4]) * nx + (nu[i, 1] + ref_now[i, 5]) * ny
        bound = -2.0 * lam * rate - lam * lam * gap
        if total < bound:
            nu[i, 0] += (bound - total) * nx
            nu[i, 1] += (bound - total) * ny
        if gap < reach:
            s = min(1.0, 1.0 - gap / reach)
            tx = -ny
            ty = nx
            wx = ref_now[i, 0] - hx  # towards its slot, else along its desired velocity
            wy = ref_now[i, 1] - hy
            side = tx * wx + ty * wy
            if abs(side) < 1e-3:
                side = tx * ref_now[i, 2] + ty * ref_now[i, 3]
            if side < 0.0:
                tx = -tx
                ty = -ty
            nu[i, 0] += accel * s * s * tx
            nu[i, 1] += accel * s * s * ty


@nb.njit(cache=True, error_model="numpy")
def _resilient_tick(
    b, k, step, t, row, c_psi, s_psi, n_fired, n_switch, st, rp, hand, actuate, advance, view,
    law, params, ls, nbr_ptr, nbr_idx, frames, frame_id, n_frame_steps, shapes_b, swi, swf,
    swg, swr, fire_b, dt, steps_per_tick, n_ticks, log_every, r0, log, hist, depth, buffered,
    trace, recv_h, recv_v, status, threshold, lat_own, lat_nbr, loss, noise, noisy, seed,
    feedforward, vt, vi, vp, vx, ve, vm, ro, radius, draws, n_stages, reform, reach, accel, rest,
    mcur, working, act_ptr, act_idx, act_h, act_v, ref_now, hand_now, off, tmp, ref, hv,
    hv_all, body, pos, own_err, own_meas, nb_err, nb_meas, eh, ev, nu, u,
):  # fmt: skip
    """One control tick of a team whose robots fail or join; returns (switches fired,
    diverged)."""
    n = st.shape[0]
    n_state = st.shape[1]
    n_rows = log.shape[1]
    nan = np.nan
    for i in range(n):
        while mcur[i] + 1 < vt.shape[1] and vt[i, mcur[i] + 1] <= k:
            mcur[i] += 1
        if ro[i, RO_FAIL] == step:  # stops dead
            for c in range(n_state):
                st[i, c] *= rest[c]
        working[i] = ro[i, RO_APPEAR] <= step < ro[i, RO_FAIL]

    # 1. formation planning, on the robots that still work
    if n_fired < n_switch:
        armed = n_fired == 0 or t >= fire_b[n_fired - 1] + swf[n_fired - 1, SF_DURATION] - 0.5 * dt
        if armed:
            for i in range(n):
                pos[i, 0] = st[i, 0]
                pos[i, 1] = st[i, 1]
            if _trigger_met_working(n_fired, t, pos, working, swi, swf, swg, swr):
                fire_b[n_fired] = t
                n_fired += 1

    # 2. references of the working robots, the log, divergence over them
    err2 = 0.0
    n_in = 0
    r = k // log_every - r0
    logging = k % log_every == 0 and 0 <= r < n_rows
    period = dt * steps_per_tick
    hand(rp, st, 0, n, hand_now)
    if logging:
        view(rp, st, 0, n, body)
    at_nbr = max(step - lat_nbr, 0)
    for i in range(n):
        if working[i]:
            _view_offset(t, i, mcur[i], vt, vi, n_stages, reform, period, shapes_b, swi, swf,
                         fire_b, n_fired, off, tmp)  # fmt: skip
            err2 += _reference_error(i, row, c_psi, s_psi, off, ref, ref_now, hand_now)
            n_in += 1
        else:
            for q in range(6):
                ref_now[i, q] = nan
        if logging:
            shown = ro[i, RO_APPEAR] <= step and not (
                step >= ro[i, RO_FAIL] and ro[i, RO_MODE] == MODE_VANISH
            )
            for q in range(5):
                log[b, r, i, LOG_BODY + q] = body[i, q] if shown else nan
            for q in range(4):
                log[b, r, i, LOG_HAND + q] = hand_now[i, q] if shown else nan
            for q in range(6):
                log[b, r, i, LOG_DESIRED + q] = ref_now[i, q]
        if working[i] and lat_own == 0 and not noisy:
            # what it measures of itself is its true state now: no call for it
            for c in range(n_state):
                own_meas[i, c] = st[i, c]
            _errors(i, hand_now[i], ref_now[i], feedforward, own_err)
        elif working[i]:
            _view_sample(
                i, max(step - lat_own, 0), step, mcur[i], noisy, feedforward, hist, depth, rp,
                hand, st, hand_now, ref_now, frames, frame_id, n_frame_steps, dt,
                steps_per_tick, shapes_b, swi, swf, fire_b, n_fired, vt, vi, n_stages, reform,
                off, tmp, ref, hv_all, hv, own_err, own_meas,
            )  # fmt: skip
        if ro[i, RO_APPEAR] <= at_nbr < ro[i, RO_FAIL]:  # what it sends (sent before it failed)
            if lat_nbr == lat_own and working[i]:
                for q in range(4):
                    nb_err[i, q] = own_err[i, q]
            else:
                _view_sample(
                    i, at_nbr, step, mcur[i], noisy, feedforward, hist, depth, rp, hand, st,
                    hand_now, ref_now, frames, frame_id, n_frame_steps, dt, steps_per_tick,
                    shapes_b, swi, swf, fire_b, n_fired, vt, vi, n_stages, reform, off, tmp, ref,
                    hv_all, hv, nb_err, nb_meas,
                )  # fmt: skip
    if logging:
        status[b, ST_ROWS] = r0 + r + 1
    e = math.sqrt(err2 / n_in) if n_in > 0 else 0.0
    if not e <= threshold:
        status[b, ST_DIVERGED] = 1.0
        status[b, ST_DIVERGED_AT] = t
        return n_fired, True

    # 3. messages (every working robot hears every robot that sent), each robot's neighbours
    # in its own view, the law, steering round stopped robots, linearization, integration
    c = 0
    for i in range(n):
        act_ptr[i] = c
        if not working[i]:
            eh[i, 0] = eh[i, 1] = ev[i, 0] = ev[i, 1] = 0.0
            continue
        for edge in range(nbr_ptr[i], nbr_ptr[i + 1]):
            j = nbr_idx[edge]
            if ro[j, RO_APPEAR] <= at_nbr < ro[j, RO_FAIL]:
                _receive_drawn(edge, draws[edge], j, k, loss, nb_err, recv_h, recv_v, seed)
        v = vi[i, mcur[i]]
        for q in range(vp[v, i], vp[v, i + 1]):
            act_idx[c] = vx[v, q]
            edge = ve[v, q]
            act_h[c, 0] = recv_h[edge, 0]
            act_h[c, 1] = recv_h[edge, 1]
            act_v[c, 0] = recv_v[edge, 0]
            act_v[c, 1] = recv_v[edge, 1]
            c += 1
        _own_errors(i, own_err, eh, ev)
    act_ptr[n] = c
    law(params, eh, ev, act_ptr, act_idx, act_h, act_v, ls, nu, 0, n)
    for i in range(n):
        if working[i]:
            _avoid(i, n, st, own_err, ref_now, feedforward, ro, step, vm[vi[i, mcur[i]]],
                   radius, reach, accel, nu)  # fmt: skip
        else:
            nu[i, 0] = nu[i, 1] = 0.0
            for q in range(6):
                ref_now[i, q] = 0.0
            for q in range(n_state):
                own_meas[i, q] = st[i, q]
    _actuate(0, n, nu, ref_now, own_meas, rp, u, feedforward, actuate)
    for i in range(n):
        if not working[i]:
            for q in range(u.shape[1]):
                u[i, q] = 0.0
    if k < n_ticks:
        _integrate(0, n, st, rp, u, advance, dt, steps_per_tick, step, hist, depth, trace,
                   buffered, noise, noisy, seed)  # fmt: skip
    if logging:
        # a robot out of the formation has no desired point and zero inputs: that pair tells
        # it from a diverged one in the log (formationlab.metrics)
        _log_inputs(log, b, r, u, nu)
    status[b, ST_TICKS] = k
    return n_fired, False


#: numba's parallel pipeline with every conversion to a parallel loop turned off. A team's run
#: compiled this way was 1.5–1.65× faster than the same code through numba's plain pipeline
#: (one thread, one process: one team of 5 and a batch of 200; the parallel pipeline's array
#: analysis and extra simplification passes are the difference), and it has no parallel
#: region of its own, so it can be called for one team without starting any thread.
_NO_PARFORS = dict(
    comprehension=False, prange=False, setitem=False, reduction=False, numpy=False,
    stencil=False, fusion=False, inplace_binop=False,
)  # fmt: skip


# A team's whole run is its own function, compiled on its own rather than as the prange body
# of _run_teams (whose outlined body was 5–20 % slower on one thread: one team of 5, a batch
# of 200), and callable directly for a single team.
def _run_team(
    b, state, robot_par, hand, actuate, advance, view, law, law_params, law_state, nbr_ptr,
    nbr_idx, frames, shapes, sw_int, sw_float, sw_geom, sw_robots, team_int, team_float,
    dt, steps_per_tick, n_ticks, log_every, k0, k1, step0, r0, log, hist_all, recv_h_all,
    recv_v_all, status, fire_time, view_tick, view_id, view_ptr, view_idx, view_edge, view_mask,
    roster, radius, edge_draw,
):  # fmt: skip
    """Team b of :func:`_run_teams` from tick k0 to k1 (the arguments are the kernel's)."""
    if status[b, ST_DIVERGED] > 0.0:
        return  # stopped in an earlier chunk
    n = state.shape[1]
    n_state = state.shape[2]
    n_rows = log.shape[1]
    n_frame_steps = frames.shape[1] - 1
    depth = hist_all.shape[1]
    buffered = depth > 1  # every physics step is kept (some latency somewhere in the run)
    seed = np.uint64(team_int[b, TI_SEED])
    feedforward = team_int[b, TI_FEEDFORWARD] != 0
    lat_own = team_int[b, TI_LAT_OWN]
    lat_nbr = team_int[b, TI_LAT_NBR]
    sequential = team_int[b, TI_SEQUENTIAL] != 0
    frame_id = team_int[b, TI_FRAME]
    n_switch = team_int[b, TI_N_SWITCH]
    loss = team_float[b, TF_LOSS]
    threshold = team_float[b, TF_DIVERGENCE]
    noise = team_float[b, TF_NOISE : TF_NOISE + n_state].copy()
    noisy = noise.max() > 0.0
    params = law_params[b]
    st = state[b]
    rp = robot_par[b]
    ls = law_state[b]
    shapes_b = shapes[b]
    swi = sw_int[b]
    swf = sw_float[b]
    fire_b = fire_time[b]
    n_fired = 0
    while n_fired < fire_b.shape[0] and not np.isnan(fire_b[n_fired]):
        n_fired += 1

    hist = hist_all[b]
    recv_h = recv_h_all[b]
    recv_v = recv_v_all[b]
    trace = np.empty((n, steps_per_tick if buffered else 0, n_state))
    cur = np.full(n, step0, dtype=np.int64)  # physics step each robot has reached
    ref_now = np.empty((n, 6))
    hand_now = np.empty((n, 4))
    off = np.empty(6)
    ref = np.empty(6)
    hv = np.empty(4)
    hv_all = np.empty((n, 4))
    body = np.empty((n, 5))
    pos = np.empty((n, 2))
    own_err = np.empty((n, 4))
    own_meas = np.empty((n, n_state))
    nb_err = np.empty((n, 4))
    nb_meas = np.empty((n, n_state))
    nb_step = np.empty(n, dtype=np.int64)
    eh = np.empty((n, 2))
    ev = np.empty((n, 2))
    nu = np.empty((n, 2))
    u = np.zeros((n, N_U))
    if k0 == 0:
        for i in range(n):
            _store_measurement(hist, 0, i, st[i], noise, noisy, seed, 0)
    resilient = team_int[b, TI_RESILIENT] != 0
    mcur = np.zeros(n, dtype=np.int64)
    working = np.ones(n, dtype=np.bool_)
    e_all = max(1, nbr_idx.shape[0])
    act_ptr = np.zeros(n + 1, dtype=np.int64)
    act_idx = np.zeros(e_all, dtype=np.int64)
    act_h = np.zeros((e_all, 2))
    act_v = np.zeros((e_all, 2))
    tmp6 = np.empty(6)

    for k in range(k0, k1):
        step = step0 + (k - k0) * steps_per_tick
        t = step * dt
        row = frames[frame_id, min(step, n_frame_steps)]
        c_psi = math.cos(row[FR_PSI])
        s_psi = math.sin(row[FR_PSI])
        if resilient:
            n_fired, stop = _resilient_tick(
                b, k, step, t, row, c_psi, s_psi, n_fired, n_switch, st, rp, hand, actuate,
                advance, view, law, params, ls, nbr_ptr, nbr_idx, frames, frame_id,
                n_frame_steps, shapes_b, swi, swf, sw_geom[b], sw_robots[b], fire_b, dt,
                steps_per_tick, n_ticks, log_every, r0, log, hist, depth, buffered, trace,
                recv_h, recv_v, status, threshold, lat_own, lat_nbr, loss, noise, noisy,
                seed, feedforward, view_tick[b], view_id[b], view_ptr[b], view_idx[b],
                view_edge[b], view_mask[b], roster[b], radius[b], edge_draw[b],
                team_int[b, TI_N_STAGES],
                team_float[b, TF_REFORM], team_float[b, TF_AVOID_DIST],
                team_float[b, TF_AVOID_ACCEL], team_float[b, TF_REST : TF_REST + n_state],
                mcur, working, act_ptr, act_idx, act_h, act_v, ref_now, hand_now, off, tmp6,
                ref, hv, hv_all, body, pos, own_err, own_meas, nb_err, nb_meas, eh, ev, nu, u,
            )  # fmt: skip
            if stop:
                break
            continue

        # 1. formation planning: the next switch is armed once the previous morph is over
        if n_fired < n_switch:
            armed = (
                n_fired == 0 or t >= fire_b[n_fired - 1] + swf[n_fired - 1, SF_DURATION] - 0.5 * dt
            )
            if armed:
                for i in range(n):
                    pos[i, 0] = st[i, 0]
                    pos[i, 1] = st[i, 1]
                if _trigger_met(n_fired, t, pos, swi, swf, sw_geom[b], sw_robots[b]):
                    fire_b[n_fired] = t
                    n_fired += 1

        # 2. references, true hand points, divergence, log of the state
        err2 = 0.0
        r = k // log_every - r0  # this chunk's row of tick k
        logging = k % log_every == 0 and 0 <= r < n_rows
        hand(rp, st, 0, n, hand_now)
        if logging:
            view(rp, st, 0, n, body)
        for i in range(n):
            _offset_at(t, i, shapes_b, swi, swf, fire_b, n_fired, off)
            err2 += _reference_error(i, row, c_psi, s_psi, off, ref, ref_now, hand_now)
            if logging:
                for q in range(5):
                    log[b, r, i, LOG_BODY + q] = body[i, q]
                for q in range(4):
                    log[b, r, i, LOG_HAND + q] = hand_now[i, q]
                for q in range(6):
                    log[b, r, i, LOG_DESIRED + q] = ref[q]
            if not sequential:
                # Synchronous: what robot i measures of itself and what it sends its
                # neighbours depend on robot i alone, so read them while its data is hot.
                _sample(
                    i, max(step - lat_own, 0), step, noisy, feedforward, hist, depth, rp,
                    hand, st, hand_now, ref_now, frames, frame_id, n_frame_steps, dt,
                    shapes_b, swi, swf, fire_b, n_fired, off, ref, hv_all, hv, own_err,
                    own_meas,
                )  # fmt: skip
                if lat_nbr == lat_own:
                    for q in range(4):
                        nb_err[i, q] = own_err[i, q]
                else:
                    _sample(
                        i, max(step - lat_nbr, 0), step, noisy, feedforward, hist, depth,
                        rp, hand, st, hand_now, ref_now, frames, frame_id, n_frame_steps,
                        dt, shapes_b, swi, swf, fire_b, n_fired, off, ref, hv_all, hv,
                        nb_err, nb_meas,
                    )  # fmt: skip
        if logging:
            status[b, ST_ROWS] = r0 + r + 1  # rows of the whole run so far
        e = math.sqrt(err2 / n)
        if not e <= threshold:  # also catches NaN
            status[b, ST_DIVERGED] = 1.0
            status[b, ST_DIVERGED_AT] = t
            break

        # 3./4. messages, laws, linearization, integration
        if sequential:
            # robot i reads robots before it after they moved: sample on demand
            nb_step[:] = -1
            for i in range(n):
                _sample(
                    i, max(cur[i] - lat_own, 0), step, noisy, feedforward, hist, depth, rp,
                    hand, st, hand_now, ref_now, frames, frame_id, n_frame_steps, dt,
                    shapes_b, swi, swf, fire_b, n_fired, off, ref, hv_all, hv, own_err,
                    own_meas,
                )  # fmt: skip
                for edge in range(nbr_ptr[i], nbr_ptr[i + 1]):
                    j = nbr_idx[edge]
                    at = max(cur[j] - lat_nbr, 0)
                    if nb_step[j] != at:
                        _sample(
                            j, at, step, noisy, feedforward, hist, depth, rp, hand, st,
                            hand_now, ref_now, frames, frame_id, n_frame_steps, dt,
                            shapes_b, swi, swf, fire_b, n_fired, off, ref, hv_all, hv,
                            nb_err, nb_meas,
                        )  # fmt: skip
                        nb_step[j] = at
                    _receive(edge, j, k, loss, nb_err, recv_h, recv_v, seed)
                _own_errors(i, own_err, eh, ev)
                law(params, eh, ev, nbr_ptr, nbr_idx, recv_h, recv_v, ls, nu, i, i + 1)
                _actuate(i, i + 1, nu, ref_now, own_meas, rp, u, feedforward, actuate)
                if k < n_ticks:
                    _integrate(i, i + 1, st, rp, u, advance, dt, steps_per_tick, step,
                               hist, depth, trace, buffered, noise, noisy, seed)  # fmt: skip
                    cur[i] = step + steps_per_tick
        else:
            # Every message was taken above, so robots can move as soon as their law ran;
            # going through the team in blocks keeps each block's arrays in cache.
            for c0 in range(0, n, _BLOCK):
                c1 = min(n, c0 + _BLOCK)
                for i in range(c0, c1):
                    for edge in range(nbr_ptr[i], nbr_ptr[i + 1]):
                        _receive(edge, nbr_idx[edge], k, loss, nb_err, recv_h, recv_v, seed)
                    _own_errors(i, own_err, eh, ev)
                law(params, eh, ev, nbr_ptr, nbr_idx, recv_h, recv_v, ls, nu, c0, c1)
                _actuate(c0, c1, nu, ref_now, own_meas, rp, u, feedforward, actuate)
                if k < n_ticks:
                    _integrate(c0, c1, st, rp, u, advance, dt, steps_per_tick, step, hist,
                               depth, trace, buffered, noise, noisy, seed)  # fmt: skip
                    for q in range(c0, c1):
                        cur[q] = step + steps_per_tick
        if logging:
            _log_inputs(log, b, r, u, nu)
        status[b, ST_TICKS] = k


with warnings.catch_warnings():
    # "parallel=True was specified but no transformation for parallel execution was possible":
    # none is wanted (see _NO_PARFORS)
    warnings.simplefilter("ignore", NumbaPerformanceWarning)
    _run_team = nb.njit(
        types.void(types.int64, *KERNEL_SIGNATURE.args), cache=True, parallel=_NO_PARFORS,
        error_model="numpy",
    )(_run_team)  # fmt: skip


@nb.njit(KERNEL_SIGNATURE, cache=True, parallel=True, error_model="numpy")
def _run_teams(
    state, robot_par, hand, actuate, advance, view, law, law_params, law_state, nbr_ptr,
    nbr_idx, frames, shapes, sw_int, sw_float, sw_geom, sw_robots, team_int, team_float,
    dt, steps_per_tick, n_ticks, log_every, k0, k1, step0, r0, log, hist_all, recv_h_all,
    recv_v_all, status, fire_time, view_tick, view_id, view_ptr, view_idx, view_edge, view_mask,
    roster, radius, edge_draw,
):  # fmt: skip
    for b in nb.prange(state.shape[0]):
        _run_team(
            b, state, robot_par, hand, actuate, advance, view, law, law_params, law_state,
            nbr_ptr, nbr_idx, frames, shapes, sw_int, sw_float, sw_geom, sw_robots, team_int,
            team_float, dt, steps_per_tick, n_ticks, log_every, k0, k1, step0, r0, log,
            hist_all, recv_h_all, recv_v_all, status, fire_time, view_tick, view_id, view_ptr,
            view_idx, view_edge, view_mask, roster, radius, edge_draw,
        )  # fmt: skip


class _FunctionValue(WrapperAddressProtocol):
    """A compiled function handed to the kernel as a first-class function value, its address
    resolved once. Numba resolves a dispatcher argument's address on every call (two Python
    lookups per function, ~0.1 ms each: with five functions most of a short chunk's cost)."""

    def __init__(self, dispatcher, signature) -> None:
        compiled = dispatcher.get_compile_result(signature)
        self._address = compiled.library.get_pointer_to_function(
            compiled.fndesc.llvm_cfunc_wrapper_name
        )
        self._signature = signature
        self._dispatcher = dispatcher  # keeps the machine code alive
        self._numba_type_ = types.FunctionType(signature)  # typeof's fast path, built once

    def __wrapper_address__(self) -> int:
        return self._address

    def signature(self):
        return self._signature


#: function_value's cache, keyed by the identities of the dispatcher and the signature (hashing
#: a numba signature hashes every argument type: ~15 µs a call, five calls per kernel run);
#: each value keeps both alive, so an identity is never reused while its entry exists.
_FUNCTION_VALUES: dict[tuple[int, int], _FunctionValue] = {}


def function_value(dispatcher, signature) -> _FunctionValue:
    """``dispatcher`` compiled for ``signature``, as the kernel receives it."""
    key = (id(dispatcher), id(signature))
    value = _FUNCTION_VALUES.get(key)
    if value is None:
        value = _FUNCTION_VALUES[key] = _FunctionValue(dispatcher, signature)
    return value


@dataclass
class EngineInputs:
    """Everything the kernel needs, as arrays (see :data:`KERNEL_SIGNATURE` for shapes).

    ``model`` is a :class:`~formationlab.models.base.RobotModel` (the engine reads its four
    compiled functions), ``law`` a law's compiled function.

    Examples
    --------
    >>> import formationlab as fl
    >>> from formationlab.simulation import engine_inputs, prepare
    >>> sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> inp = engine_inputs([prepare(sc)])  # one team of 5 robots, 100 control ticks
    >>> inp.state.shape, inp.n_ticks, inp.n_rows  # (teams, robots, state), ticks, log rows
    ((1, 5, 5), 100, 101)
    """

    state: np.ndarray
    robot_par: np.ndarray
    model: object
    law: object
    law_params: np.ndarray
    law_state: np.ndarray
    nbr_ptr: np.ndarray
    nbr_idx: np.ndarray
    frames: np.ndarray
    shapes: np.ndarray
    sw_int: np.ndarray
    sw_float: np.ndarray
    sw_geom: np.ndarray
    sw_robots: np.ndarray
    team_int: np.ndarray
    team_float: np.ndarray
    dt: float
    steps_per_tick: int
    n_ticks: int
    log_every: int
    #: robots that fail or join (formationlab.failures), for teams with ``TI_RESILIENT``:
    #: ``views`` is ``(view_tick, view_id, view_ptr, view_idx, view_edge, view_mask)``,
    #: ``roster`` ``(B, N, 3)``, ``radius`` ``(B, N, 2)`` (the disc's, and the disc's plus
    #: the hand point's offset from the body); None for a batch without any
    views: tuple[np.ndarray, ...] | None = None
    roster: np.ndarray | None = None
    radius: np.ndarray | None = None
    edge_draw: np.ndarray | None = None  # (B, E): the number each edge draws losses under

    @property
    def n_rows(self) -> int:
        return self.n_ticks // self.log_every + 1


@dataclass
class EngineOutputs:
    """Final state, logs and per-team status of one kernel run (or of one chunk of a run).

    ``carry`` is everything a resumed run needs (:func:`run_engine` with ``carry=``).

    Examples
    --------
    >>> import formationlab as fl
    >>> from formationlab.simulation import engine_inputs, prepare
    >>> sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> inp = engine_inputs([prepare(sc)])  # one team of 5 robots, 100 control ticks
    >>> out = run_engine(inp)
    >>> out.log.shape, out.rows.tolist(), out.diverged.tolist()  # (teams, rows, robots, cols)
    ((1, 101, 5, 19), [101], [False])
    """

    state: np.ndarray
    law_state: np.ndarray
    log: np.ndarray
    rows: np.ndarray
    diverged: np.ndarray
    diverged_at: np.ndarray
    fire_time: np.ndarray
    carry: EngineCarry | None = None


@dataclass
class EngineCarry:
    """What a batch of teams carries from one control tick to the next, to resume a run.

    ``tick`` is the next control tick to run and ``step`` its physics step; ``state``,
    ``law_state`` the robots' and laws' states; ``history`` the ring of measurements
    ``(B, depth, N, S)`` (indexed by physics step modulo ``depth``); ``recv_h``, ``recv_v``
    the errors each edge last delivered (held when a message is lost); ``status`` the
    per-team status (rows logged so far, diverged and when); ``fire_time`` each planned
    switch's firing time (NaN: not yet). Random numbers are pure functions of the seed and
    the step, tick, robot or edge they are for, so nothing about them needs carrying.

    Examples
    --------
    >>> import formationlab as fl
    >>> from formationlab.simulation import engine_inputs, prepare
    >>> sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> inp = engine_inputs([prepare(sc)])  # one team of 5 robots, 100 control ticks
    >>> first = run_engine(inp, ticks=40)  # ticks 0…39
    >>> first.carry.tick, first.carry.step
    (40, 400)
    """

    tick: int
    step: int
    state: np.ndarray
    law_state: np.ndarray
    history: np.ndarray
    recv_h: np.ndarray
    recv_v: np.ndarray
    status: np.ndarray
    fire_time: np.ndarray

    def copy(self) -> EngineCarry:
        return EngineCarry(
            self.tick, self.step, *(a.copy() for a in (
                self.state, self.law_state, self.history, self.recv_h, self.recv_v,
                self.status, self.fire_time,
            ))
        )  # fmt: skip


def history_depth(latency_steps: int, steps_per_tick: int) -> int:
    """Slots of the measurement ring: 1 without latency (only the latest measurement), else
    enough for the largest delay plus one control period.

    Examples
    --------
    >>> history_depth(0, 10), history_depth(5, 10)  # physics steps: latency, control period
    (1, 16)
    """
    return latency_steps + steps_per_tick + 1 if latency_steps > 0 else 1


def _c(a: np.ndarray, dtype) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=dtype)


def start_carry(inp: EngineInputs, depth: int | None = None) -> EngineCarry:
    """The carry of a run that has not started (tick 0).

    ``depth`` (default: from the inputs' latencies) must cover every chunk's latency and
    control period when they change during the run.

    Examples
    --------
    >>> import formationlab as fl
    >>> from formationlab.simulation import engine_inputs, prepare
    >>> sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> inp = engine_inputs([prepare(sc)])  # one team of 5 robots, 100 control ticks
    >>> carry = start_carry(inp)
    >>> carry.tick, carry.history.shape  # no latency: a ring of one measurement
    (0, (1, 1, 5, 5))
    """
    state = _c(inp.state, np.float64).copy()
    n_teams, n, size = state.shape
    if depth is None:
        lat = int(max(inp.team_int[:, TI_LAT_OWN].max(), inp.team_int[:, TI_LAT_NBR].max()))
        depth = history_depth(lat, inp.steps_per_tick)
    n_edges = len(inp.nbr_idx)
    status = np.zeros((n_teams, N_STATUS))
    status[:, ST_DIVERGED_AT] = np.nan
    return EngineCarry(
        tick=0,
        step=0,
        state=state,
        law_state=_c(inp.law_state, np.float64).copy(),
        history=np.zeros((n_teams, depth, n, size)),
        recv_h=np.zeros((n_teams, n_edges, 2)),
        recv_v=np.zeros((n_teams, n_edges, 2)),
        status=status,
        fire_time=np.full((n_teams, inp.sw_int.shape[1]), np.nan),
    )


def log_rows(first_tick: int, end_tick: int, log_every: int) -> tuple[int, int]:
    """Global log rows ``(r0, r1)`` of the ticks ``first_tick ≤ k < end_tick``.

    Examples
    --------
    >>> log_rows(0, 101, 1), log_rows(40, 101, 10)  # every tick logged; every 10th
    ((0, 101), (4, 11))
    """
    r0 = -(-first_tick // log_every)
    r1 = -(-end_tick // log_every)
    return r0, max(r0, r1)


def _mark_unwritten(log, status, was_diverged, r0, inp) -> None:
    """NaN into what the kernel left unwritten: the rows after a team stopped, and the inputs
    (F, τ, ν) of the row of the tick it diverged at (logged before the check, its inputs never
    computed)."""
    period = inp.dt * inp.steps_per_tick
    for b in range(log.shape[0]):
        written = max(0, min(log.shape[1], int(status[b, ST_ROWS]) - r0))
        if was_diverged[b]:
            written = 0
        log[b, written:] = np.nan
        if status[b, ST_DIVERGED] > 0 and not was_diverged[b] and written:
            tick = round(float(status[b, ST_DIVERGED_AT]) / period)
            row = tick // inp.log_every - r0
            if tick % inp.log_every == 0 and 0 <= row < written:
                log[b, row, :, LOG_F : LOG_NU + 2] = np.nan


@functools.lru_cache(maxsize=16)
def _no_failures(n_teams: int, n: int, n_edges: int) -> tuple:
    """The failure arrays of a batch in which nobody fails or joins (never read by the
    kernel; made once per batch shape: a live session calls the kernel every frame)."""
    shapes = ((n, 1), (n, 1), (1, n + 1), (1, 1), (1, 1), (1,))
    views = tuple(np.zeros((n_teams, *shape), dtype=np.int64) for shape in shapes)
    roster = np.zeros((n_teams, n, 3), dtype=np.int64)
    return views, roster, np.zeros((n_teams, n, 2)), np.zeros((n_teams, n_edges), dtype=np.int64)


def kernel_for(inp: EngineInputs, carry: EngineCarry) -> str:
    """Which kernel :func:`run_engine` runs the batch ``inp`` in, resumed from ``carry``:
    ``"lanes"`` (:mod:`formationlab.lanes`: ≥ 8 plain unicycle teams side by side),
    ``"solo"`` (:mod:`formationlab.solo`: fewer such teams, one at a time) or ``"general"``
    (this module's kernel: every feature). All three give the same numbers, bit for bit.

    Examples
    --------
    >>> import formationlab as fl
    >>> from formationlab.simulation import engine_inputs, prepare
    >>> sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> inp = engine_inputs([prepare(sc)])
    >>> kernel_for(inp, start_carry(inp))
    'solo'
    >>> lossy = engine_inputs([prepare(sc.with_overrides({"comms.loss": 0.1}))])
    >>> kernel_for(lossy, start_carry(lossy))
    'general'
    """
    from formationlab import lanes, solo

    # the team count first, so that the batch is checked once (a live session asks each frame)
    if inp.team_int.shape[0] >= lanes.MIN_TEAMS:
        return "lanes" if lanes.lanes_apply(inp, carry) else "general"
    return "solo" if solo.solo_apply(inp, carry) else "general"


def run_engine(
    inp: EngineInputs,
    log: np.ndarray | None = None,
    *,
    carry: EngineCarry | None = None,
    ticks: int | None = None,
    advance_carry: bool = False,
    sums: Any = None,
    t: np.ndarray | None = None,
) -> EngineOutputs:
    """Run the kernel on a batch; inputs are copied, never modified.

    Without ``carry`` the run starts at tick 0; with it, it resumes where ``carry`` stands
    (which may come from a run with other parameters: a change between chunks). ``ticks``
    limits the run to that many control ticks (default: to the end, tick ``n_ticks``
    included). The result's ``carry`` continues it; running a run in chunks gives the same
    numbers as running it at once, bit for bit. ``log`` may be a preallocated
    ``(B, rows, N, N_LOG)`` float64 array for the chunk's rows (a sweep reuses one); in it as in
    a fresh log, the rows a team did not reach and the inputs of the row it diverged at are
    NaN. ``advance_carry=True`` moves the given carry on in place instead of copying it (a live
    session's carry: its measurement ring can be tens of MB, copied every frame otherwise).
    ``sums`` (a :class:`~formationlab.summaries.RunningMetrics` of the batch, ``t`` the runs'
    logged times), for a batch in lanes only (:func:`kernel_for`): the logged rows are also
    added to the runs' metrics inside the kernel (:mod:`formationlab.lane_metrics`); with a
    ``log`` of no rows (a sweep's), nothing is logged.

    Examples
    --------
    >>> import formationlab as fl
    >>> from formationlab.simulation import engine_inputs, prepare
    >>> sc = fl.get_scenario("line-forward").with_overrides({"integration.duration": 1.0})
    >>> inp = engine_inputs([prepare(sc)])  # one team of 5 robots, 100 control ticks
    >>> whole = run_engine(inp)
    >>> first = run_engine(inp, ticks=40)
    >>> rest = run_engine(inp, carry=first.carry)  # resumed: the same run, bit for bit
    >>> bool(np.array_equal(np.concatenate([first.log, rest.log], axis=1), whole.log))
    True
    """
    if carry is None:
        carry = start_carry(inp)
    elif not advance_carry:
        carry = carry.copy()
    n_teams, n = carry.state.shape[:2]
    k0 = carry.tick
    k1 = inp.n_ticks + 1 if ticks is None else min(inp.n_ticks + 1, k0 + int(ticks))
    r0, r1 = log_rows(k0, k1, inp.log_every)
    fresh = log is None
    if fresh:
        # NaN only where the kernel writes nothing (below): filling a sweep's log first cost
        # more than the kernel itself (a 125-run door-crossing shard logs 0.9 GB)
        log = np.empty((n_teams, r1 - r0, n, N_LOG))
    was_diverged = carry.status[:, ST_DIVERGED] > 0
    from formationlab import lanes, solo  # (they read this module)

    kernel = kernel_for(inp, carry)
    if sums is not None and kernel != "lanes":
        raise ValueError(f"metrics are summed in the lanes kernel only, not in {kernel!r}")
    if kernel == "lanes":
        lanes.run_lanes(inp, carry, log, k0, k1, r0, sums=sums, t=t)
    elif kernel == "solo":
        solo.run_solo(inp, carry, log, k0, k1, r0)
    else:
        _run_kernel(inp, carry, log, k0, k1, r0)
    carry.step += (k1 - k0) * inp.steps_per_tick
    carry.tick = k1
    status = carry.status
    if fresh or status[:, ST_DIVERGED].any():  # a team that stopped left rows unwritten
        _mark_unwritten(log, status, was_diverged, r0, inp)
    return EngineOutputs(
        state=carry.state.copy(),
        law_state=carry.law_state.copy(),
        log=log,
        rows=status[:, ST_ROWS].astype(np.int64),
        diverged=status[:, ST_DIVERGED] > 0,
        diverged_at=status[:, ST_DIVERGED_AT].copy(),
        fire_time=carry.fire_time.copy(),
        carry=carry,
    )


def _run_kernel(inp: EngineInputs, carry: EngineCarry, log: np.ndarray, k0: int, k1: int,
                r0: int) -> None:  # fmt: skip
    """Ticks ``k0 ≤ k < k1`` of the batch in the general kernel, ``carry`` moved on in place
    (but for its tick and step)."""
    n_teams, n = carry.state.shape[:2]
    model = inp.model
    views, roster, radius, draws = inp.views, inp.roster, inp.radius, inp.edge_draw
    if views is None:  # nobody fails or joins: one view each, never read
        views, roster, radius, draws = _no_failures(n_teams, n, max(1, len(inp.nbr_idx)))
    args = (
        carry.state,
        # always a copy: a model may keep per-robot caches in its parameter rows (the
        # unicycle's trigonometry), which must not be shared with another run or thread
        np.array(inp.robot_par, dtype=np.float64, order="C"),
        function_value(model.hand_kernel, HAND_SIGNATURE),
        function_value(model.actuate_kernel, ACTUATE_SIGNATURE),
        function_value(model.advance_kernel, ADVANCE_SIGNATURE),
        function_value(model.view_kernel, VIEW_SIGNATURE),
        function_value(inp.law, LAW_SIGNATURE),
        _c(inp.law_params, np.float64),
        carry.law_state,
        _c(inp.nbr_ptr, np.int64),
        _c(inp.nbr_idx, np.int64),
        _c(inp.frames, np.float64),
        _c(inp.shapes, np.float64),
        _c(inp.sw_int, np.int64),
        _c(inp.sw_float, np.float64),
        _c(inp.sw_geom, np.float64),
        _c(inp.sw_robots, np.uint8),
        _c(inp.team_int, np.int64),
        _c(inp.team_float, np.float64),
        float(inp.dt),
        int(inp.steps_per_tick),
        int(inp.n_ticks),
        int(inp.log_every),
        int(k0),
        int(k1),
        int(carry.step),
        int(r0),
        log,
        carry.history,
        carry.recv_h,
        carry.recv_v,
        carry.status,
        carry.fire_time,
        *(_c(a, np.int64) for a in views),
        _c(roster, np.int64),
        _c(radius, np.float64),
        _c(draws, np.int64),
    )
    if n_teams == 1:
        # one team: no parallel region at all (its launch, and the thread-count switch around
        # it, are a fixed cost of every call — a live session makes one per frame)
        _run_team(0, *args)
    else:
        # a team runs on one thread: more threads than teams only spin (and cost ~8 ms per
        # call when another process holds the other core)
        threads = nb.get_num_threads()
        nb.set_num_threads(max(1, min(threads, n_teams)))
        try:
            _run_teams(*args)
        finally:
            nb.set_num_threads(threads)
