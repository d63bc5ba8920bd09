"""T* and τ* on the linear model: against the closed form, against simulation, and as JSON."""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from formationlab.analysis import closed_form, critical_values, explanation, predict
from formationlab.catalogue import get_scenario
from formationlab.cli import app
from formationlab.metrics import formation_error
from formationlab.scenario import parse_scenario
from formationlab.simulation import simulate_batch


def _scenario(**sections):
    base = {"law": {"name": "coupled", "kg": 1.0, "dg": 2.0, "kf": 0.5, "df": 2.0}}
    base.update(sections)
    return parse_scenario(base)


@pytest.mark.parametrize("n", [3, 5, 8])
def test_the_critical_period_is_the_closed_form_sampling_bound(n):
    """No latency: the exact ZOH bound of the slowest-sampled mode, to the engine's dt."""
    sc = _scenario(robots={"count": n})
    t_star = critical_values(sc).control_period
    exact, _ = closed_form(sc.compile()).sampling_limit
    assert exact - sc.integration.dt <= t_star <= exact


@pytest.mark.parametrize("period", [0.005, 0.01, 0.02])
def test_the_critical_latency_is_the_delay_margin_less_half_a_period(period):
    """A sampled controller loses about T/2 of the continuous-time delay margin."""
    sc = _scenario(integration={"control_period": period})
    tau = critical_values(sc).latency
    margin, _ = closed_form(sc.compile()).delay_limit
    assert tau == pytest.approx(margin - period / 2, abs=period / 4 + sc.integration.dt)


def test_latencies_scale_together_in_the_scenario_ratio():
    b = critical_values(_scenario(comms={"latency_own": 0.04, "latency_neighbour": 0.02}))
    assert b.latency_own == pytest.approx(2 * b.latency_neighbour, abs=0.002)
    assert b.latency == b.latency_own


def test_simulation_flips_across_the_predicted_bounds_at_rest():
    """5 % either side of T* and of τ*, from a small perturbation: the error shrinks below the
    bound and grows above it."""
    base = _scenario(
        initial={"position_noise": 0.01}, seed=3, integration={"duration": 60.0},
        metrics={"divergence_threshold": 1.0},
    )  # fmt: skip
    b = critical_values(base)

    def latency(x):
        return {"comms.latency_own": x, "comms.latency_neighbour": x}

    cases = [
        base.with_overrides({"integration.control_period": round(0.95 * b.control_period, 3)}),
        base.with_overrides({"integration.control_period": round(1.05 * b.control_period, 3)}),
        base.with_overrides(latency(round(0.95 * b.latency, 3))),
        base.with_overrides(latency(round(1.05 * b.latency, 3))),
    ]
    grew = []
    for r in simulate_batch(cases):
        e = formation_error(r.log)
        grew.append(bool(r.diverged or e[-1] > e[0]))
    assert grew == [False, True, False, True]


def test_explain_json_has_every_field_with_its_type():
    runner = CliRunner()
    out = runner.invoke(
        app, ["explain", "line-forward", "--json", "--set", "comms.latency_own=0.3",
              "--set", "comms.latency_neighbour=0.3"],
    )  # fmt: skip
    assert out.exit_code == 0, out.output
    data = json.loads(out.output)
    assert data["verdict"] in ("converges", "oscillates", "marginal", "diverges")
    for key in ("spectral_radius", "decay_rate_per_s", "oscillation_hz",
                "critical_control_period_s", "critical_latency_s"):  # fmt: skip
        assert isinstance(data[key], float) and math.isfinite(data[key]), key
    assert data["responsible"] == "latency"
    assert data["margins"]["latency"] == pytest.approx(data["critical_latency_s"] / 0.3, rel=1e-3)
    assert {m["mode"] for m in data["margins"]["closed_form_modes"]} == set(range(5))
    modes = data["margins"]["modes"]  # a ring of 5: three distinct adjacency modes
    assert len(modes) == 3
    assert min(m["critical_latency_s"] for m in modes) == data["critical_latency_s"]
    assert max(m["spectral_radius"] for m in modes) == pytest.approx(data["spectral_radius"])
    # a mode that diverges at these gains converges with them scaled below its margin
    assert all((m["gain_margin"] > 1) == (m["spectral_radius"] < 1) for m in modes)
    assert any(m["spectral_radius"] > 1 for m in modes)
    assert data["operating_point"] == {
        "kind": "straight", "speed_m_s": 0.5, "hand_m": 0.5, "backward": False,
        "description": data["operating_point"]["description"],
    }  # fmt: skip
    assert any("τ*" in w for w in data["warnings"]) == (
        abs(0.3 / data["critical_latency_s"] - 1) <= 0.1
    )
    assert data["region_of_attraction"] is None  # diverges: nothing to estimate by default
    assert data["mean_square"] is None  # no packet loss


def test_near_a_bound_the_region_of_attraction_is_estimated_and_shrinks_toward_it():
    """Within 10 % of τ* explain estimates (by simulation) how large an initial error still
    converges; further from the bound a larger one does; past it, none."""
    from formationlab.analysis.region import region_of_attraction

    sc = get_scenario("line-forward")
    tau = critical_values(sc).latency
    near = explanation(sc.with_overrides({"comms.latency_own": 0.93 * tau,
                                          "comms.latency_neighbour": 0.93 * tau}))  # fmt: skip
    region = near["region_of_attraction"]
    assert region["initial_error_m"] is not None and not region["lower_bound"]
    assert 0.2 < region["initial_error_m"] < region["tested_up_to_m"]
    farther = region_of_attraction(sc.with_overrides(
        {"comms.latency_own": 0.5 * tau, "comms.latency_neighbour": 0.5 * tau}))  # fmt: skip
    assert farther.initial_error_m > 1.5 * region["initial_error_m"]
    past = region_of_attraction(sc.with_overrides(
        {"comms.latency_own": 1.1 * tau, "comms.latency_neighbour": 1.1 * tau}))  # fmt: skip
    assert past.initial_error_m is None


def test_a_setting_near_its_bound_is_warned_about():
    sc = _scenario()
    tau = critical_values(sc).latency
    near = explanation(sc.with_overrides({"comms.latency_own": 0.95 * tau,
                                          "comms.latency_neighbour": 0.95 * tau}))  # fmt: skip
    assert any("within 10 % of τ*" in w for w in near["warnings"])
    assert explanation(sc)["warnings"] == []


def test_bad_input_to_explain_json_is_one_line_and_exit_2():
    out = CliRunner().invoke(app, ["explain", "line-forward", "--json", "--set", "law.kf=-1"])
    assert out.exit_code == 2
    assert len(out.output.strip().splitlines()) == 1 and "law.kf" in out.output


def _cruising(law: str, speed: float, **sections):
    motion = (
        {"kind": "static"}
        if speed == 0
        else {"kind": "constant_velocity", "velocity": [speed, 0.0]}
    )
    base = {
        "robots": {"count": 5}, "law": {"name": law}, "motion": motion,
        "formation": {"shape": "line", "spacing": 1.5}, "seed": 3,
        "initial": {"position_noise": 0.01, "heading_noise": 0.0, "offset": [0.0, 0.0]},
        "integration": {"duration": 40.0},
    }  # fmt: skip
    base.update(sections)
    return parse_scenario(base)


@pytest.mark.parametrize("law", ["coupled", "passivity"])
@pytest.mark.parametrize("speed", [0.0, 0.5, 1.0])
def test_the_bounds_of_a_cruising_team_match_simulation(law, speed):
    """Predicted T* and τ* against simulation (bisection, small perturbation), within 5 %:
    at rest, and cruising straight at 0.5 and 1 m/s (before the heading's dynamics were
    modelled, 8–65 % off)."""
    from formationlab.analysis.validate import compare

    for check in compare(_cruising(law, speed)):
        assert abs(check.error) < 0.05, (check.what, check.predicted, check.simulated)


@pytest.mark.slow
@pytest.mark.parametrize(
    "sections",
    [
        pytest.param({"robots": {"count": 3}}, id="N=3"),
        pytest.param({"robots": {"count": 12}}, id="N=12"),
        pytest.param({"comms": {"order": "sequential"}}, id="sequential"),
        # backward: the robots turn round first, then the model of the turned team holds
        pytest.param(
            {"motion": {"kind": "constant_velocity", "velocity": [-0.5, 0.0]}}, id="backward"
        ),
    ],
)
def test_the_bounds_of_other_cruising_teams_match_simulation(sections):
    from formationlab.analysis.explain import moving_backward
    from formationlab.analysis.validate import compare

    sc = _cruising("coupled", 0.5, **sections)
    assert moving_backward(sc) == ("motion" in sections)

    for check in compare(sc):
        assert abs(check.error) < 0.05, (check.what, check.predicted, check.simulated)


@pytest.mark.slow
@pytest.mark.parametrize("law", ["coupled", "passivity"])
def test_the_bounds_of_a_team_turning_on_an_arc_match_simulation(law):
    """A 6 m wide line circling on a 5 m arc at 0.5 m/s: each robot at its own speed
    (0.2–0.8 m/s) in the model across the motion. Before, with every robot at the cruise
    speed, coupled's were 3.8 % high and passivity's τ* 5.4 % low."""
    from formationlab.analysis.predict import arcs
    from formationlab.analysis.validate import compare

    arc = {"kind": "path", "cruise_speed": 0.5, "max_accel": 10.0,
           "path": [{"kind": "turn_left", "radius": 5.0, "angle_deg": 360.0}] * 2}  # fmt: skip
    sc = _cruising(law, 0.5, motion=arc)
    assert sorted(arcs(sc)[0][2]) == pytest.approx([0.2, 0.35, 0.5, 0.65, 0.8])
    assert explanation(sc, region=False)["operating_point"]["kind"] == "arc"
    for check in compare(sc):
        assert abs(check.error) < 0.05, (check.what, check.predicted, check.simulated)


@pytest.mark.parametrize("latency", [0.1, 0.2, 0.23, 0.3, 0.35, 0.4])
def test_explain_and_run_agree_on_the_cruising_line(latency):
    """line-forward (0.5 m/s): predicted diverges iff the run's error grows while it cruises
    (away from the bound, τ* = 0.259 s; it used to say "oscillates" at 0.3 s)."""
    import numpy as np

    import formationlab as fl
    from formationlab.analysis import predict
    from formationlab.simulation import simulate

    sc = fl.get_scenario("line-forward").with_overrides(
        {"comms.latency_own": latency, "comms.latency_neighbour": latency}
    )
    r = simulate(sc)
    e = formation_error(r.log)
    t20, t45 = np.searchsorted(r.t, [20.0, 45.0])
    grows = r.diverged or e[t45] > e[t20]
    assert (predict(sc).verdict == "diverges") == grows


def test_bounds_shrink_with_team_size_and_speed_and_lambda_one_is_two_pi_over_n_squared():
    """The paper's conclusion: a larger team swings more, fixed by moving slower."""
    import math

    def team(n, speed):
        motion = {"kind": "constant_velocity", "velocity": [speed, 0.0]} if speed else {}
        return parse_scenario({
            "robots": {"count": n}, "motion": motion,
            "formation": {"shape": "line", "spacing": 1.5},
            "comms": {"latency_own": 0.1, "latency_neighbour": 0.1},
        })  # fmt: skip

    by_size = [critical_values(team(n, 0.5)).latency for n in (3, 5, 8)]
    assert by_size[0] > by_size[1] > by_size[2]
    by_speed = [critical_values(team(5, v)) for v in (0.0, 0.5, 1.0)]
    assert by_speed[0].latency > by_speed[1].latency > by_speed[2].latency
    assert by_speed[0].control_period > by_speed[1].control_period > by_speed[2].control_period
    lam = sorted(closed_form(team(40, 0.0).compile()).eigenvalues)[1]
    assert lam == pytest.approx((2 * math.pi / 40) ** 2, rel=0.01)


# --------------------------------------------------------------------------- a wrong inversion


def test_an_inversion_too_strong_by_c_on_both_axes_is_every_gain_times_c():
    """m̂ = 2m and Ĵ = 2J: the hand gets 2ν along and across its heading, the same linear
    team as the exact inversion with every gain doubled (same T*, τ* and spectrum)."""
    gains = {"kg": 1.0, "dg": 2.0, "kf": 0.5, "df": 2.0}
    wrong = _scenario(model={"assumed_m": 20.0, "assumed_J": 2.0})
    doubled = _scenario(law={"name": "coupled", **{k: 2 * v for k, v in gains.items()}})
    assert predict(wrong).spectral_radius == pytest.approx(predict(doubled).spectral_radius,
                                                           abs=1e-12)  # fmt: skip
    assert critical_values(wrong) == critical_values(doubled)
    assert (
        critical_values(wrong).control_period
        < critical_values(_cruising("coupled", 0.0)).control_period
    )


MISMATCHED = [
    pytest.param("coupled", 0.5, {"model": {"assumed_J": 2.0}}, id="J-cruising"),
    pytest.param("coupled", 0.0, {"model": {"assumed_m": 20.0}}, id="m-at-rest"),
    pytest.param("coupled", 1.0, {"model": {"assumed_L": 0.35}}, id="L-1m/s",
                 marks=pytest.mark.slow),
    pytest.param("passivity", 0.5, {"model": {"assumed_m": 15.0, "assumed_J": 0.6}},
                 id="passivity-m-J", marks=pytest.mark.slow),
    # one robot carries a payload the controller does not know of: no modes, the full team
    pytest.param("coupled", 0.5, {"model": {"assumed_m": 10.0},
                                  "robots": {"count": 5, "overrides": {3: {"m": 5.0}}}},
                 id="one-robot-lighter", marks=pytest.mark.slow),
]  # fmt: skip


@pytest.mark.parametrize(("law", "speed", "sections"), MISMATCHED)
def test_the_bounds_with_a_wrong_inversion_match_simulation(law, speed, sections):
    """The inversion assumes other m, J, L than the robots': predicted T* and τ* within 5 %
    of simulation (80 s runs: a mode near its bound grows slowly, so shorter runs err
    stable — 40 s runs put passivity's τ* 7.5 % off, 160 s 1.8 %)."""
    from formationlab.analysis.validate import compare

    sc = _cruising(law, speed, integration={"duration": 80.0}, **sections)
    assert explanation(sc, region=False)["operating_point"]["inversion"] is not None
    for check in compare(sc):
        assert abs(check.error) < 0.05, (check.what, check.predicted, check.simulated)


def test_explain_names_a_wrong_inversion_and_what_an_exact_one_would_do():
    """T = 0.2 s is stable with the exact inversion (T* = 0.42 s) but not when it assumes
    2.2 × J: the wrong inversion is what the verdict blames."""
    sc = _cruising("coupled", 0.5, model={"assumed_J": 2.2},
                   integration={"control_period": 0.2})  # fmt: skip
    facts = explanation(sc, region=False)
    assert facts["operating_point"]["inversion"] == {"along": [1.0], "across": [2.2]}
    assert facts["verdict"] == "diverges"
    assert facts["without"]["without the m, J, L mismatch"] == "converges"
    assert facts["responsible"] == "m, J, L mismatch"
    assert facts["critical_control_period_s"] == pytest.approx(0.189)
    assert facts["margins"]["closed_form_modes"] == []  # the closed form is of ḧ = ν


@pytest.mark.parametrize("law", ["coupled", "passivity"])
def test_the_bounds_of_the_papers_form_cruising_match_simulation(law):
    """Feed-forward off (the paper's own form: no ḧ^d, damping on the absolute hand
    velocity): a cruising team settles lagging its slots (1 m for coupled at 0.5 m/s), but
    about that lag the error's dynamics are the same, so are T* and τ* (judged by the shape
    error, which the common lag leaves at zero)."""
    from formationlab.analysis.validate import compare

    sc = _cruising(law, 1.0, integration={"duration": 60.0})
    paper = sc.with_overrides({"law.feedforward": False})
    assert critical_values(paper) == critical_values(sc)
    for check in compare(paper):
        assert abs(check.error) < 0.05, (check.what, check.predicted, check.simulated)
