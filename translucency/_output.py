"""The two ways every area writes a result for people: a Markdown table and a PNG figure.

Below every area (``studies.triplets.evaluate`` prints a table, the report steps save figures), so that
writing a table does not mean importing the report pipeline.
"""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from ._io import atomic_write_bytes

__all__ = ["markdown_table", "save_figure"]


def markdown_table(frame: pd.DataFrame, float_format: str = "{:.3g}") -> str:
    """A GitHub pipe table of ``frame`` (its index is not shown; reset it first to keep it)."""

    def cell(v: object) -> str:
        if isinstance(v, float):
            return "" if pd.isna(v) else float_format.format(v)
        return str(v).replace("|", "\\|")

    header = "| " + " | ".join(str(c) for c in frame.columns) + " |"
    rule = "| " + " | ".join("---" for _ in frame.columns) + " |"
    rows = ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([header, rule, *rows])


def save_figure(figure, path: str | os.PathLike, *, dpi: int = 120, tight: bool = False) -> Path:
    """Write a matplotlib figure as PNG atomically (rendered in memory, then renamed into place)
    and close it, so that long pipelines do not accumulate open figures."""
    import io

    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi, **({"bbox_inches": "tight"} if tight else {}))
    plt.close(figure)
    return atomic_write_bytes(path, buffer.getvalue())
