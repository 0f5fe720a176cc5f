"""Reports: the paper's tables and figures, written to a report folder (Markdown + HTML + PNG)."""
from .report import Report, Section, markdown_table
from .pipeline import PipelineConfig, PipelineContext, run_pipeline

__all__ = ["Report", "Section", "markdown_table", "PipelineConfig", "PipelineContext", "run_pipeline"]
