"""Reports: the paper's tables and figures, written to a report folder (Markdown + HTML + PNG).

The modules load on first use (``translucency._lazy``), so that ``translucency --help`` and
the command-line parsers import none of them.
"""

from .._lazy import lazy_package

# Public modules, in load order (None: the module's __all__).
__getattr__, __dir__ = lazy_package(
    __name__,
    {
        "report": ("Report", "Section", "markdown_table", "save_figure"),
        "ops": ("PipelineOps",),
        "pipeline": ("PipelineConfig", "PipelineContext", "run_pipeline"),
    },
)
