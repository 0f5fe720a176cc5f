"""The held-out acceptance test of a fit's result against its start (:class:`~.recipes.AcceptanceTest`).

:func:`sequential_acceptance` is the procedure (replicates drawn one at a time, a futility stop,
then the one-sided paired t-test of :func:`translucency.analysis.figure3.acceptance_test`) on any
source of paired differences, so that its error rates can be checked on simulated differences;
:func:`acceptance` runs it on a fit, each replicate two common-seed renders of both candidates.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ...analysis.figure3 import AcceptanceDecision, acceptance_test
from ...stimuli.materials import PARAMETERS
from .recipes import AcceptanceTest
from .search import CommonSeedLoss
from .state import FitState

__all__ = [
    "sequential_acceptance",
    "false_acceptance_rate",
    "corrected_difference",
    "replicate_loss",
    "rendered_a_a_case",
    "acceptance",
]


def sequential_acceptance(
    test: AcceptanceTest, difference: Callable[[int], float]
) -> tuple[AcceptanceDecision, list[float]]:
    """Draw ``difference(r)`` (result minus start in replicate r) for r = 0, 1, ... up to
    ``test.replicates``, stopping for futility after ``test.futility_early`` and
    ``test.futility_after`` replicates when their mean is not below 0, and accepting after
    ``test.first_look`` and after ``test.early_look`` replicates where the one-sided t-test's
    p-value is below ``test.first_alpha`` and ``test.early_alpha``; otherwise
    :func:`~translucency.analysis.figure3.acceptance_test` at ``test.last_alpha`` on all of them.
    The decision's ``alpha`` is ``test.alpha``, the whole test's level (the looks' sum, or with a
    calibrated last look the rate :func:`false_acceptance_rate` holds it to). Returns the decision
    and the differences drawn."""
    differences: list[float] = []
    for r in range(test.replicates):
        differences.append(float(difference(r)))
        n = len(differences)
        if n == test.replicates:
            break
        if n in (test.futility_early, test.futility_after) and np.mean(differences) >= 0:
            # not even below on average: refusing early keeps alpha (a mean >= 0 is never accepted)
            if n == 1:  # one replicate has no spread, so no t statistic
                refused = AcceptanceDecision(
                    1, differences[0], math.nan, math.nan, test.alpha, accepted=False, stopped_early=True
                )
                return refused, differences
            decision = acceptance_test(differences, alpha=test.last_alpha, stopped_early=True)
            return replace(decision, alpha=test.alpha), differences
        for look, look_alpha in ((test.first_look, test.first_alpha), (test.early_look, test.early_alpha)):
            if look and n == look:
                early = acceptance_test(differences, alpha=look_alpha)
                if early.accepted:
                    return replace(early, alpha=test.alpha, accepted_early=True), differences
    decision = acceptance_test(differences, alpha=test.last_alpha)
    return replace(decision, alpha=test.alpha), differences


def false_acceptance_rate(
    test: AcceptanceTest, *, cases: int = 1_000_000, seed: int = 0, shift: float = 0.0, chunk: int = 500_000
) -> tuple[float, float]:
    """How often :func:`sequential_acceptance` accepts, and how many replicates it draws on average,
    over ``cases`` simulated sequences of independent standard normal replicate differences plus
    ``shift`` (0: A/A cases, a result that renders as the start; negative: one closer by that many
    of a replicate's standard deviations). The t statistics and the futility rule do not depend on
    the differences' scale, so at ``shift=0`` this is the test's false-acceptance rate under the
    t-test's own assumptions whatever the renders' noise: what calibrates
    :attr:`~.recipes.AcceptanceTest.last_look_alpha`.

    The same rule as :func:`sequential_acceptance` on whole arrays of sequences (that one draws a
    replicate at a time; a million of its calls would take minutes; tests check that the two decide
    alike case by case)."""
    from scipy import special

    rng = np.random.default_rng(seed)
    looks = {test.first_look: test.first_alpha, test.early_look: test.early_alpha}
    accepted = drawn = 0.0
    for start in range(0, cases, chunk):
        x = rng.standard_normal((min(chunk, cases - start), test.replicates)) + shift
        alive = np.ones(len(x), dtype=bool)
        accept = np.zeros(len(x), dtype=bool)
        for n in range(1, test.replicates + 1):
            drawn += float(alive.sum())
            mean = x[:, :n].mean(axis=1)
            level = test.last_alpha if n == test.replicates else looks.get(n, 0.0)
            if n < test.replicates and n in (test.futility_early, test.futility_after):
                alive &= mean < 0
            if n >= 2 and level:
                t = mean / (x[:, :n].std(axis=1, ddof=1) / math.sqrt(n))
                passed = alive & (special.stdtr(n - 1, t) < level) & (mean < 0)
                accept |= passed
                alive &= ~passed
        accepted += float(accept.sum())
    return accepted / cases, drawn / cases


def corrected_difference(test: AcceptanceTest, result: tuple[float, float], start: tuple[float, float]) -> float:
    """One replicate's value: the result's minus the start's D(n), plus their drift
    ``D(n) - D(n/2)`` where it is against the result and ``test.jensen_correction`` is on (each
    argument is :meth:`~.search.CommonSeedLoss.quartered`'s pair): Richardson's first-order
    extrapolation of the difference to infinitely many samples, with no credit for a drift in the
    result's favour."""
    diff_n, diff_half = result[0] - start[0], result[1] - start[1]
    if not test.jensen_correction:
        return diff_n
    return diff_n + max(diff_n - diff_half, 0.0)


def replicate_loss(fit: FitState, r: int) -> CommonSeedLoss:
    """The common-seed loss of the acceptance test's replicate ``r`` on ``fit``: the replicate's
    four seeds per lighting (:meth:`~.seeds.SeedPlan.acceptance`) at the test's samples."""
    seeds = [fit.seed_plan.acceptance(r, k) for k in range(len(fit.names))]
    return CommonSeedLoss(fit, seeds, spp=fit.recipe.accept.spp)


def rendered_a_a_case(fits: Sequence[FitState], latent: Mapping[str, float]) -> tuple[AcceptanceDecision, list[float]]:
    """The fits' acceptance test on a rendered A/A case: ``latent`` against itself, each side
    rendered under its own fit's seed plan (``fits``: two states of the same fit under other
    seeds), so that nothing cancels; each replicate through :func:`replicate_loss` (batched where
    the recipe is) and :func:`corrected_difference`. A test that keeps its level accepts such cases at most
    ``test.alpha`` of the time (tests/manifold/test_acceptance.py; ``benchmarks/rendered_a_a.py``
    counts thousands)."""
    test = fits[0].recipe.accept

    def difference(r: int) -> float:
        first, second = (replicate_loss(f, r).quartered(latent) for f in fits)
        return corrected_difference(test, first, second)

    return sequential_acceptance(test, difference)


def acceptance(
    fit: FitState, start: Mapping[str, float], result: dict[str, float]
) -> tuple[dict[str, float], dict[str, Any]]:
    """``recipe.accept`` on a fit: per replicate r, the result and the start rendered with the
    replicate's seeds (:meth:`~.seeds.SeedPlan.acceptance`: four renders per lighting, the same for
    both: common random numbers), their difference of debiased squared distances at n and n / 2 samples
    (:meth:`~.search.CommonSeedLoss.quartered`), corrected for the cube root's Jensen bias where it
    is against the result (:func:`corrected_difference`), then :func:`sequential_acceptance`.

    Returns the latent to return (the start unless the test accepts) and what the test saw: the
    decision's fields, ``differences`` (the corrected ones the test used), ``differences_n`` and
    ``differences_half_n`` (before the correction), ``returned`` (``optimizer`` or ``start``) and
    ``result`` (the latent tested). A result equal to the start is not tested (nothing rendered)."""
    test = fit.recipe.accept
    report: dict[str, Any] = {"differences": [], "returned": "start", "result": dict(result)}
    if all(result[name] == start[name] for name in PARAMETERS):
        untested = AcceptanceDecision(0, 0.0, math.nan, math.nan, test.alpha, accepted=False, stopped_early=True)
        report.update(untested.to_dict())
        return dict(start), report

    raw: list[tuple[float, float]] = []

    def difference(r: int) -> float:
        loss = replicate_loss(fit, r)
        result_d, start_d = loss.quartered(result), loss.quartered(start)
        fit.used.extend(loss.seeds())
        raw.append((result_d[0] - start_d[0], result_d[1] - start_d[1]))
        return corrected_difference(test, result_d, start_d)

    decision, differences = sequential_acceptance(test, difference)
    report.update(decision.to_dict(), differences=differences)
    report["differences_n"] = [d for d, _ in raw]
    report["differences_half_n"] = [d for _, d in raw]
    report["returned"] = "optimizer" if decision.accepted else "start"
    return (dict(result) if decision.accepted else dict(start)), report
