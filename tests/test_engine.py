"""Behaviour of the simulation core (engine + simulate): convergence, the closed-form decay rate
and stability bounds (docs/analysis.md), determinism, invariances, update order, comms effects,
limits, noise and divergence as a result.

Every case runs a real scenario through :func:`formationlab.simulation.simulate` /
:func:`simulate_batch`; teams are small and runs short so the whole file stays fast.
"""

from __future__ import annotations

import copy
import itertools
import math
import warnings

import numba
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formationlab.comms import ring_eigenvalues
from formationlab.formations import shape_offsets
from formationlab.metrics import LOG_COLUMNS, formation_error
from formationlab.simulation import simulate, simulate_batch

LAWS = ("coupled", "passivity", "saturated")
COL = {name: k for k, name in enumerate(LOG_COLUMNS)}
# columns that are world positions / world vectors, as (x, y) pairs
POINT_PAIRS = [("x", "y"), ("hx", "hy"), ("hx_d", "hy_d")]
VECTOR_PAIRS = [("nu_x", "nu_y"), ("hvx", "hvy"), ("hvx_d", "hvy_d"), ("hax_d", "hay_d")]
SCALARS = ["v", "omega", "F", "tau"]


def merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def make(**sections) -> dict:
    base = {
        "robots": {"count": 5},
        "initial": {"position_noise": 0.3, "heading_noise": 0.2},
        "seed": 4,
        "integration": {"duration": 10.0},
    }
    return merge(base, sections)


def error(res) -> np.ndarray:
    return formation_error(res.log)


def tail(e: np.ndarray, fraction: float = 0.2) -> np.ndarray:
    return e[int(len(e) * (1.0 - fraction)) :]


def ring_modes(kg, dg, kf, df, n):
    lam = ring_eigenvalues(n)
    return kg + kf * lam, dg + df * lam


def coupled(kg, dg, kf, df) -> dict:
    return {"name": "coupled", "kg": kg, "dg": dg, "kf": kf, "df": df}


def line_states(n: int, pattern: np.ndarray, L: float = 0.5) -> list[list[float]]:
    """Robots at rest, heading 0, hand points at their line slots displaced by ``pattern``."""
    slots = shape_offsets("line", n, 2.0)
    hand = slots + pattern
    return [[hand[i, 0] - L, hand[i, 1], 0.0, 0.0, 0.0] for i in range(n)]


# --------------------------------------------------------------------------- convergence


@pytest.mark.parametrize("n", [2, 3, 5, 20])
@pytest.mark.parametrize("law", LAWS)
def test_converges_to_a_static_target(law, n):
    res = simulate(make(robots={"count": n}, law={"name": law}, integration={"duration": 20.0}))
    e = error(res)
    assert not res.diverged
    assert e[0] > 0.1  # the start really is perturbed
    assert e[-1] < 1e-3
    peaks = [w.max() for w in np.array_split(e, 5)]
    assert all(b < a for a, b in itertools.pairwise(peaks)), peaks


MOVING = [
    pytest.param(
        {"kind": "constant_velocity", "velocity": [0.4, 0.3], "start": [1.0, -2.0, 0.6435]},
        id="constant_velocity",
    ),
    # 8 m at 0.5 m/s: the last 20 % (16–20 s) is the braking ramp, where ḧ^d ≠ 0
    pytest.param({"kind": "path", "path": [{"kind": "forward", "distance": 8.0}]}, id="forward"),
]


@pytest.mark.parametrize("motion", MOVING)
@pytest.mark.parametrize("n", [2, 3, 5, 20])
@pytest.mark.parametrize("law", LAWS)
def test_tracks_a_moving_reference_with_feedforward(law, n, motion):
    sc = make(
        robots={"count": n},
        law={"name": law, "feedforward": True},
        motion=motion,
        initial={"position_noise": 0.1, "heading_noise": 0.1},
        integration={"duration": 20.0},
    )
    res = simulate(sc)
    assert np.hypot(*(res.frame[-1, :2] - res.frame[0, :2])) > 5.0  # the reference did move
    assert tail(error(res)).max() < 1e-3


def test_feedforward_off_leaves_the_paper_steady_lag():
    """Without feed-forward, D_G damps the absolute velocity: the steady state ν = 0 needs
    K_G h̃ = −D_G ḣ^d, a lag of d_g/k_g·|v| (every robot the same, so coupling adds nothing)."""
    velocity = np.array([0.5, 0.2])
    motion = {"kind": "constant_velocity", "velocity": velocity.tolist()}
    on = simulate(make(motion=motion, integration={"duration": 20.0}))
    off = simulate(make(motion=motion, law={"feedforward": False}, integration={"duration": 20.0}))
    lag = tail(error(off))
    assert lag.min() > 1e-2
    np.testing.assert_allclose(lag, 2.0 / 1.0 * np.hypot(*velocity), rtol=1e-3)
    assert tail(error(on)).max() < 1e-3
    # the lag is behind the slot, along the velocity
    h_err = off.log[-1, :, [COL["hx"], COL["hy"]]].T - off.log[-1, :, [COL["hx_d"], COL["hy_d"]]].T
    np.testing.assert_allclose(h_err, np.broadcast_to(-2.0 * velocity, h_err.shape), rtol=1e-3)


# --------------------------------------------------------------------------- closed forms (§3.7)


def slowest_rate(kg, dg, kf, df, n) -> tuple[float, float]:
    """max over ring modes of Re(root of s² + k_d s + k_p), and the λ of that mode."""
    best, lam_best = -math.inf, math.nan
    for lam, kp, kd in zip(ring_eigenvalues(n), *ring_modes(kg, dg, kf, df, n), strict=True):
        rate = np.roots([1.0, kd, kp]).real.max()
        if rate > best:
            best, lam_best = rate, lam
    return best, lam_best


DECAY_CASES = [
    # the team mode λ = 0 is the slowest; a common offset excites it
    pytest.param((1.0, 3.0, 0.5, 0.2), 0.0, id="team-mode"),
    # strong velocity coupling, weak stiffness coupling: the alternating ring mode λ = 4 is the
    # slowest; the start is that mode's eigenvector (+δ, −δ, +δ, …)
    pytest.param((1.0, 3.0, 0.05, 2.0), 4.0, id="alternating-mode"),
]


@pytest.mark.parametrize(("gains", "slow_lambda"), DECAY_CASES)
def test_decay_rate_matches_ring_mode_closed_form(gains, slow_lambda):
    n = 6
    rate, lam = slowest_rate(*gains, n)
    assert lam == pytest.approx(slow_lambda)
    kp, kd = ring_modes(*gains, n)
    assert np.all(kd**2 > 4 * kp)  # every mode overdamped: a clean exponential tail
    if slow_lambda == 0.0:
        initial = {"offset": [0.3, -0.2], "position_noise": 0.05, "heading_noise": 0.0}
    else:
        pattern = np.zeros((n, 2))
        pattern[:, 0] = 0.2 * (-1.0) ** np.arange(n)
        initial = {"states": line_states(n, pattern)}
    sc = {
        "robots": {"count": n},
        "law": coupled(*gains),
        "initial": initial,
        "integration": {"dt": 1e-3, "control_period": 1e-3, "duration": 25.0, "log_every": 10},
    }
    res = simulate(sc)
    e = error(res)
    window = (res.t >= 10.0) & (res.t <= 25.0)
    assert e[window].min() > 1e-6  # far above rounding: the slope is the mode's
    measured = np.polyfit(res.t[window], np.log(e[window]), 1)[0]
    assert measured == pytest.approx(rate, rel=0.02)
    assert measured == pytest.approx(rate, rel=5e-3)  # in fact far closer (ZOH at 1 ms)


def zoh_bound(kg, dg, kf, df, n) -> float:
    """T* = min over modes of min(2/k_d, 2k_d/k_p): stable iff k_p T/2 < k_d < 2/T."""
    kp, kd = ring_modes(kg, dg, kf, df, n)
    return float(np.min(np.minimum(2.0 / kd, 2.0 * kd / kp)))


def delay_bound(kg, dg, kf, df, n) -> float:
    """τ* = min over modes of arctan(k_d ω/k_p)/ω, ω² = (k_d² + sqrt(k_d⁴ + 4k_p²))/2."""
    kp, kd = ring_modes(kg, dg, kf, df, n)
    w = np.sqrt((kd**2 + np.sqrt(kd**4 + 4.0 * kp**2)) / 2.0)
    return float(np.min(np.arctan(kd * w / kp) / w))


def small_perturbation(**over) -> dict:
    base = {
        "initial": {"position_noise": 0.01},
        "seed": 3,
        "metrics": {"divergence_threshold": 1.0},  # 50× the start: detected within the run
    }
    return merge(base, over)


ZOH_CASES = [
    pytest.param((1.0, 2.0, 0.5, 2.0), 4, id="kd<2/T-binds-ring-mode"),
    pytest.param((60.0, 6.0, 1.0, 0.1), 4, id="kd>kpT/2-binds"),
    pytest.param((4.0, 1.0, 1.0, 2.0), 5, id="odd-ring"),
]


@pytest.mark.parametrize(("gains", "n"), ZOH_CASES)
def test_zoh_sampling_bound(gains, n):
    dt = 1e-3
    t_star = zoh_bound(*gains, n)
    assert 0.1 <= t_star <= 0.3
    runs = {}
    for factor in (0.9, 1.1):
        period = round(factor * t_star / dt) * dt
        sc = small_perturbation(
            robots={"count": n},
            law=coupled(*gains),
            integration={"dt": dt, "control_period": period, "duration": 20.0},
        )
        runs[factor] = simulate(sc)
    stable, unstable = runs[0.9], runs[1.1]
    e = error(stable)
    assert not stable.diverged and e[-1] < 1e-2 * e[0]
    assert unstable.diverged and unstable.diverged_at is not None
    assert error(unstable)[-1] > 1.0


DELAY_CASES = [
    pytest.param((1.0, 2.0, 0.5, 2.0), 4, id="n4"),
    pytest.param((4.0, 1.0, 1.0, 2.0), 5, id="n5"),
]


@pytest.mark.parametrize(("gains", "n"), DELAY_CASES)
def test_latency_bound_on_the_whole_control(gains, n):
    dt = 1e-3
    tau_star = delay_bound(*gains, n)
    assert 0.1 <= tau_star <= 0.3
    runs = {}
    for factor in (0.9, 1.1):
        tau = round(factor * tau_star / dt) * dt
        sc = small_perturbation(
            robots={"count": n},
            law=coupled(*gains),
            comms={"latency_own": tau, "latency_neighbour": tau},
            integration={"dt": dt, "control_period": dt, "duration": 30.0, "log_every": 10},
        )
        runs[factor] = simulate(sc)
    stable, unstable = runs[0.9], runs[1.1]
    e = error(stable)
    assert not stable.diverged and e[-1] < 1e-2 * e[0]
    assert unstable.diverged and 0.0 < unstable.diverged_at < 30.0
    # (with log_every = 10 the tick that crossed the threshold need not be a logged row)
    assert error(unstable).max() > 10.0 * error(unstable)[0]


# --------------------------------------------------------------------------- determinism


def busy_scenario(seed: int = 7) -> dict:
    return make(
        seed=seed,
        noise={"position": 0.01, "heading": 0.01, "speed": 0.01, "turn_rate": 0.01},
        comms={"loss": 0.2, "latency_neighbour": 0.03, "latency_own": 0.01},
        motion={"kind": "path", "path": [{"kind": "turn_left", "radius": 4.0}]},
        integration={"duration": 5.0},
    )


def test_same_scenario_same_bits(tmp_path):
    a = simulate(busy_scenario())
    b = simulate(busy_scenario())
    assert np.array_equal(a.log, b.log)
    assert a == b
    a.save(tmp_path / "a")
    b.save(tmp_path / "b")
    first = (tmp_path / "a" / "trajectory.parquet").read_bytes()
    assert first == (tmp_path / "b" / "trajectory.parquet").read_bytes()
    other = simulate(busy_scenario(seed=8))
    assert not np.array_equal(a.log, other.log)


def test_batch_is_thread_independent():
    single = simulate(busy_scenario())
    threads = numba.get_num_threads()
    try:
        logs = {}
        for count in {1, threads}:
            numba.set_num_threads(count)
            batch = simulate_batch([busy_scenario()] * 4)
            mixed = simulate_batch([busy_scenario(seed=s) for s in (7, 8, 9, 10)])
            logs[count] = ([r.log for r in batch], [r.log for r in mixed])
    finally:
        numba.set_num_threads(threads)
    for same, mixed in logs.values():
        assert len(same) == 4
        for log in same:
            assert np.array_equal(log, single.log)
        assert np.array_equal(mixed[0], single.log)
        for seed, log in zip((8, 9, 10), mixed[1:], strict=True):
            assert np.array_equal(log, simulate(busy_scenario(seed=seed)).log)


# --------------------------------------------------------------------------- invariances


def random_states(seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    slots = shape_offsets("line", n, 2.0)
    s = np.zeros((n, 5))
    s[:, 2] = rng.normal(0.0, 0.3, n)
    s[:, 0:2] = (
        slots
        + rng.normal(0.0, 0.3, (n, 2))
        - 0.5 * np.stack([np.cos(s[:, 2]), np.sin(s[:, 2])], axis=1)
    )
    s[:, 3] = rng.normal(0.0, 0.2, n)
    s[:, 4] = rng.normal(0.0, 0.2, n)
    return s


def invariance_scenario(law, states, start, comms) -> dict:
    return {
        "robots": {"count": len(states)},
        "law": {"name": law},
        "motion": {
            "kind": "path",
            "start": list(start),
            "path": [{"kind": "forward", "distance": 1.0}, {"kind": "turn_left", "radius": 2.0}],
        },
        "initial": {"states": np.asarray(states).tolist()},
        "comms": comms,
        "integration": {"duration": 4.0},
    }


COMMS = st.sampled_from([{}, {"loss": 0.2, "latency_neighbour": 0.02}, {"order": "sequential"}])


def col(res, name):
    return res.log[:, :, COL[name]]


@settings(max_examples=30, deadline=None)
@given(
    law=st.sampled_from(LAWS),
    seed=st.integers(0, 10_000),
    shift=st.tuples(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0)),
    comms=COMMS,
)
def test_translating_the_problem_translates_the_trajectory(law, seed, shift, comms):
    states = random_states(seed, 4)
    base = simulate(invariance_scenario(law, states, (0.0, 0.0, 0.3), comms))
    moved_states = states.copy()
    moved_states[:, :2] += shift
    moved = simulate(invariance_scenario(law, moved_states, (shift[0], shift[1], 0.3), comms))
    assert base.n_rows == moved.n_rows
    for cx, cy in POINT_PAIRS:
        np.testing.assert_allclose(col(moved, cx) - shift[0], col(base, cx), rtol=0, atol=1e-9)
        np.testing.assert_allclose(col(moved, cy) - shift[1], col(base, cy), rtol=0, atol=1e-9)
    for name in LOG_COLUMNS:
        if not any(name in pair for pair in POINT_PAIRS):
            np.testing.assert_allclose(col(moved, name), col(base, name), rtol=0, atol=1e-9)


def rotate(x, y, phi):
    c, s = math.cos(phi), math.sin(phi)
    return c * x - s * y, s * x + c * y


@settings(max_examples=30, deadline=None)
@given(
    law=st.sampled_from(LAWS),
    seed=st.integers(0, 10_000),
    phi=st.floats(-math.pi, math.pi),
    quarter=st.integers(-2, 2),
    comms=COMMS,
)
def test_rotating_the_problem_rotates_the_trajectory(law, seed, phi, quarter, comms):
    """Rotation invariance, for any angle with the isotropic laws (scalar gains); the
    saturated law's tanh acts per world axis, so it is invariant under quarter turns only."""
    if law == "saturated":
        phi = quarter * math.pi / 2
    states = random_states(seed, 4)
    psi0 = 0.3
    base = simulate(invariance_scenario(law, states, (1.0, -0.5, psi0), comms))
    turned = states.copy()
    turned[:, 0], turned[:, 1] = rotate(states[:, 0], states[:, 1], phi)
    turned[:, 2] += phi
    sx, sy = rotate(1.0, -0.5, phi)
    moved = simulate(invariance_scenario(law, turned, (sx, sy, psi0 + phi), comms))
    for cx, cy in POINT_PAIRS + VECTOR_PAIRS:
        rx, ry = rotate(col(base, cx), col(base, cy), phi)
        np.testing.assert_allclose(col(moved, cx), rx, rtol=0, atol=1e-8)
        np.testing.assert_allclose(col(moved, cy), ry, rtol=0, atol=1e-8)
    np.testing.assert_allclose(col(moved, "theta"), col(base, "theta") + phi, rtol=0, atol=1e-8)
    for name in SCALARS:
        np.testing.assert_allclose(col(moved, name), col(base, name), rtol=0, atol=1e-8)


@settings(max_examples=30, deadline=None)
@given(
    law=st.sampled_from(LAWS),
    n=st.integers(3, 6),
    shift=st.integers(1, 5),
    seed=st.integers(0, 10_000),
)
def test_relabelling_around_the_ring_permutes_the_trajectories(law, n, shift, seed):
    """Robot i becomes robot (i + k) mod N with its state, its parameters and its slot: the
    ring is invariant under the cyclic shift, so the trajectories are just renumbered."""
    k = shift % n or 1
    rng = np.random.default_rng(seed)
    angles = 2 * np.pi * np.arange(n) / n + rng.normal(0.0, 0.2, n)
    slots = 3.0 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    robots = [
        {"m": float(rng.uniform(5, 15)), "J": float(rng.uniform(0.5, 2)),
         "L": float(rng.uniform(0.3, 0.7) * rng.choice([-1, 1])), "radius": 1e-3}
        for _ in range(n)
    ]  # fmt: skip
    states = np.zeros((n, 5))
    theta = rng.normal(0.0, 0.5, n)
    L = np.array([r["L"] for r in robots])
    hand = slots + rng.normal(0.0, 0.3, (n, 2))
    states[:, 0] = hand[:, 0] - L * np.cos(theta)
    states[:, 1] = hand[:, 1] - L * np.sin(theta)
    states[:, 2] = theta
    states[:, 3:] = rng.normal(0.0, 0.2, (n, 2))
    perm = (np.arange(n) + k) % n  # old robot i → new robot perm[i]

    def scenario(order):
        inverse = np.argsort(order)  # new robot j ← old robot inverse[j]
        return {
            "robots": [robots[i] for i in inverse],
            "law": {"name": law},
            "formation": {"shape": "custom", "offsets": slots[inverse].tolist(),
                          "centre": "centroid"},
            "motion": {"kind": "path", "path": [{"kind": "forward", "distance": 1.0}]},
            "initial": {"states": states[inverse].tolist()},
            "integration": {"duration": 3.0},
        }  # fmt: skip

    base = simulate(scenario(np.arange(n)))
    relabelled = simulate(scenario(perm))
    np.testing.assert_allclose(relabelled.log[:, perm], base.log, rtol=0, atol=1e-9)


# --------------------------------------------------------------------------- update order


UNCOUPLED = {
    "coupled": {"name": "coupled", "kf": 0.0, "df": 0.0},
    "passivity": {"name": "passivity", "kf": 0.0},
    "saturated": {"name": "saturated", "kf": 0.0},
}


@pytest.mark.parametrize("law", LAWS)
def test_update_order_matters_only_through_coupling(law):
    def run(order, law_spec):
        return simulate(make(law=law_spec, comms={"order": order},
                             integration={"duration": 20.0}))  # fmt: skip

    sync = run("synchronous", UNCOUPLED[law])
    seq = run("sequential", UNCOUPLED[law])
    assert np.array_equal(sync.log, seq.log)
    sync = run("synchronous", {"name": law})
    seq = run("sequential", {"name": law})
    assert np.abs(sync.log - seq.log).max() > 1e-6
    assert error(seq)[-1] < 1e-3


# --------------------------------------------------------------------------- comms, limits, noise


def test_packet_loss_and_latency_still_converge():
    clean = simulate(make(integration={"duration": 20.0}))
    lossy = simulate(
        make(comms={"loss": 0.3, "latency_neighbour": 0.05}, integration={"duration": 20.0})
    )
    assert not np.array_equal(clean.log, lossy.log)
    assert not lossy.diverged
    assert error(lossy)[-1] < 1e-3


def test_actuator_limits_always_hold():
    free = simulate(make(initial={"offset": [3.0, 1.0]}, integration={"duration": 20.0}))
    limited = simulate(
        make(
            initial={"offset": [3.0, 1.0]},
            limits={"force": 5.0, "torque": 0.5},
            integration={"duration": 20.0},
        )
    )
    F, tau = np.abs(col(limited, "F")), np.abs(col(limited, "tau"))
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(tau))
    assert F.max() <= 5.0 and tau.max() <= 0.5
    assert F.max() == 5.0 and tau.max() == 0.5  # the limits did bind …
    assert np.abs(col(free, "F")).max() > 5.0  # … because unlimited inputs are larger
    assert np.abs(col(free, "tau")).max() > 0.5
    assert error(limited)[-1] < 1e-3


def test_sensor_noise_perturbs_but_the_team_still_converges():
    sigma = 0.01
    noise = {"position": sigma, "heading": sigma, "speed": sigma, "turn_rate": sigma}
    clean = simulate(make(integration={"duration": 20.0}))
    noisy = simulate(make(noise=noise, integration={"duration": 20.0}))
    assert np.abs(col(noisy, "x") - col(clean, "x")).max() > 1e-4
    steady = tail(error(noisy))
    assert steady.max() < 5 * sigma
    assert steady.min() > tail(error(clean)).max()  # a noise floor, not convergence to 0


# --------------------------------------------------------------------------- divergence


def test_divergence_is_a_result_and_spares_the_batch():
    common = {"integration": {"control_period": 0.2, "duration": 20.0}}
    good_a = make(seed=1, **common)
    good_b = make(seed=2, **common)
    # k_p T/2 = 2 ≫ k_d = 0.01: far outside the ZOH bound
    bad = make(seed=3, law=coupled(20.0, 0.01, 0.0, 0.0), **common)
    batch = simulate_batch([good_a, bad, good_b])
    res = batch[1]
    assert res.diverged
    assert res.diverged_at is not None and 0.0 < res.diverged_at < 20.0
    assert res.t[-1] == pytest.approx(res.diverged_at)
    assert error(res)[-1] > 100.0  # the default divergence threshold
    team = res.metrics()["team"]
    assert team["diverged"] is True
    assert team["diverged_at_s"] == pytest.approx(res.diverged_at)
    assert batch.any_diverged
    for scenario, result in ((good_a, batch[0]), (good_b, batch[2])):
        solo = simulate(scenario)
        assert not result.diverged
        assert np.array_equal(result.log, solo.log)
        assert result.n_rows == round(20.0 / 0.2) + 1


# --------------------------------------------------------------------------- ḧ = ν in the run


def test_hand_acceleration_equals_nu_up_to_the_hold():
    """(ḣ(t_k+1) − ḣ(t_k))/T is the mean ḧ over a control period. With (F, τ) held ḧ = ν only
    at the tick, so the mismatch is O(T): halving T halves it."""

    def mismatch(period):
        res = simulate(
            {
                "robots": {"count": 3},
                "motion": {"kind": "path", "path": [{"kind": "turn_left", "radius": 3.0}]},
                "initial": {"position_noise": 0.3, "heading_noise": 0.3},
                "seed": 2,
                "integration": {
                    "dt": 1e-3,
                    "control_period": period,
                    "duration": 10.0,
                    "log_every": 1,
                },
            }
        )
        assert res.n_rows == round(10.0 / period) + 1  # one row per control tick
        hv = res.log[:, :, [COL["hvx"], COL["hvy"]]]
        nu = res.log[:, :, [COL["nu_x"], COL["nu_y"]]]
        fd = np.diff(hv, axis=0) / period
        return np.abs(fd - nu[:-1]).mean(), np.abs(nu).mean()

    coarse, nu_scale = mismatch(0.01)
    fine, _ = mismatch(0.005)
    assert coarse < 1e-2 * nu_scale  # ν really is the hand acceleration
    assert 1.5 < coarse / fine < 2.7


# ------------------------------------------------------- regressions (bugs found and fixed)


def test_constant_velocity_scenario_emits_no_runtime_warning():
    sc = make(motion={"kind": "constant_velocity", "velocity": [0.5, 0.0]})
    sc["integration"] = {"duration": 0.1}
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        simulate(sc)


def test_a_team_runs_as_alone_whatever_it_is_batched_with():
    """A batch keeps every physics step when one of its teams has latency; a team without
    latency in it must still move exactly as alone (bit for bit), under either integrator."""
    from formationlab.catalogue import get_scenario
    from formationlab.simulation import simulate, simulate_batch

    base = get_scenario("line-forward").with_overrides({"integration.duration": 4.0})
    for integrator in ("exact", "rk4"):
        plain = base.with_overrides({"model.integrator": integrator, "seed": base.seed + 1})
        delayed = base.with_overrides(
            {"model.integrator": integrator, "comms.latency_own": 0.2, "comms.loss": 0.1}
        )
        alone = simulate(plain).log
        batched = simulate_batch([plain, delayed])
        np.testing.assert_array_equal(batched[0].log, alone)
        np.testing.assert_array_equal(batched[1].log, simulate(delayed).log)


@pytest.mark.parametrize("log_every", [1, 3])
def test_unwritten_log_cells_are_nan_as_with_a_prefilled_log(log_every):
    """The engine allocates its log uninitialised and NaNs what it did not write: the rows
    after a team diverged and the inputs of the row it diverged at. The result equals a run
    into a log filled with NaN beforehand — in one go and in chunks (a resumed run)."""
    from formationlab.engine import log_rows, run_engine
    from formationlab.layout import N_LOG
    from formationlab.simulation import engine_inputs, prepare, to_scenario

    common = {"integration": {"control_period": 0.2, "duration": 20.0, "log_every": log_every}}
    teams = [
        prepare(to_scenario(make(seed=1, **common))),
        prepare(to_scenario(make(seed=3, law=coupled(20.0, 0.01, 0.0, 0.0), **common))),
    ]
    inp = engine_inputs(teams)
    got = run_engine(inp)
    assert got.diverged.tolist() == [False, True]
    n_teams, n = inp.state.shape[:2]
    prefilled = np.full((n_teams, inp.n_rows, n, N_LOG), np.nan)
    want = run_engine(inp, log=prefilled)
    np.testing.assert_array_equal(got.log, want.log)
    assert np.isnan(got.log[1, got.rows[1] :]).all() and not np.isnan(got.log[0]).any()
    # in chunks: each chunk's own log, concatenated
    chunks, carry, tick = [], None, 0
    while tick <= inp.n_ticks:
        part = run_engine(inp, carry=carry, ticks=7)
        r0, r1 = log_rows(tick, part.carry.tick, inp.log_every)
        assert part.log.shape[1] == r1 - r0
        chunks.append(part.log)
        carry, tick = part.carry, part.carry.tick
    np.testing.assert_array_equal(np.concatenate(chunks, axis=1), want.log)


def test_a_reused_log_buffer_gets_the_same_nans_as_a_fresh_log():
    """A sweep runs its chunks into one reused buffer: what the kernel did not write there (the
    rows after a team diverged, the inputs of the row it diverged at) must be NaN as in a fresh
    log, not what an earlier chunk or run left (those would count in the peaks)."""
    from formationlab.engine import log_rows, run_engine
    from formationlab.layout import LOG_F, LOG_NU, N_LOG
    from formationlab.simulation import engine_inputs, prepare, to_scenario

    common = {"integration": {"control_period": 0.2, "duration": 20.0}}
    teams = [
        prepare(to_scenario(make(seed=1, **common))),
        prepare(to_scenario(make(seed=3, law=coupled(20.0, 0.01, 0.0, 0.0), **common))),
    ]
    inp = engine_inputs(teams)
    fresh = run_engine(inp)
    row = fresh.rows[1] - 1  # the row of the tick team 1 diverged at: its inputs never computed
    assert fresh.diverged.tolist() == [False, True]
    assert np.isnan(fresh.log[1, row, :, LOG_F : LOG_NU + 2]).all()
    n_teams, n = inp.state.shape[:2]
    stale = np.full((n_teams, inp.n_rows, n, N_LOG), 1e6)  # what an earlier run left
    np.testing.assert_array_equal(run_engine(inp, log=stale).log, fresh.log)
    # in chunks of 9 rows through one buffer, as summaries.summarize_batch runs them
    buffer = np.full((n_teams, 9, n, N_LOG), 1e6)
    chunks, carry = [], None
    while carry is None or carry.tick <= inp.n_ticks:
        k0 = 0 if carry is None else carry.tick
        r0, r1 = log_rows(k0, min(inp.n_ticks + 1, k0 + 9), inp.log_every)
        out = buffer if r1 - r0 == 9 else np.full((n_teams, r1 - r0, n, N_LOG), 1e6)
        carry = run_engine(inp, out, carry=carry, ticks=9).carry
        chunks.append(out.copy())
    np.testing.assert_array_equal(np.concatenate(chunks, axis=1), fresh.log)
