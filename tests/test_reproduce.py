"""`formationlab reproduce`: one verdict rule, both forms of the laws, intervals over seeds."""

from __future__ import annotations

import csv
import math

import pytest

from formationlab.errors import ConfigError
from formationlab.reproduce import (
    CLAIMS,
    CONDITIONS,
    MIN_EFFECT,
    Claim,
    Effect,
    reproduce,
    summarise,
    verdict,
)


def _effect(result: str) -> Effect:
    return Effect((), 0.0, 0.0, 0.0, result)


def test_an_effect_shows_only_above_the_minimum_with_an_interval_that_excludes_zero():
    big = MIN_EFFECT * 3
    assert summarise([big, big * 1.1, big * 0.9]).result == "shows"
    # above the minimum on average but the interval reaches below zero: not enough seeds agree
    assert summarise([big * 4, -big, big]).result == "inconclusive"
    # a real but small effect (the interval excludes zero, the mean is below the minimum)
    small = MIN_EFFECT / 4
    assert summarise([small, small * 1.01, small * 0.99]).result == "absent"
    # the opposite of the claim, clearly
    assert summarise([-big, -big * 1.1, -big * 0.9]).result == "absent"
    # an interval that straddles the minimum
    assert summarise([0.0, MIN_EFFECT * 2, MIN_EFFECT]).result == "inconclusive"
    e = summarise([1.0, 2.0, 3.0])
    half = 4.302652729911275 / math.sqrt(3)  # t(0.975, 2) · s / √n with s = 1
    assert (e.mean, e.low, e.high) == pytest.approx((2.0, 2.0 - half, 2.0 + half))
    assert summarise([1.0, math.nan]).result == "inconclusive"


def test_one_rule_turns_effects_per_condition_into_a_verdict():
    plain = Claim("X", "s", "w", "t", "m", effect=lambda cell: 0.0)
    causal = Claim("Y", "s", "w", "t", "m", effect=lambda cell: 0.0, causal=True)
    assert verdict(plain, {"ideal": _effect("shows"), "latency": _effect("absent")}) == (
        "agrees",
        "ideal",
    )
    # the C8 case of the old report: only with latency is "partly", never "agrees"
    assert verdict(plain, {"ideal": _effect("absent"), "latency": _effect("shows")}) == (
        "partly",
        "latency",
    )
    assert verdict(plain, {"ideal": _effect("absent"), "latency": _effect("absent")})[0] == (
        "disagrees"
    )
    assert verdict(plain, {"ideal": _effect("absent"), "latency": _effect("inconclusive")})[0] == (
        "inconclusive"
    )
    both = {"slow_sampling": _effect("shows"), "latency": _effect("shows")}
    assert verdict(causal, both)[0] == "agrees"
    assert verdict(causal, {**both, "latency": _effect("absent")})[0] == "partly"


def test_every_claim_is_quoted_and_named_once():
    ids = [c.id for c in CLAIMS]
    assert len(ids) == len(set(ids))
    for claim in CLAIMS:
        assert claim.sentence.strip() and claim.where.startswith("§")
        assert (claim.effect is None) == bool(claim.untestable)
        assert set(claim.conditions) <= set(CONDITIONS)
    # the Results and the Conclusion: twenty-one testable claims
    assert sum(c.effect is not None for c in CLAIMS) == 21
    assert any(c.where.startswith("§VI") for c in CLAIMS)


@pytest.mark.slow
def test_reproduce_reports_every_claim_in_both_forms_with_intervals(tmp_path):
    """A reduced run (two conditions, two seeds, short runs): the files' structure."""
    conditions = {k: CONDITIONS[k] for k in ("ideal", "latency+high_kf")}
    rep = reproduce(conditions=conditions, seeds=2, duration_scale=0.4)
    rep.save(tmp_path)
    rows = list(csv.DictReader((tmp_path / "claims.csv").open(encoding="utf-8")))
    for claim in CLAIMS:
        mine = [r for r in rows if r["id"] == claim.id]
        assert {r["form"] for r in mine} == {"paper", "ours"}
        assert all(r["claim"] == claim.sentence for r in mine)
        verdicts = {r["verdict"] for r in mine}
        if claim.effect is None:
            assert verdicts == {"not testable"}
            continue
        assert verdicts <= {"agrees", "partly", "disagrees", "inconclusive"}
        tried = [c for c in claim.conditions if c in conditions]
        if not tried:  # none of its conditions in this reduced run: one row, no numbers
            assert [(r["condition"], r["verdict"]) for r in mine] == [("", "inconclusive")] * 2
            continue
        for r in mine:
            assert r["condition"] in tried and r["seeds"] == "2"
            assert r["shows"] in ("shows", "absent", "inconclusive")
            if r["effect"]:
                assert float(r["ci_low"]) <= float(r["effect"]) <= float(r["ci_high"])
    # the paper's form and ours are different runs (feed-forward off / on)
    results = list(csv.DictReader((tmp_path / "results.csv").open(encoding="utf-8")))
    assert {r["form"] for r in results} == {"paper", "ours"}
    assert {r["seed"] for r in results} == {"1", "2"}
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert "The verdict rule" in html and f"{MIN_EFFECT:.3f}" in html
    for claim in CLAIMS:
        assert f"<td>{claim.id}</td>" in html
    table = (tmp_path / "claims.md").read_text(encoding="utf-8").splitlines()
    assert len(table) == 2 + len(CLAIMS)


def test_bad_settings_are_refused_before_anything_runs():
    with pytest.raises(ConfigError, match="seeds: got 1"):
        reproduce(seeds=1)
    with pytest.raises(ConfigError, match="conditions"):
        reproduce(conditions={"ideal": {}, "latncy": {}})
    with pytest.raises(ConfigError, match="forms"):
        reproduce(forms=("paper", "theirs"))
