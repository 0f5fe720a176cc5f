"""The pipeline's steps, one module per area, each with ``run(ctx)`` returning the record it
produces (:mod:`translucency.reports.artifacts`; None where the step has none). What each needs,
uses and produces is declared in :data:`translucency.reports.plan.STEPS`."""
