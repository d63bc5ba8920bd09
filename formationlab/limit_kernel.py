"""The hand-written limit kernel ``formationlab bench`` measures the engine against.

The same physics as the engine on its plainest scenario — unicycles (Eq. 1) with each control
tick solved exactly (:func:`~formationlab.models.unicycle.held_xy`), Eq. 2's inversion with
the reference's feed-forward, the coupled law (Eq. 3, full 2 × 2 gains), actuator limits, one
fixed formation following a frame table — written for speed and for nothing else:

* structure of arrays, one ``(N, B)`` array per quantity, the batch innermost, so every
  operation is a loop over teams that LLVM vectorises (each loop reads and writes a few
  one-dimensional rows, robot i's across the teams: past a handful of arrays LLVM cannot
  check at run time that they do not overlap and leaves the loop scalar);
* ``cos θ, sin θ`` carried with the state and rotated by the tick's small turn (Taylor
  series), so the hot loop calls no trigonometric function, and one quadrature piece per tick
  without a branch (the tick's turn is checked afterwards: the run raises if one piece was not
  exact);
* no latency, loss, noise, update order, planned switches, logging or divergence check, no
  robot-model or law plug-ins: the features the engine keeps cost what the ratio shows.

It answers one question — how far the engine is from what this machine can do with the same
arithmetic — so it is checked against the engine (same final state to 1e-9 m on the
benchmark's scenario, ``tests/test_bench.py``) and used nowhere else. It is written for
batches: for one team each of its loops runs a single lane, and the engine's one-team path
(:mod:`formationlab.solo`) is faster than it there.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from formationlab.engine import EngineInputs
from formationlab.laws.coupled import coupled_nu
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
    TF_LOSS,
    TF_NOISE,
    TI_FEEDFORWARD,
    TI_FRAME,
    TI_LAT_NBR,
    TI_LAT_OWN,
    TI_N_SWITCH,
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
    _small_angle_cos_sin,
    hand_kinematics,
    inversion,
)

__all__ = ["LimitRun", "limit_inputs", "run_limit"]

#: Teams per parallel chunk (a multiple of the vector width; one chunk's arrays stay in L1/L2).
CHUNK = 64


def _chunked(a: np.ndarray, n_teams: int) -> np.ndarray:
    """``(..., B)`` → ``(chunks, ..., width)`` C-contiguous (width = :data:`CHUNK`, or B when
    smaller), the last chunk padded with copies of the last team (their results are dropped)."""
    width = min(CHUNK, n_teams)
    chunks = -(-n_teams // width)
    pad = chunks * width - n_teams
    if pad:
        a = np.concatenate([a, np.repeat(a[..., -1:], pad, axis=-1)], axis=-1)
    a = a.reshape(*a.shape[:-1], chunks, width)
    return np.ascontiguousarray(np.moveaxis(a, -2, 0))


class LimitRun:
    """Structure-of-arrays copy of an engine batch the limit kernel can run.

    Every quantity is an array ``(chunks, …, N, width)``: a chunk of up to :data:`CHUNK` teams
    is one parallel task, its teams the innermost, unit-stride axis.

    Parameters
    ----------
    inp : EngineInputs
        A batch of ``coupled``-law unicycle teams with one fixed formation, one frame table,
        feed-forward on and no latency, loss or noise (what :func:`limit_inputs` checks).

    Examples
    --------
    Two teams of the benchmark's scenario for 0.1 s: the same final states as the engine's.

    >>> from formationlab.bench import Case, engine_inputs
    >>> from formationlab.engine import run_engine
    >>> inputs = engine_inputs(Case("batch", n_robots=5, batch=2, duration=0.1, log_every=1),
    ...                        "coupled")
    >>> limit = LimitRun(inputs)
    >>> limit.n_teams, limit.s.shape  # one chunk, (chunks, state, N, teams)
    (2, (1, 5, 5, 2))
    >>> bool(np.abs(limit.run() - run_engine(inputs).state).max() < 1e-9)
    True
    """

    def __init__(self, inp: EngineInputs) -> None:
        limit_inputs(inp)
        self.n_teams = n_teams = int(inp.state.shape[0])
        state = np.transpose(np.asarray(inp.state, dtype=float), (2, 1, 0))  # (5, N, B)
        self.s = _chunked(state, n_teams)
        self.cs = _chunked(np.stack([np.cos(state[2]), np.sin(state[2])]), n_teams)
        cols = [P_M, P_J, P_L, P_FMAX, P_TMAX, P_MA, P_JA, P_LA]
        par = np.transpose(np.asarray(inp.robot_par, dtype=float)[:, :, cols], (2, 1, 0))
        self.par = _chunked(par, n_teams)
        self.offsets = _chunked(np.transpose(inp.shapes[:, 0], (2, 1, 0)), n_teams)
        self.gains = np.ascontiguousarray(np.asarray(inp.law_params[0], dtype=float)[:16])
        self.nbr_ptr = np.ascontiguousarray(inp.nbr_ptr, dtype=np.int64)
        self.nbr_idx = np.ascontiguousarray(inp.nbr_idx, dtype=np.int64)
        self.frame = np.ascontiguousarray(inp.frames[int(inp.team_int[0, TI_FRAME])])
        self.dt = float(inp.dt)
        self.steps = int(inp.steps_per_tick)
        self.n_ticks = int(inp.n_ticks)

    def run(self) -> np.ndarray:
        """Run every tick; returns the final states ``(B, N, 5)`` (the engine's layout).

        Raises ``ArithmeticError`` if a tick turned or bent more than one quadrature piece
        integrates exactly (the engine would cut it into pieces; the limit kernel does not).
        """
        s = self.s.copy()
        cs = self.cs.copy()
        stretch = np.zeros((s.shape[0], s.shape[-1]))
        threads = nb.get_num_threads()
        nb.set_num_threads(max(1, min(threads, s.shape[0])))  # idle threads would spin
        try:
            run_limit(
                s, cs, self.par, self.offsets, self.gains, self.nbr_ptr, self.nbr_idx,
                self.frame, self.dt, self.steps, self.n_ticks, stretch,
            )  # fmt: skip
        finally:
            nb.set_num_threads(threads)
        if not stretch.max(initial=0.0) <= 1.0:
            raise ArithmeticError(
                f"limit kernel: a tick turned {stretch.max():.3g}× more than one piece "
                "integrates exactly"
            )
        final = np.moveaxis(s, 0, -2).reshape(*s.shape[1:3], -1)[..., : self.n_teams]
        return np.ascontiguousarray(np.transpose(final, (2, 1, 0)))


def limit_inputs(inp: EngineInputs) -> None:
    """Raise ``ValueError`` if the limit kernel cannot run ``inp`` exactly as the engine does.

    Examples
    --------
    >>> from formationlab.bench import Case, engine_inputs
    >>> case = Case("single", n_robots=5, batch=1, duration=0.1, log_every=1)
    >>> limit_inputs(engine_inputs(case, "coupled"))  # runnable: no error
    >>> try:
    ...     limit_inputs(engine_inputs(case, "passivity"))
    ... except ValueError as err:
    ...     print(err)
    limit kernel: the batch needs the coupled law
    """
    from formationlab.laws import get_law
    from formationlab.models import get_model

    checks = {
        "the unicycle model": inp.model is get_model("unicycle"),
        "the coupled law": inp.law is get_law("coupled").kernel,
        "exact ticks": bool(np.all(inp.robot_par[..., P_EXACT] == 1.0)),
        "feed-forward on": bool(np.all(inp.team_int[:, TI_FEEDFORWARD] == 1)),
        "no latency": not np.any(inp.team_int[:, [TI_LAT_OWN, TI_LAT_NBR]]),
        "synchronous updates": not np.any(inp.team_int[:, TI_SEQUENTIAL]),
        "no planned switch": not np.any(inp.team_int[:, TI_N_SWITCH]),
        "no loss or noise": not (
            np.any(inp.team_float[:, TF_LOSS]) or np.any(inp.team_float[:, TF_NOISE : TF_NOISE + 5])
        ),
        "one frame table": len(np.unique(inp.team_int[:, TI_FRAME])) == 1,
        "one set of gains": bool(np.all(inp.law_params == inp.law_params[0])),
    }
    missing = [name for name, ok in checks.items() if not ok]
    if missing:
        raise ValueError(f"limit kernel: the batch needs {', '.join(missing)}")


@nb.njit(cache=True, parallel=True, error_model="numpy")
def run_limit(s, cs, par, offsets, p, nbr_ptr, nbr_idx, frame, dt, steps, n_ticks, stretch):
    """``n_ticks`` control ticks of every team, in place (see the module docstring).

    ``stretch[c, q]`` ← the largest turn or bend of a tick of team q of chunk c relative to
    what one quadrature piece integrates exactly: ≤ 1 means the run was exact to rounding.

    Examples
    --------
    What :meth:`LimitRun.run` calls, on copies of its arrays:

    >>> from formationlab.bench import Case, engine_inputs
    >>> case = Case("single", n_robots=5, batch=1, duration=0.1, log_every=1)
    >>> r = LimitRun(engine_inputs(case, "coupled"))
    >>> s, cs, stretch = r.s.copy(), r.cs.copy(), np.zeros((r.s.shape[0], r.s.shape[-1]))
    >>> run_limit(s, cs, r.par, r.offsets, r.gains, r.nbr_ptr, r.nbr_idx, r.frame, r.dt,
    ...           r.steps, r.n_ticks, stretch)
    >>> bool(stretch.max() <= 1.0), bool(np.abs(s - r.s).max() > 0)  # exact ticks; it moved
    (True, True)
    """
    n = s.shape[2]
    h = steps * dt  # (s is (chunks, 5, N, width))
    n_frame = frame.shape[0] - 1
    for chunk in nb.prange(s.shape[0]):
        _run_chunk(
            s[chunk], cs[chunk], par[chunk], offsets[chunk], p, nbr_ptr, nbr_idx, frame, steps,
            n_ticks, h, n_frame, n, stretch[chunk],
        )  # fmt: skip


@nb.njit(cache=True, error_model="numpy")
def _run_chunk(s, cs, par, off, p, nbr_ptr, nbr_idx, frame, steps, n_ticks, h, n_frame, n,
               worst):  # fmt: skip
    # Each pass over the teams is a loop of its own over a few one-dimensional rows (robot i's
    # x, its cos θ, …): LLVM vectorises a loop only when it can check at run time that the
    # arrays it stores to overlap none it reads, and gives up past a handful of them — one
    # loop over every array of the tick ran scalar, 3.4× slower (docs/benchmarks.md).
    width = s.shape[2]
    err = np.empty((4, n, width))
    d = np.empty((4, width))
    nu = np.empty((2, width))
    for k in range(n_ticks):
        row = frame[min(k * steps, n_frame)]
        c_psi = math.cos(row[FR_PSI])
        s_psi = math.sin(row[FR_PSI])
        for i in range(n):
            _errors_row(
                s[0, i], s[1, i], s[3, i], s[4, i], cs[0, i], cs[1, i], par[2, i], off[0, i],
                off[1, i], err[0, i], err[1, i], err[2, i], err[3, i], row, c_psi, s_psi,
            )  # fmt: skip
        for i in range(n):
            deg = nbr_ptr[i + 1] - nbr_ptr[i]
            for a in range(4):
                for q in range(width):
                    d[a, q] = deg * err[a, i, q]
            for e in range(nbr_ptr[i], nbr_ptr[i + 1]):
                j = nbr_idx[e]
                for a in range(4):
                    for q in range(width):
                        d[a, q] -= err[a, j, q]
            _law_row(
                p, err[0, i], err[1, i], err[2, i], err[3, i], d[0], d[1], d[2], d[3],
                off[0, i], off[1, i], nu[0], nu[1], row, c_psi, s_psi,
            )  # fmt: skip
            _move_row(
                s[0, i], s[1, i], s[2, i], s[3, i], s[4, i], cs[0, i], cs[1, i], par[0, i],
                par[1, i], par[3, i], par[4, i], par[5, i], par[6, i], par[7, i], nu[0], nu[1],
                worst, h,
            )  # fmt: skip


@nb.njit(cache=True, inline="always", error_model="numpy")
def _errors_row(x, y, v, w, c_, s_, L_, ox, oy, ex_, ey_, evx_, evy_, row, c_psi, s_psi):
    """Robot i's hand-point errors in every team (Eq. 2's hand point against its slot)."""
    px, py, vx, vy, wf = row[FR_PX], row[FR_PY], row[FR_VX], row[FR_VY], row[FR_PSI_DOT]
    for q in range(x.shape[0]):
        hx, hy, hvx, hvy = hand_kinematics(x[q], y[q], v[q], w[q], L_[q], c_[q], s_[q])
        rx = c_psi * ox[q] - s_psi * oy[q]
        ry = s_psi * ox[q] + c_psi * oy[q]
        ex_[q] = hx - (px + rx)
        ey_[q] = hy - (py + ry)
        evx_[q] = hvx - (vx - wf * ry)
        evy_[q] = hvy - (vy + wf * rx)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _law_row(p, ex, ey, evx, evy, d0, d1, d2, d3, ox, oy, nux, nuy, row, c_psi, s_psi):
    """Eq. 3 (full 2 × 2 gains) and the slot's feed-forward acceleration, every team."""
    w, wd, ax, ay = row[FR_PSI_DOT], row[FR_PSI_DDOT], row[FR_AX], row[FR_AY]
    for q in range(ex.shape[0]):
        nu_x, nu_y = coupled_nu(p, ex[q], ey[q], evx[q], evy[q], d0[q], d1[q], d2[q], d3[q])
        rx = c_psi * ox[q] - s_psi * oy[q]
        ry = s_psi * ox[q] + c_psi * oy[q]
        nux[q] = nu_x + (ax - wd * ry - w * w * rx)
        nuy[q] = nu_y + (ay + wd * rx - w * w * ry)


@nb.njit(cache=True, inline="always", error_model="numpy")
def _move_row(x, y, th, v, w, c_, s_, m, J, fmax, tmax, ma, ja, la_, nux, nuy, worst, h):
    """Eq. 2 with the limits, then the held tick solved exactly, every team."""
    for q in range(x.shape[0]):
        c = c_[q]
        sn = s_[q]
        v0 = v[q]
        w0 = w[q]
        la = la_[q]
        force, torque = inversion(nux[q], nuy[q], v0, w0, c, sn, ma[q], ja[q], la)
        force = min(fmax[q], max(-fmax[q], force))
        torque = min(tmax[q], max(-tmax[q], torque))
        acc = force / m[q]
        alpha = torque / J[q]
        # one quadrature piece, no branch (so the loop over teams vectorises); the tick's
        # turn and bend are checked against the piece's limits afterwards
        dxs, dys = _held_piece(c, sn, w0, v0, acc, alpha, h)
        worst[q] = max(
            worst[q], abs(w0) * h / MAX_PIECE_TURN, 0.5 * abs(alpha) * h * h / MAX_PIECE_BEND
        )
        turn = h * (w0 + 0.5 * alpha * h)
        x[q] += dxs
        y[q] += dys
        th[q] += turn
        v[q] = v0 + acc * h
        w[q] = w0 + alpha * h
        cd, sd = _small_angle_cos_sin(turn)
        c_[q] = c * cd - sn * sd
        s_[q] = sn * cd + c * sd
