"""Everything ``formationlab explain`` says about a setting, as one JSON-ready object.

Examples
--------
>>> from formationlab.scenario import parse_scenario
>>> e = explanation(parse_scenario({}))
>>> e["verdict"], e["critical_control_period_s"], e["responsible"]
('converges', 0.525, None)
>>> sorted(e["margins"])
['closed_form_modes', 'control_period', 'latency', 'modes']
>>> [m["critical_latency_s"] for m in e["margins"]["modes"]]  # the fastest mode binds
[0.351, 0.483, 0.642]
"""

from __future__ import annotations

import math
from typing import Any

from formationlab.analysis.bounds import critical_values, mode_margins, within
from formationlab.analysis.predict import Prediction, inversion_scales, predict
from formationlab.analysis.stability import closed_form
from formationlab.scenario import Scenario

__all__ = ["explanation", "moving_backward", "operating_point"]


def operating_point(scenario: Scenario) -> dict[str, Any]:
    """What the linear model is linearized about: the team at rest, or cruising straight at
    the reference's speed (then the axis across the motion carries the heading's dynamics and
    the engine's inversion at the delayed measurement; see ``predict._lateral_plant``), and
    what a wrong inversion (``model.assumed_*``) does to each axis.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> operating_point(parse_scenario({}))["kind"]
    'rest'
    >>> cruise = {"motion": {"kind": "constant_velocity", "velocity": [0.5, 0.0]}}
    >>> point = operating_point(parse_scenario(cruise))
    >>> point["kind"], point["speed_m_s"], point["backward"]
    ('straight', 0.5, False)
    """
    from formationlab.analysis.predict import _setting

    s = _setting(scenario)
    point = _moving_point(scenario, s)
    if s.inversion is not None:  # how much of ν the hand gets along / across its heading
        along, across = (sorted({round(x[k], 6) for x in s.inversion}) for k in (0, 1))
        point["inversion"] = {"along": along, "across": across}
        point["description"] += (
            f"; the inversion's m, J, L are wrong: the hand gets ×{_span(along)} of ν along "
            f"its heading and ×{_span(across)} across it"
        )
    return point


def _span(values: list[float]) -> str:
    return f"{values[0]:g}" if len(values) == 1 else f"{values[0]:g}–{values[-1]:g}"


def _moving_point(scenario: Scenario, s: Any) -> dict[str, Any]:
    from formationlab.analysis.predict import _decoupled

    if s.speed == 0.0:
        return {"kind": "rest", "speed_m_s": 0.0, "hand_m": s.hand,
                "description": "the formation at rest, hand points on their slots"}  # fmt: skip
    if s.hand <= 0.0 or not _decoupled(s):
        why = "a point robot" if s.hand <= 0.0 else "gains that are not multiples of I"
        text = f"the formation at rest ({why}: the motion is not modelled)"
        return {"kind": "rest", "speed_m_s": s.speed, "hand_m": s.hand, "description": text}
    from formationlab.analysis.predict import arcs as path_arcs

    arcs = [
        {"radius_m": radius, "turn": "left" if side > 0 else "right",
         "robot_speeds_m_s": [round(v, 4) for v in speeds]}
        for radius, side, speeds in path_arcs(scenario)
    ]  # fmt: skip
    backward = moving_backward(scenario)
    turned = (
        " — it moves backward: the robots turn round first (steered at a hand point ahead of "
        "the axle, their heading is unstable backward) and are modelled turned round"
        if backward
        else ""
    )
    where = []
    if s.straight:
        where.append(f"cruising straight at {s.speed:g} m/s")
    for arc in arcs:
        speeds = arc["robot_speeds_m_s"]
        where.append(f"on the {arc['radius_m']:g} m {arc['turn']} arc (each robot at its own "
                     f"speed, {min(speeds):.3g}–{max(speeds):.3g} m/s)")  # fmt: skip
    kind = "+".join(k for k, on in (("straight", s.straight), ("arc", bool(arcs))) if on)
    out = {
        "kind": kind,
        "speed_m_s": s.speed,
        "hand_m": s.hand,
        "backward": backward,
        "description": f"the formation {' and '.join(where)} (hand point L = {s.hand:g} m; "
        f"the worst decides; the path's speed changes are not modelled){turned}",
    }
    if arcs:
        out["arcs"] = arcs
    return out


def moving_backward(scenario: Scenario) -> bool:
    """Whether the reference moves against the formation's heading (a path of ``backward``
    primitives, or a constant velocity pointing behind ``motion.start``'s heading).

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> moving_backward(parse_scenario({"motion": {"kind": "constant_velocity",
    ...                                            "velocity": [-0.5, 0.0]}}))
    True
    >>> moving_backward(parse_scenario({}))
    False
    """
    mo = scenario.motion
    if mo.kind == "path":
        return {p["kind"] for p in mo.path} == {"backward"}  # validated primitives, as dicts
    if mo.kind == "constant_velocity":
        heading = mo.start[2]
        return mo.velocity[0] * math.cos(heading) + mo.velocity[1] * math.sin(heading) < 0
    return False


def _saturation(scenario: Scenario) -> dict[str, Any] | None:
    """Peak F and τ of the linear response to the scenario's initial error, and whether a
    limit binds (None where the model does not say)."""
    from formationlab.analysis.saturation import saturation

    found = saturation(scenario)
    return None if found is None else found.as_dict()


def _mean_square(scenario: Scenario) -> dict[str, Any] | None:
    """Mean-square stability under the scenario's packet loss (None without loss)."""
    if not scenario.comms.loss:
        return None
    from formationlab.analysis.loss import mean_square

    return mean_square(scenario).as_dict()


def _number(value: float | None, digits: int = 6) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return round(float(value), digits)


def explanation(
    scenario: Scenario,
    prediction: Prediction | None = None,
    suspects: list | None = None,
    region: bool | None = None,
) -> dict[str, Any]:
    """The verdict, rates, critical values, margins, the factor responsible and what the model
    linearized about (keys: see ``docs/analysis.md``). ``prediction`` and its ``suspects``,
    when the caller has them already, are not computed again. ``region``: estimate how large
    an initial error still converges (by simulation, :mod:`~formationlab.analysis.region`);
    by default only for a setting within 10 % of a bound.

    Examples
    --------
    >>> from formationlab.scenario import parse_scenario
    >>> sc = parse_scenario({"robots": {"count": 3},
    ...                      "integration": {"dt": 0.05, "control_period": 0.05}})
    >>> e = explanation(sc)
    >>> e["verdict"], e["critical_control_period_s"], e["critical_latency_s"]
    ('converges', 0.55, 0.35)
    """
    p = predict(scenario) if prediction is None else prediction
    suspects = p.suspects() if suspects is None else suspects
    bounds = critical_values(scenario)
    g = scenario.compile().timing
    latency = max(g.latency_own, g.latency_neighbour)
    margins: dict[str, Any] = {
        # how many times the period or the latency may grow before the bound (None: no bound)
        "control_period": _number(
            bounds.control_period / g.control_period if bounds.control_period else None, 4
        ),
        "latency": _number(bounds.latency / latency if bounds.latency and latency else None, 4),
        # per adjacency mode, on the lifted model about the operating point
        "modes": mode_margins(scenario),
        "closed_form_modes": [],
    }
    # the closed form is of the exact inversion (ḧ = ν)
    modes = closed_form(scenario.compile()) if inversion_scales(scenario) is None else None
    if modes is not None:  # per Laplacian mode, the continuous-time closed form at rest
        for k, lam in enumerate(modes.eigenvalues):
            margins["closed_form_modes"].append(
                {
                    "mode": k,
                    "laplacian_eigenvalue": _number(lam),
                    "kp": _number(modes.kp[k]),
                    "kd": _number(modes.kd[k]),
                    "decay_rate_per_s": _number(modes.decay_rate[k]),
                    "damping_ratio": _number(modes.damping_ratio[k]),
                    "sampling_bound_s": _number(modes.sampling[k]),
                    "delay_margin_s": _number(modes.delay[k]),
                }
            )
    warnings = []
    if within(g.control_period, bounds.control_period):
        warnings.append(
            f"the control period {g.control_period:g} s is within 10 % of T* = "
            f"{bounds.control_period:.4g} s"
        )
    if latency and within(latency, bounds.latency):
        warnings.append(f"the latency {latency:g} s is within 10 % of τ* = {bounds.latency:.4g} s")
    limits = _saturation(scenario)
    if limits is not None and limits["binds"]:
        warnings.append(
            "the actuators saturate: the linear model asks for "
            f"|F| up to {limits['force_peak_N']:.3g} N and |τ| up to "
            f"{limits['torque_peak_Nm']:.3g} N·m; the verdict is exact for initial errors up "
            f"to {100 * limits['linear_up_to']:.3g} % of this one"
        )
    verdict, responsible = p.verdict, p.responsible(suspects)
    mean_sq = _mean_square(scenario)
    if mean_sq is not None and mean_sq["stable"] is False and verdict != "diverges":
        # converging on average is not enough: the spread of the runs grows
        verdict, responsible = "diverges", "packet loss"
        warnings.append(
            f"with {scenario.comms.loss:g} packet loss the error grows in mean square (from a "
            f"loss of {mean_sq['critical_loss']:g}), though the loss-free model converges"
        )
    attraction = None
    if region or (region is None and warnings and verdict != "diverges"):
        from formationlab.analysis.region import region_of_attraction

        attraction = region_of_attraction(scenario).as_dict()
    return {
        "scenario": scenario.name,
        "verdict": verdict,
        "spectral_radius": _number(p.spectral_radius, 9),
        "tick_period_s": _number(p.period),
        "decay_rate_per_s": _number(-p.rate),
        "oscillation_hz": _number(p.oscillation_hz),
        "damping_ratio": _number(p.damping_ratio),
        "critical_control_period_s": _number(bounds.control_period),
        "critical_latency_s": _number(bounds.latency),
        "critical_latency_own_s": _number(bounds.latency_own),
        "critical_latency_neighbour_s": _number(bounds.latency_neighbour),
        "margins": margins,
        "responsible": responsible,
        "without": {what: other.verdict for what, other in suspects},
        "warnings": warnings,
        "region_of_attraction": attraction,
        "operating_point": operating_point(scenario),
        "mean_square": mean_sq,
        "saturation": limits,
        "not_modelled": [
            "actuator limits beyond where they start to bind (see saturation)",
            "sensor noise",
            "speed changes along a path",
        ],
    }
