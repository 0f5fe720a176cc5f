"""The inverse renderer's held-out acceptance test (issue 29): never worse than the start at a stated rate.

The procedure (replicates one at a time, a futility stop, a one-sided paired t-test) is checked on
simulated differences, where its false-acceptance rate can be counted over thousands of A/A
cases; the renders are checked on a tiny sphere: an A/A case (the start against itself under other
seeds), a result that is clearly closer, one that is clearly worse, and a fit that found nothing.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from translucency.errors import ManifoldError
from translucency.manifold.inverse import (
    RECIPES,
    AcceptanceTest,
    InverseLevel,
    InverseRecipe,
    latent_from_material,
    material_from_latent,
)
from translucency.manifold.inverse.acceptance import sequential_acceptance
from translucency.stimuli.materials import Material

CASES = 4000
RATE_LIMIT = 0.0625  # 5 % plus 3.7 binomial standard errors of 4000 cases


def test_an_acceptance_test_checks_its_settings():
    with pytest.raises(ManifoldError, match="alpha=0.7"):
        AcceptanceTest(alpha=0.7)
    with pytest.raises(ManifoldError, match="replicates=1"):
        AcceptanceTest(replicates=1)
    with pytest.raises(ManifoldError, match="futility_after=5"):
        AcceptanceTest(replicates=4, futility_after=5)
    with pytest.raises(ManifoldError, match="level resolution=2"):
        InverseLevel(1, 4, 0.1, resolution=2)
    with pytest.raises(ManifoldError, match="search_resolution=3"):
        InverseRecipe("x", (InverseLevel(1, 4, 0.1),), search_resolution=3)
    with pytest.raises(ManifoldError, match="polish_check_resolution=2"):
        InverseRecipe("x", (InverseLevel(1, 4, 0.1),), polish_check_resolution=2)
    with pytest.raises(ManifoldError, match="early_look=4"):
        AcceptanceTest(replicates=4, early_look=4, early_alpha=0.01)
    with pytest.raises(ManifoldError, match="early_alpha=0.05"):
        AcceptanceTest(alpha=0.05, replicates=4, early_look=3, early_alpha=0.05)
    with pytest.raises(ManifoldError, match="needs an early_look"):
        AcceptanceTest(early_alpha=0.01)
    with pytest.raises(ManifoldError, match="futility_early=2"):
        AcceptanceTest(replicates=4, futility_after=2, futility_early=2)
    with pytest.raises(ManifoldError, match="first_look=2 needs an early_look"):
        AcceptanceTest(replicates=4, first_look=2, first_alpha=0.01)
    with pytest.raises(ManifoldError, match="first_look=3"):
        AcceptanceTest(replicates=4, early_look=3, early_alpha=0.01, first_look=3, first_alpha=0.01)
    with pytest.raises(ManifoldError, match="first_alpha=0.04"):
        AcceptanceTest(alpha=0.05, replicates=4, early_look=3, early_alpha=0.01, first_look=2, first_alpha=0.04)
    with pytest.raises(ManifoldError, match="needs a first_look"):
        AcceptanceTest(replicates=4, early_look=3, early_alpha=0.01, first_alpha=0.01)
    with pytest.raises(ManifoldError, match="last_look_alpha=0.06"):
        AcceptanceTest(alpha=0.05, last_look_alpha=0.06)
    with pytest.raises(ManifoldError, match="polish_check_spp=1"):
        InverseRecipe("x", (InverseLevel(1, 4, 0.1),), polish_check_spp=1)
    assert RECIPES["verified"].accept is not None and RECIPES["polished"].accept is None


@pytest.mark.parametrize("futility_after", [0, 2])
def test_a_a_candidates_are_accepted_at_most_alpha_of_the_time(futility_after):
    test = AcceptanceTest(alpha=0.05, replicates=4, futility_after=futility_after)
    rng = np.random.default_rng(futility_after)
    draws = rng.normal(0.0, 3.0, (CASES, test.replicates))
    decisions = [sequential_acceptance(test, lambda r, d=d: d[r])[0] for d in draws]
    rate = np.mean([d.accepted for d in decisions])
    assert rate <= RATE_LIMIT
    assert rate > 0.03  # at the level it states, not a test that accepts nothing
    if futility_after:  # the early stop refuses about half of the A/A cases after two replicates
        early = np.mean([d.stopped_early for d in decisions])
        assert 0.4 < early < 0.6 and all(d.replicates == 2 for d in decisions if d.stopped_early)


def test_an_early_look_keeps_the_stated_rate_and_saves_the_clear_cases():
    """Two looks, at 3 replicates (alpha 0.01) and at 4 (the rest, 0.04): on A/A cases the two
    together accept at most the stated 0.05; a clearly closer result stops at the early look;
    one that needs all four is tested at the last look's level only."""
    test = AcceptanceTest(alpha=0.05, replicates=4, futility_after=2, early_look=3, early_alpha=0.01)
    assert test.last_alpha == pytest.approx(0.04)
    rng = np.random.default_rng(7)
    draws = rng.normal(0.0, 3.0, (CASES, test.replicates))
    decisions = [sequential_acceptance(test, lambda r, d=d: d[r])[0] for d in draws]
    rate = np.mean([d.accepted for d in decisions])
    assert 0.02 < rate <= RATE_LIMIT
    early = [d for d in decisions if d.accepted_early]
    assert early and all(d.replicates == 3 and d.alpha == 0.05 for d in early)
    assert len(early) / CASES <= 0.01 + 3.7 * np.sqrt(0.01 * 0.99 / CASES)
    calls = []
    decision, _ = sequential_acceptance(test, lambda r: calls.append(r) or (-10.0, -10.5, -9.5, -10.0)[r])
    assert decision.accepted and decision.accepted_early and calls == [0, 1, 2]
    # accepted at 0.05 without the look, refused at the last look's 0.04: the look was paid for
    borderline = np.array([-1.0, 0.02, -1.2, -0.5])
    plain = sequential_acceptance(replace(test, early_look=0, early_alpha=0.0), lambda r: borderline[r])[0]
    looked = sequential_acceptance(test, lambda r: borderline[r])[0]
    assert 0.04 < plain.p_value < 0.05 and plain.accepted
    assert not looked.accepted and not looked.accepted_early and looked.p_value == pytest.approx(plain.p_value)


def test_a_futility_look_after_one_replicate_keeps_the_rate_and_stops_half_the_a_a_cases():
    """The shipped test's futility look after one replicate (``futility_early=1``): on A/A cases the rate stays at most
    alpha (a futility stop only refuses), about half stop after one replicate (their first
    difference is not below 0) with no t statistic, and a clearly closer result is still accepted
    at the early look; the power it costs is the chance that a closer result's first replicate
    is not below 0."""
    test = RECIPES["verified"].accept
    assert test.futility_early == 1
    rng = np.random.default_rng(11)
    draws = rng.normal(0.0, 3.0, (CASES, test.replicates))
    decisions = [sequential_acceptance(test, lambda r, d=d: d[r])[0] for d in draws]
    assert 0.02 < np.mean([d.accepted for d in decisions]) <= RATE_LIMIT
    after_one = [d for d in decisions if d.replicates == 1]
    assert 0.45 < len(after_one) / CASES < 0.55
    assert all(d.stopped_early and not d.accepted and np.isnan(d.statistic) for d in after_one)
    assert all((d.replicates == 1) == (row[0] >= 0) for d, row in zip(decisions, draws))
    calls = []
    decision, _ = sequential_acceptance(test, lambda r: calls.append(r) or (-10.0, -10.5, -9.5, -10.0)[r])
    assert decision.accepted and decision.accepted_early and calls == [0, 1]  # at the first look
    # one standard deviation closer: the first look refuses about Phi(-1) = 0.16 of them
    closer = rng.normal(-3.0, 3.0, (CASES, test.replicates))
    stopped = np.mean([sequential_acceptance(test, lambda r, d=d: d[r])[0].replicates == 1 for d in closer])
    assert 0.13 < stopped < 0.19


def test_a_first_look_after_two_replicates_keeps_the_rate_and_stops_only_the_far_closer_cases():
    """The shipped test's three looks (after two replicates at 0.01, after three at 0.01, the last
    at a calibrated 0.0375): on A/A cases the three together accept at most the stated 0.05 and the
    first alone at most its 0.01; a result closer by far more than the replicates' spread is
    accepted after two; one closer by about the spread goes on to a later look; and the last look's
    lower level refuses a borderline case that the test without the first look accepted (its price)."""
    from translucency.manifold.inverse.baselines import BASELINE_RECIPES

    test = RECIPES["verified"].accept
    assert (test.first_look, test.first_alpha, test.early_look, test.last_alpha) == (2, 0.01, 3, 0.0375)
    rng = np.random.default_rng(13)
    draws = rng.normal(0.0, 3.0, (CASES, test.replicates))
    decisions = [sequential_acceptance(test, lambda r, d=d: d[r])[0] for d in draws]
    assert 0.02 < np.mean([d.accepted for d in decisions]) <= RATE_LIMIT
    first = [d for d in decisions if d.accepted_early and d.replicates == 2]
    assert first and len(first) / CASES <= 0.01 + 3.7 * np.sqrt(0.01 * 0.99 / CASES)
    assert all(d.alpha == 0.05 for d in first)
    calls = []
    decision, _ = sequential_acceptance(test, lambda r: calls.append(r) or (-800.0, -810.0, -790.0, -800.0)[r])
    assert decision.accepted and decision.accepted_early and calls == [0, 1]
    calls = []  # p 0.10 after two, 0.020 after three, 0.003 after four: accepted at the last look
    decision, _ = sequential_acceptance(test, lambda r: calls.append(r) or (-3.0, -6.0, -4.0, -5.0)[r])
    assert decision.accepted and not decision.accepted_early and calls == [0, 1, 2, 3]
    borderline = np.array([-1.0, 0.02, -1.2, -0.64])  # p 0.039 after four
    before = BASELINE_RECIPES["verified-2026-12-25"].accept
    assert sequential_acceptance(before, lambda r: borderline[r])[0].accepted
    assert not sequential_acceptance(test, lambda r: borderline[r])[0].accepted


@pytest.mark.parametrize("shift", [0.0, -2.0])
def test_the_simulated_rate_decides_as_the_sequential_test_case_by_case(shift):
    """false_acceptance_rate runs the rule on whole arrays: on the same draws it accepts exactly
    the cases sequential_acceptance accepts and draws exactly as many replicates (A/A cases, and
    closer ones that reach every look)."""
    from translucency.manifold.inverse.acceptance import false_acceptance_rate

    test = RECIPES["verified"].accept
    draws = np.random.default_rng(3).standard_normal((3000, test.replicates)) + shift
    decisions = [sequential_acceptance(test, lambda r, d=d: d[r]) for d in draws]
    rate, drawn = false_acceptance_rate(test, cases=3000, seed=3, shift=shift)
    assert rate == np.mean([d.accepted for d, _ in decisions])
    assert drawn == pytest.approx(np.mean([len(used) for _, used in decisions]), abs=1e-12)
    if shift:
        assert {d.replicates for d, _ in decisions if d.accepted} == {2, 3, 4}


def test_the_shipped_last_look_is_calibrated_to_the_stated_rate():
    """Over 2 million simulated A/A cases the shipped test accepts at most 0.05 of them (within
    3.7 standard errors) and not much less; Bonferroni's last look (0.03) would leave part of
    alpha unspent, and a last look at 0.045 would exceed it."""
    from translucency.manifold.inverse.acceptance import false_acceptance_rate

    test = RECIPES["verified"].accept
    limit = 0.05 + 3.7 * np.sqrt(0.05 * 0.95 / 2_000_000)
    rate, _ = false_acceptance_rate(test, cases=2_000_000, seed=1)
    assert 0.048 < rate <= limit
    assert false_acceptance_rate(replace(test, last_look_alpha=0.0), cases=2_000_000, seed=1)[0] < 0.044
    assert false_acceptance_rate(replace(test, last_look_alpha=0.045), cases=2_000_000, seed=1)[0] > limit


def test_a_clearly_closer_candidate_is_accepted_and_a_worse_one_stops_early():
    test = AcceptanceTest(alpha=0.05, replicates=4, futility_after=2)
    rng = np.random.default_rng(1)
    closer = rng.normal(-3.0, 1.0, 4)
    decision, drawn = sequential_acceptance(test, lambda r: closer[r])
    assert decision.accepted and decision.replicates == 4 and drawn == pytest.approx(closer)
    calls = []
    decision, drawn = sequential_acceptance(test, lambda r: calls.append(r) or 2.0 + r)
    assert not decision.accepted and decision.stopped_early and calls == [0, 1]


def test_the_acceptance_seeds_are_listed_last_and_never_an_evaluation_seed():
    from translucency.manifold.inverse import evaluation_seeds, fit_seeds, selection_seeds

    recipe = RECIPES["verified"]
    rows = fit_seeds(7, recipe, 3)
    plain = fit_seeds(7, replace(recipe, accept=None), 3)
    assert rows[: len(plain)] == plain  # drawn last: every other seed as without the test
    extra = rows[len(plain) :]
    assert len(extra) == 2 * 3 * recipe.accept.replicates  # four renders per lighting: two rows
    assert {step for _, step, *_ in extra} == set(range(3, 3 + recipe.accept.replicates))
    used = {s for *_, p, a in rows for s in (p, a)}
    assert len(used) == 2 * len(rows) and not used & (evaluation_seeds(7, 3) | selection_seeds(7, 3))


def _tiny_target():
    from translucency.stimuli.geometry import load_geometry
    from translucency.stimuli.lighting import get_lighting
    from translucency.stimuli.render import render_image
    from translucency.stimuli.scene import build_scene

    geom = load_geometry("sphere")
    true = Material(0.2, 5.0, 0.9, 0.0)
    image = render_image(build_scene(true, geom, get_lighting("side"), width=16, height=16, spp=256), spp=256, seed=5)
    return geom, true, {"side": image}


@pytest.mark.slow
@pytest.mark.parametrize("looks", ["one test after four", "the shipped looks", "the shipped looks, batched"])
def test_rendered_a_a_cases_are_rarely_accepted(looks):
    """The start against itself, each rendered with its own independent seeds (so that nothing
    cancels), through the recipe's own correction and test: over 60 such cases it accepts at most
    7 (the chance of 8 or more at a true rate of 5 % is 0.6 %). Both as one t-test after four
    replicates and with the shipped test's looks and futility stops (its look after two replicates
    has one degree of freedom, where the t-test leans hardest on normal differences), and so with
    the shipped recipe's batched renders (each replicate's four quarters one call's copies)."""
    from translucency.manifold.inverse import InverseRenderer
    from translucency.manifold.inverse.acceptance import rendered_a_a_case

    geom, true, target = _tiny_target()
    start = Material(0.3, 2.0, 0.7, 0.2)
    latent = latent_from_material(start)
    test = AcceptanceTest(replicates=4, spp=16, futility_after=0)
    if looks.startswith("the shipped looks"):
        test = replace(RECIPES["verified"].accept, spp=16)
    recipe = InverseRecipe(
        "aa", (InverseLevel(0, 4, 0.1),), resolution=16, accept=test, batched=looks.endswith("batched")
    )
    renderer = InverseRenderer(geom, recipe=recipe)
    accepted = 0
    for case in range(60):
        fits = [renderer.fit_state(target, start, 2 * case + i, ("albedo",)) for i in (0, 1)]
        accepted += rendered_a_a_case(fits, latent)[0].accepted
    assert accepted <= 7


@pytest.mark.slow
def test_the_recipe_returns_the_start_where_the_test_refuses_and_the_result_where_it_accepts():
    from translucency.manifold.inverse import InverseRenderer, fit_seeds

    geom, true, target = _tiny_target()
    test = AcceptanceTest(replicates=4, spp=32)
    # wild Adam steps from the exact material end far off: refused, the start comes back
    wild = InverseRecipe("wild", (InverseLevel(2, 8, 3.0, spp_grad=4),), resolution=16, accept=test)
    fitted = InverseRenderer(geom, recipe=wild).fit(target, true, seed=2)
    report = fitted.acceptance_
    assert not report["accepted"] and report["returned"] == "start"
    assert fitted.material_.as_array() == pytest.approx(true.as_array(), rel=1e-5)
    assert report["result"].as_array() != pytest.approx(true.as_array(), rel=1e-3)
    assert set(fitted.seeds_) <= {s for *_, p, a in fit_seeds(2, wild, 1) for s in (p, a)}

    # from a start whose albedo is far off, a polish towards the truth is clearly closer: accepted
    off = material_from_latent({**latent_from_material(true), "albedo": latent_from_material(true)["albedo"] - 1.5})
    polish = InverseRecipe(
        "polish",
        (InverseLevel(1, 4, 1e-4, spp_grad=1, resolution=8),),
        resolution=16,
        search=(0.0,),
        search_spp=64,
        search_resolution=8,
        polish=(0.5, 0.25),
        polish_evaluations=8,
        accept=test,
    )
    kept = InverseRenderer(geom, recipe=polish).fit(target, off, seed=2, free=("albedo",))
    report = kept.acceptance_
    assert report["accepted"] and report["returned"] == "optimizer" and report["p_value"] < 0.05
    assert kept.material_ == report["result"] and abs(kept.material_.albedo - true.albedo) < abs(
        off.albedo - true.albedo
    )
    assert len(report["differences"]) == 4 and max(report["differences"]) < 0
    assert len(report["differences_n"]) == len(report["differences_half_n"]) == 4

    # a fit that returns its start is not tested: nothing rendered for it
    still = InverseRecipe("still", (InverseLevel(0, 4, 0.1),), resolution=16, accept=test)
    same = InverseRenderer(geom, recipe=still).fit(target, off, seed=2)
    assert same.acceptance_["replicates"] == 0 and not same.acceptance_["accepted"] and same.seeds_ == []
    assert same.material_ == off


def test_the_correction_removes_a_drift_against_the_result_and_gives_none_for_it():
    from translucency.manifold.inverse.acceptance import corrected_difference

    test = AcceptanceTest(spp=32)
    # the result's difference grows with the samples (-25.6 at halves of 8, -6.8 at 16): Richardson's
    # 2 D(n) - D(n/2) carries it past 0
    assert corrected_difference(test, (100.0 - 6.8, 100.0 - 25.6), (100.0, 100.0)) == pytest.approx(-6.8 + 18.8)
    # a drift in the result's favour earns nothing
    assert corrected_difference(test, (90.0, 95.0), (100.0, 100.0)) == pytest.approx(-10.0)
    plain = AcceptanceTest(spp=32, jensen_correction=False)
    assert corrected_difference(plain, (93.2, 74.4), (100.0, 100.0)) == pytest.approx(-6.8)
