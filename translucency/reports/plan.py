"""The pipeline's steps as declarations: what each one needs, uses and produces, and the order
that follows from them.

A step's ``run(ctx)`` returns the record it ``produces`` (a field of
:class:`~translucency.reports.artifacts.PipelineArtifacts`; None where it had nothing to do) and
reads from ``ctx.artifacts`` only what it ``needs`` (the run is refused before it starts when no
selected step makes it) or ``uses`` (read when an earlier step made it). This module imports
nothing heavy, so that the command-line parser can name the steps.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

from ..errors import TranslucencyError

__all__ = ["Step", "STEPS", "STEP_NAMES", "METRIC_STEPS", "order_steps", "select_steps"]

_MODULES = "translucency.reports.steps."


@dataclass(frozen=True)
class Step:
    """One step of the pipeline.

    ``needs``, ``uses`` and ``produces`` name fields of
    :class:`~translucency.reports.artifacts.PipelineArtifacts`. ``run`` is the function that does
    the step (a test passes its own); by default the ``run`` of the module
    ``translucency.reports.steps.<name>``, imported when the step starts.
    """

    name: str
    #: What it does, for the progress lines on stderr.
    label: str
    needs: tuple[str, ...] = ()
    uses: tuple[str, ...] = ()
    produces: str | None = None
    run: Callable[[Any], Any] | None = field(default=None, compare=False, repr=False)

    def runner(self) -> Callable[[Any], Any]:
        """The function that runs the step: ``run``, or its module's."""
        if self.run is not None:
            return self.run
        return importlib.import_module(_MODULES + self.name).run


#: Every step, in the order a report shows them when nothing else decides.
STEPS: tuple[Step, ...] = (
    Step("stimuli", "rendering the stimulus set", produces="stimuli"),
    Step("metrics", "distance matrices of every metric", needs=("stimuli",), produces="metrics"),
    Step("studies", "2AFC study with simulated observers", needs=("stimuli",), uses=("metrics",), produces="study"),
    Step("matching", "metrics ranked on real matching judgements (with --data)", produces="matching"),
    Step(
        "manifold",
        "manifold, grid, stability and Table 2",
        needs=("stimuli",),
        uses=("metrics",),
        produces="manifold",
    ),
    Step(
        "reproduction",
        "Figure 3 judged without render noise, Figure 4's trends, the run's summary",
        needs=("stimuli", "manifold"),
        produces="reproduction",
    ),
    Step(
        "human",
        "the human perceptual space from the study's triplets (with --data: Lagunas')",
        uses=("study", "metrics", "manifold"),
    ),
    Step("analysis", "editing-study statistics and Figures 7 and 11", produces="user_study"),
)
#: The steps' names (``report --steps``), in that order.
STEP_NAMES = tuple(step.name for step in STEPS)
#: The steps that compute every usable metric (the ``learned`` one with ``metric_weights``).
METRIC_STEPS = ("metrics", "studies", "matching")


def order_steps(steps: Sequence[Step]) -> tuple[Step, ...]:
    """``steps`` in an order where each runs after the steps that produce what it needs or uses,
    otherwise in the order given.

    Raises
    ------
    TranslucencyError
        A step needs what none of ``steps`` produces (one line naming both and the step to add),
        or two steps wait on each other.
    """
    producer = {step.produces: step for step in STEPS if step.produces}
    made = {step.produces: step for step in steps if step.produces}
    for step in steps:
        for need in step.needs:
            if need not in made:
                source = producer.get(need)
                fix = f"add {source.name} to --steps" if source is not None else "no step makes it"
                raise TranslucencyError(f"the {step.name} step needs the {need} artifacts: {fix}")
    waits = {
        step.name: {made[a].name for a in step.needs + step.uses if a in made and made[a] is not step} for step in steps
    }
    done: list[Step] = []
    left = list(steps)
    while left:
        ready = next((step for step in left if waits[step.name] <= {d.name for d in done}), None)
        if ready is None:
            raise TranslucencyError(f"steps {', '.join(s.name for s in left)} wait on each other")
        done.append(ready)
        left.remove(ready)
    return tuple(done)


def select_steps(names: Sequence[str], steps: Sequence[Step] = STEPS) -> tuple[Step, ...]:
    """The steps named by ``names`` (short names, :data:`STEP_NAMES`), in the order of ``steps``.

    Raises
    ------
    TranslucencyError
        A name that is not a step, or no name at all.
    """
    wanted = [name.strip() for name in names if name.strip()]
    known = [step.name for step in steps]
    unknown = [name for name in wanted if name not in known]
    if unknown or not wanted:
        raise TranslucencyError(
            f"unknown step(s) {', '.join(unknown) or '(none given)'}: choose from {', '.join(known)}"
        )
    return tuple(step for step in steps if step.name in wanted)
