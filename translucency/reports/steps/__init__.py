"""The pipeline's steps, one module per area, each with ``run(ctx)`` (see :data:`translucency.reports.pipeline.STEPS`)."""
