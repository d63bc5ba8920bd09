"""Behaviour of formationlab.laws: the three laws' compiled kernels against independent numpy
implementations of paper Eqs. 3–5, the passivity Lyapunov solve and filter, and the registry.
"""

from __future__ import annotations

import dataclasses
import math

import numba as nb
import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp
from typer.testing import CliRunner

from formationlab.cli import app
from formationlab.errors import ConfigError, DuplicateNameError, UnknownNameError
from formationlab.formations import SHAPES, shape_names
from formationlab.laws import LAW_SIGNATURE, get_law, law_names, register_law
from formationlab.laws.passivity import filter_matrices, solve_p
from formationlab.registry import Registry
from formationlab.simulation import simulate

# --------------------------------------------------------------------------- helpers


def random_hurwitz(rng: np.random.Generator) -> np.ndarray:
    """A random, generally non-symmetric 2×2 matrix with eigenvalues' real parts ≤ −0.2."""
    M = rng.normal(size=(2, 2)) * rng.uniform(0.2, 3.0)
    shift = np.linalg.eigvals(M).real.max() + rng.uniform(0.2, 3.0)
    return M - shift * np.eye(2)


def random_pd(rng: np.random.Generator) -> np.ndarray:
    B = rng.normal(size=(2, 2))
    return B @ B.T + rng.uniform(0.1, 2.0) * np.eye(2)


def lyapunov_kron(A: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """P from AᵀP + PA = −Q by the Kronecker form (independent of scipy's Lyapunov solver)."""
    eye = np.eye(2)
    K = np.kron(eye, A.T) + np.kron(A.T, eye)  # column-major vec: vec(AᵀP + PA)
    return np.linalg.solve(K, -Q.flatten(order="F")).reshape(2, 2, order="F")


def integral_of_expm(A: np.ndarray, T: float) -> np.ndarray:
    """∫₀ᵀ e^{As} ds from the exponential of the block matrix [[A, I], [0, 0]]·T."""
    block = np.zeros((4, 4))
    block[:2, :2] = A
    block[:2, 2:] = np.eye(2)
    return scipy.linalg.expm(block * T)[:2, 2:]


def random_team(rng: np.random.Generator, n: int = 7, max_degree: int = 4):
    """Random CSR neighbour lists (degree 0…max_degree, repeats allowed as in the N = 2 ring)."""
    lists = []
    for i in range(n):
        others = [j for j in range(n) if j != i]
        lists.append(list(rng.choice(others, size=rng.integers(0, max_degree + 1))))
    ptr = np.zeros(n + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([len(x) for x in lists])
    idx = np.array([j for x in lists for j in x], dtype=np.int64)
    e = int(ptr[-1])
    eh = rng.normal(size=(n, 2)) * 2.0
    ev = rng.normal(size=(n, 2)) * 2.0
    nh = rng.normal(size=(e, 2)) * 2.0  # what reached robot i over edge e (delayed/lost data)
    nv = rng.normal(size=(e, 2)) * 2.0
    return ptr, idx, eh, ev, nh, nv


def call_kernel(law, params, ptr, idx, eh, ev, nh, nv, state, i0, i1):
    """Call a law's compiled kernel the way the engine does; returns (ν, new state)."""
    n = eh.shape[0]
    nu = np.full((n, 2), 12345.0)  # sentinel: rows outside [i0, i1) must stay untouched
    state = np.ascontiguousarray(state, dtype=np.float64).copy()
    law.kernel(
        np.ascontiguousarray(params, dtype=np.float64),
        eh, ev, ptr, idx, nh, nv, state, nu, i0, i1,
    )  # fmt: skip
    return nu, state


def coupled_reference(KG, DG, KF, DF, ptr, eh, ev, nh, nv):
    """Paper Eq. 3: ν_i = −K_G h̃_i − D_G ḣ̃_i − Σ_j [K_F (h̃_i − h̃_j) + D_F (ḣ̃_i − ḣ̃_j)]."""
    nu = np.zeros_like(eh)
    for i in range(len(eh)):
        total = -KG @ eh[i] - DG @ ev[i]
        for e in range(ptr[i], ptr[i + 1]):
            total -= KF @ (eh[i] - nh[e]) + DF @ (ev[i] - nv[e])
        nu[i] = total
    return nu


def passivity_reference(KG, D, KF, A, Q, T, ptr, eh, ev, nh, xhat):
    """Paper Eq. 4 in its dirty-derivative form ν = −K_G h̃ − P x̂̇ − D ḣ̃ − Σ K_F (h̃_i − h̃_j),
    x̂̇ = A x̂ + h̃; the filter advanced over T with h̃ held: x̂(T) = e^{AT} x̂ + ∫₀ᵀe^{As}ds h̃."""
    P = lyapunov_kron(A, Q)
    phi = scipy.linalg.expm(A * T)
    gamma = integral_of_expm(A, T)
    nu = np.zeros_like(eh)
    new = xhat.copy()
    for i in range(len(eh)):
        xdot = A @ xhat[i] + eh[i]
        total = -KG @ eh[i] - P @ xdot - D @ ev[i]
        for e in range(ptr[i], ptr[i + 1]):
            total -= KF @ (eh[i] - nh[e])
        nu[i] = total
        new[i] = phi @ xhat[i] + gamma @ eh[i]
    return nu, new


def saturated_reference(kg, d, kf, k, ptr, eh, ev, nh):
    """Paper Eq. 5, tanh per component."""
    nu = np.zeros_like(eh)
    for i in range(len(eh)):
        coupling = sum((np.tanh(k * (eh[i] - nh[e])) for e in range(ptr[i], ptr[i + 1])), 0.0)
        nu[i] = -kg * np.tanh(k * eh[i]) - d * np.tanh(k * ev[i]) - kf * coupling
    return nu


def ranges(rng: np.random.Generator, n: int) -> list[tuple[int, int]]:
    """The whole team (synchronous order), single robots (sequential order), a random slice."""
    a, b = sorted(rng.choice(n + 1, 2, replace=False))
    return [(0, n), (0, 1), (n - 1, n), (int(a), int(b))]


def assert_only_rows_written(nu, i0, i1):
    outside = np.r_[0:i0, i1 : len(nu)]
    assert np.all(nu[outside] == 12345.0)
    assert not np.any(nu[i0:i1] == 12345.0)


# --------------------------------------------------------------------------- passivity: P and Φ, Γ


def test_solve_p_solves_the_lyapunov_equation():
    rng = np.random.default_rng(21)
    for k in range(300):
        A = random_hurwitz(rng)
        if k % 3 == 0:  # also symmetric A
            A = 0.5 * (A + A.T) - rng.uniform(0.1, 1.0) * np.eye(2)
            A -= max(0.0, np.linalg.eigvalsh(A).max() + 0.1) * np.eye(2)
        Q = random_pd(rng)
        P = solve_p(A, Q)
        residual = A.T @ P + P @ A + Q
        assert np.abs(residual).max() <= 1e-10 * max(1.0, np.abs(Q).max())
        np.testing.assert_array_equal(P, P.T)
        assert np.all(np.linalg.eigvalsh(P) > 0)
        np.testing.assert_allclose(P, lyapunov_kron(A, Q), rtol=1e-9, atol=1e-12)


def test_solve_p_scalars_mean_multiples_of_identity():
    np.testing.assert_allclose(solve_p(-5.0, 100.0), 10.0 * np.eye(2), rtol=1e-14)
    np.testing.assert_allclose(solve_p(-0.5, 3.0), 3.0 * np.eye(2), rtol=1e-14)


@pytest.mark.parametrize(
    "A",
    [[[1.0, 0.0], [0.0, -1.0]], 1.0, 0.0, [[0.0, 1.0], [-1.0, 0.0]], [[0.0, 0.0], [0.0, -2.0]],
     [[-1.0, 5.0], [0.0, 0.5]]],
    ids=["saddle", "scalar+1", "scalar0", "centre", "marginal", "nonsym-unstable"],
)  # fmt: skip
def test_non_hurwitz_A_rejected(A):
    with pytest.raises(ConfigError, match=r"^law\.A: got .*, expected .*(Hurwitz|< 0)") as info:
        get_law("passivity").parse_gains({"A": A})
    assert info.value.field == "law.A"


@pytest.mark.parametrize(
    ("sets", "line"),
    [
        (["law.name=passivity", "law.A=1.0"], "law.A: got 1.0, expected a number < 0"),
        (["law.kg=-1"], "law.kg: got -1, expected a gain > 0"),
        (["law.name=saturated", "law.k=.nan"], "law.k: got nan, expected a finite number"),
    ],
)
def test_a_bad_gain_on_the_command_line_is_one_error_line_and_exit_2(sets, line, tmp_path):
    args = ["run", "line-forward", "--out", str(tmp_path / "out")]
    for item in sets:
        args += ["--set", item]
    res = CliRunner().invoke(app, args, catch_exceptions=False)
    assert res.exit_code == 2
    (only,) = res.stderr.strip().splitlines()
    assert only.startswith(f"error: {line}")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "Q",
    [[[1.0, 0.0], [0.0, -1.0]], -1.0, 0.0, [[1.0, 0.0], [0.0, 0.0]], [[1.0, 2.0], [0.0, 1.0]]],
    ids=["indefinite", "scalar-1", "scalar0", "semidefinite", "nonsymmetric"],
)
def test_non_pd_Q_rejected(Q):
    with pytest.raises(ConfigError, match=r"^law\.Q: got ") as info:
        get_law("passivity").parse_gains({"Q": Q})
    assert info.value.field == "law.Q"
    assert re_any(str(info.value), ["positive definite", "> 0", "symmetric"])


def re_any(text: str, needles: list[str]) -> bool:
    return any(n in text for n in needles)


def test_passivity_accepts_nonsymmetric_hurwitz_A():
    gains = get_law("passivity").parse_gains({"A": [[-1.0, 5.0], [0.0, -0.5]], "Q": 4.0})
    np.testing.assert_array_equal(gains["A"], [[-1.0, 5.0], [0.0, -0.5]])


@pytest.mark.parametrize("T", [1e-3, 0.01, 0.3, 2.0])
def test_filter_matrices_match_the_ode(T):
    """x̂(T) = Φ x̂(0) + Γ h̃ solves x̂̇ = A x̂ + h̃ with h̃ held (solve_ivp, DOP853 at 1e-12)."""
    rng = np.random.default_rng(int(T * 1000) + 22)
    for _ in range(20):
        A = random_hurwitz(rng)
        x0, h = rng.normal(size=2), rng.normal(size=2)
        phi, gamma = filter_matrices(A, T)
        sol = solve_ivp(
            lambda t, x, A=A, h=h: A @ x + h, (0.0, T), x0, method="DOP853", rtol=1e-12,
            atol=1e-14,
        )  # fmt: skip
        np.testing.assert_allclose(phi @ x0 + gamma @ h, sol.y[:, -1], rtol=1e-9, atol=1e-11)


# --------------------------------------------------------------------------- kernels


def test_coupled_kernel_is_equation_3_with_matrix_gains():
    rng = np.random.default_rng(23)
    law = get_law("coupled")
    for _ in range(30):
        ptr, idx, eh, ev, nh, nv = random_team(rng)
        # deliberately non-symmetric gains: a transposed or swapped block would show
        gains = {k: rng.normal(size=(2, 2)) for k in ("kg", "dg", "kf", "df")}
        params = law.pack(gains, 0.01)
        want = coupled_reference(gains["kg"], gains["dg"], gains["kf"], gains["df"], ptr, eh,
                                 ev, nh, nv)  # fmt: skip
        for i0, i1 in ranges(rng, len(eh)):
            nu, _ = call_kernel(law, params, ptr, idx, eh, ev, nh, nv, np.zeros((7, 1)), i0, i1)
            assert_only_rows_written(nu, i0, i1)
            np.testing.assert_allclose(nu[i0:i1], want[i0:i1], rtol=1e-12, atol=1e-12)


def test_coupled_kernel_with_scalar_gains():
    rng = np.random.default_rng(24)
    law = get_law("coupled")
    ptr, idx, eh, ev, nh, nv = random_team(rng)
    gains = law.parse_gains({"kg": 1.5, "dg": 2.5, "kf": 0.25, "df": 0.75})
    nu, _ = call_kernel(law, law.pack(gains, 0.01), ptr, idx, eh, ev, nh, nv,
                        np.zeros((7, 1)), 0, 7)  # fmt: skip
    I2 = np.eye(2)
    want = coupled_reference(1.5 * I2, 2.5 * I2, 0.25 * I2, 0.75 * I2, ptr, eh, ev, nh, nv)
    np.testing.assert_allclose(nu, want, rtol=1e-13, atol=1e-13)


def test_passivity_kernel_is_equation_4_with_matrix_gains():
    rng = np.random.default_rng(25)
    law = get_law("passivity")
    for _ in range(30):
        ptr, idx, eh, ev, nh, nv = random_team(rng)
        gains = {k: rng.normal(size=(2, 2)) for k in ("kg", "d", "kf")}
        gains["A"] = random_hurwitz(rng)
        gains["Q"] = random_pd(rng)
        T = float(rng.choice([1e-3, 0.01, 0.1]))
        params = law.pack(gains, T)
        xhat = rng.normal(size=(7, 2))
        want_nu, want_x = passivity_reference(
            gains["kg"], gains["d"], gains["kf"], gains["A"], gains["Q"], T, ptr, eh, ev, nh, xhat
        )
        for i0, i1 in ranges(rng, 7):
            nu, x = call_kernel(law, params, ptr, idx, eh, ev, nh, nv, xhat, i0, i1)
            assert_only_rows_written(nu, i0, i1)
            np.testing.assert_allclose(nu[i0:i1], want_nu[i0:i1], rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(x[i0:i1], want_x[i0:i1], rtol=1e-9, atol=1e-12)
            outside = np.r_[0:i0, i1:7]
            np.testing.assert_array_equal(x[outside], xhat[outside])


def test_passivity_initial_state_zeroes_the_filter_derivative():
    """x̂(0) = −A⁻¹ h̃(0), so x̂̇(0) = A x̂(0) + h̃(0) = 0."""
    rng = np.random.default_rng(26)
    law = get_law("passivity")
    A = random_hurwitz(rng)
    gains = law.parse_gains({"A": A.tolist()})
    err = rng.normal(size=(6, 2))
    x0 = law.initial_state(gains, err)
    np.testing.assert_allclose(x0 @ A.T + err, 0.0, atol=1e-12)


def test_saturated_kernel_is_equation_5():
    rng = np.random.default_rng(27)
    law = get_law("saturated")
    for _ in range(30):
        ptr, idx, eh, ev, nh, nv = random_team(rng)
        kg, d, kf, k = rng.uniform(0.1, 3.0, 4)
        params = law.pack(law.parse_gains({"kg": kg, "d": d, "kf": kf, "k": k}), 0.01)
        want = saturated_reference(kg, d, kf, k, ptr, eh, ev, nh)
        for i0, i1 in ranges(rng, 7):
            nu, _ = call_kernel(law, params, ptr, idx, eh, ev, nh, nv, np.zeros((7, 1)), i0, i1)
            assert_only_rows_written(nu, i0, i1)
            np.testing.assert_allclose(nu[i0:i1], want[i0:i1], rtol=1e-13, atol=1e-13)


def test_saturated_output_bounded_on_huge_inputs():
    """|ν_i| ≤ k_g + d + deg(i)·k_f per axis, whatever the errors (here up to ~1e6)."""
    rng = np.random.default_rng(28)
    law = get_law("saturated")
    for trial in range(200):
        ptr, idx, eh, ev, nh, nv = random_team(rng, n=9, max_degree=6)
        scale = 1e6
        eh, ev, nh, nv = (a * scale / 2.0 for a in (eh, ev, nh, nv))
        if trial % 2:  # all errors of one sign: tanh saturates, the bound is attained
            eh, ev = np.abs(eh) + scale, np.abs(ev) + scale
            nh = -np.abs(nh) - scale
        kg, d, kf = rng.uniform(0.0, 5.0, 3)
        k = rng.uniform(0.01, 10.0)
        gains = law.parse_gains({"kg": kg + 1e-3, "d": d, "kf": kf, "k": k})
        nu, _ = call_kernel(law, law.pack(gains, 0.01), ptr, idx, eh, ev, nh, nv,
                            np.zeros((9, 1)), 0, 9)  # fmt: skip
        deg = np.diff(ptr)
        bound = gains["kg"] + gains["d"] + deg * gains["kf"]
        assert np.all(np.abs(nu) <= bound[:, None] * (1 + 1e-15))
        assert np.all(np.abs(nu) <= law.nu_bound(gains, int(deg.max())) * (1 + 1e-15))
        if trial % 2:
            np.testing.assert_allclose(nu, -np.broadcast_to(bound[:, None], nu.shape), rtol=1e-14)


def test_passivity_without_damping_ignores_every_velocity():
    """d = 0: ν uses no velocity at all — perturbing own ev and neighbours' nv changes nothing."""
    rng = np.random.default_rng(29)
    law = get_law("passivity")
    for _ in range(20):
        ptr, idx, eh, ev, nh, nv = random_team(rng)
        gains = law.parse_gains({"kg": 1.3, "d": 0.0, "kf": 0.7, "A": random_hurwitz(rng).tolist()})
        params = law.pack(gains, 0.01)
        xhat = rng.normal(size=(7, 2))
        nu0, x0 = call_kernel(law, params, ptr, idx, eh, ev, nh, nv, xhat, 0, 7)
        ev2 = ev + rng.normal(size=ev.shape) * 100.0
        nv2 = nv + rng.normal(size=nv.shape) * 100.0
        nu1, x1 = call_kernel(law, params, ptr, idx, eh, ev2, nh, nv2, xhat, 0, 7)
        np.testing.assert_array_equal(nu0, nu1)
        np.testing.assert_array_equal(x0, x1)
        # with d > 0 the own velocity matters (the perturbation is seen), neighbours' never do
        gains_d = law.parse_gains({**{k: v for k, v in gains.items()}, "d": 0.5})
        params_d = law.pack(gains_d, 0.01)
        nu2, _ = call_kernel(law, params_d, ptr, idx, eh, ev, nh, nv, xhat, 0, 7)
        nu3, _ = call_kernel(law, params_d, ptr, idx, eh, ev2, nh, nv, xhat, 0, 7)
        nu4, _ = call_kernel(law, params_d, ptr, idx, eh, ev, nh, nv2, xhat, 0, 7)
        assert np.all(nu2 != nu3)
        np.testing.assert_array_equal(nu2, nu4)


# --------------------------------------------------------------------------- registry


@pytest.mark.parametrize("name", law_names())
def test_registered_law_defaults_parse_and_pack(name):
    law = get_law(name)
    gains = law.parse_gains({})
    # every declared gain, and the derived values (solved once) the law declares
    assert set(gains) - set(law.derived) == set(law.gain_names())
    for period in (1e-3, 0.01, 0.5):
        vec = law.pack(gains, period)
        assert vec.ndim == 1 and vec.dtype == np.float64 and vec.size > 0
        assert np.all(np.isfinite(vec))
    # the defaults given explicitly, and the resolved (plain data) gains, parse to the same
    for given in (law.defaults(), law.resolved(gains)):
        again = law.parse_gains(given)
        for key in gains:
            np.testing.assert_array_equal(np.asarray(again[key]), np.asarray(gains[key]))
    # the kernel was compiled with the fixed signature the engine calls
    assert LAW_SIGNATURE.args in law.kernel.signatures


def test_expected_laws_registered():
    assert {"coupled", "passivity", "saturated"} <= set(law_names())
    passivity = get_law("passivity")
    P = passivity.resolved(passivity.parse_gains({}))["P"]
    np.testing.assert_allclose(P, [[10.0, 0.0], [0.0, 10.0]], rtol=1e-14)


@pytest.mark.parametrize("name", law_names())
def test_unknown_gain_name_suggests(name):
    law = get_law(name)
    first = law.gain_names()[0]
    with pytest.raises(UnknownNameError) as info:
        law.parse_gains({first + "x": 1.0})
    text = str(info.value)
    assert text.startswith(f"law.{first}x: got '{first}x'")
    assert f"did you mean '{first}'" in text


def bad_values(spec) -> list:
    values = [math.nan, math.inf, -math.inf, True, False, None, "fast", [1.0, 2.0]]
    values.append(1.0 if spec.require == "hurwitz" else -1.0)  # the wrong sign
    if spec.matrix:
        values += [[[math.nan, 0.0], [0.0, 1.0]], [[1.0, 0.0], [0.0, math.inf]]]
    return values


@pytest.mark.parametrize(
    ("name", "gain"), [(law, g.name) for law in law_names() for g in get_law(law).gains]
)
def test_bad_gain_values_rejected_with_field_name(name, gain):
    law = get_law(name)
    spec = next(g for g in law.gains if g.name == gain)
    for value in bad_values(spec):
        with pytest.raises(ConfigError) as info:
            law.parse_gains({gain: value})
        assert info.value.field == f"law.{gain}", value
        assert str(info.value).startswith(f"law.{gain}: got "), value
        assert "expected" in str(info.value)


@pytest.mark.parametrize(
    ("name", "gain"), [(law, g.name) for law in law_names() for g in get_law(law).gains]
)
def test_gain_zero_boundary(name, gain):
    """0 is a valid semidefinite/non-negative gain and an invalid definite/positive one."""
    law = get_law(name)
    spec = next(g for g in law.gains if g.name == gain)
    if spec.require in ("psd", "nonnegative"):
        assert law.parse_gains({gain: 0.0})[gain] == 0.0
    else:
        with pytest.raises(ConfigError, match=rf"law\.{gain}"):
            law.parse_gains({gain: 0.0})


def test_registering_a_duplicate_name_raises():
    coupled = get_law("coupled")
    with pytest.raises(DuplicateNameError, match="coupled"):
        register_law(dataclasses.replace(coupled, description="an impostor"))
    assert get_law("coupled") is coupled


def _plain_python_kernel(params, eh, ev, ptr, idx, nh, nv, state, nu, i0, i1):
    nu[i0:i1] = 0.0


def test_registering_a_kernel_without_law_signature_raises():
    template = get_law("coupled")
    lazy = nb.njit(_plain_python_kernel)  # compiled lazily: no signature at all
    wrong = nb.njit("void(float64[::1], int64)")(lambda params, i: None)
    for kernel in (_plain_python_kernel, lazy, wrong):
        candidate = dataclasses.replace(template, name="test_unsigned_law", kernel=kernel)
        with pytest.raises(TypeError, match="LAW_SIGNATURE"):
            register_law(candidate)
    assert "test_unsigned_law" not in law_names()


@nb.njit(LAW_SIGNATURE)
def _own_p_kernel(params, eh, ev, ptr, idx, nh, nv, state, nu, i0, i1):
    for i in range(i0, i1):
        nu[i, 0] = -params[0] * eh[i, 0]
        nu[i, 1] = -params[0] * eh[i, 1]


def test_a_law_registered_at_run_time_is_simulated_by_name():
    """The plug-in path: register a kernel, name it in a scenario, the engine calls it with
    each robot's own error (the registration is undone after the test, tests/conftest.py)."""
    template = get_law("coupled")
    register_law(
        dataclasses.replace(
            template,
            name="test-own-p",
            gains=(dataclasses.replace(template.gains[0], name="g", default=0.7),),
            kernel=_own_p_kernel,
            pack=lambda gains, period: np.array([gains["g"]]),
            check=None,
            resolve=None,
            linear=None,
        )
    )
    res = simulate(
        {
            "law": {"name": "test-own-p", "g": 0.7, "feedforward": False},
            "motion": {"kind": "static"},
            "initial": {"offset": [0.4, -0.2]},
            "integration": {"duration": 2.0},
        }
    )
    assert res.scenario["law"] == {"name": "test-own-p", "feedforward": False, "g": 0.7}
    for axis in "xy":
        error = res.column(f"h{axis}") - res.column(f"h{axis}_d")
        np.testing.assert_allclose(res.column(f"nu_{axis}"), -0.7 * error, rtol=1e-12, atol=1e-12)
    assert np.abs(res.column("nu_x")[0]).max() > 0.1  # the offset is seen: not trivially zero


def test_unregister_returns_the_item_and_refuses_an_unknown_name_like_get():
    laws = Registry("law", "law.name")
    laws.register("coupled", 1)
    laws.register("saturated", 2)
    assert laws.unregister("coupled") == 1
    assert laws.names() == ["saturated"]
    for call in (laws.get, laws.unregister):
        with pytest.raises(UnknownNameError) as info:
            call("coupled")
        assert str(info.value) == "law.name: got 'coupled', expected one of saturated"
    with pytest.raises(UnknownNameError, match="did you mean 'saturated'"):
        laws.unregister("saturatd")
    assert laws.names() == ["saturated"]


def test_restore_puts_back_names_items_and_order():
    reg = Registry("thing")
    for k, name in enumerate("abc"):
        reg.register(name, k)
    token = reg.snapshot()
    reg.unregister("a")
    reg.register("a", 10)  # now last, with another item
    reg.register("d", 3)
    reg.restore(token)
    assert reg.items() == [("a", 0), ("b", 1), ("c", 2)]
    reg.register("e", 4)  # a restored registry is not tied to the snapshot
    reg.restore(token)
    assert reg.names() == ["a", "b", "c"]
    with pytest.raises(ValueError, match="not a snapshot of this thing registry"):
        Registry("thing").restore(token)


def test_temporarily_undoes_changes_even_when_the_block_raises():
    reg = Registry("thing")
    reg.register("kept", 1)
    with pytest.raises(RuntimeError), reg.temporarily():
        reg.register("added", 2)
        reg.unregister("kept")
        raise RuntimeError
    assert reg.items() == [("kept", 1)]


def test_restore_all_covers_the_package_registries_and_new_ones():
    made_here = Registry("gadget")
    made_here.register("one", 1)
    saved = Registry.snapshot_all()
    register_law(dataclasses.replace(get_law("coupled"), name="test-impostor"))
    SHAPES.register("test-blob", SHAPES.get("line"))
    made_here.register("two", 2)
    Registry.restore_all(saved)
    assert "test-impostor" not in law_names()
    assert "test-blob" not in shape_names()
    assert made_here.names() == ["one"]
