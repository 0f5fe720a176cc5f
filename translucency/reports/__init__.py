"""Reports: the paper's tables and figures, written to a report folder (Markdown + HTML + PNG).

Lazy (``translucency._lazy``): ``translucency --help`` and the parsers import none of its modules.
"""

from .._lazy import lazy_package

# Public names by module, in load order.
__getattr__, __dir__ = lazy_package(
    __name__,
    {
        "report": ("Report", "Section", "markdown_table", "save_figure"),
        "ops": ("PipelineOps",),
        "pipeline": ("PipelineConfig", "PipelineContext", "run_pipeline"),
    },
)
