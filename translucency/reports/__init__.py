"""Reports: the paper's tables and figures, written to a report folder (Markdown + HTML + PNG)."""
from .report import Report, Section, markdown_table, save_figure
from .pipeline import PipelineConfig, PipelineContext, run_pipeline

__all__ = ["Report", "Section", "markdown_table", "save_figure", "PipelineConfig", "PipelineContext", "run_pipeline"]
