"""The text of a reproduction's summary (``paper-count.json``) on docs/reproduction.md: reading the
summary, its numbers, its scale and command line, Markdown tables, and the rows that set this run
beside the paper and further runs. Shared by :mod:`.reproduction_page` and :mod:`.reproduction_figure3`.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Callable, Sequence

from ..errors import InputFileError
from .prose import lighting_fill

__all__ = [
    "REQUIRED_FIELDS",
    "fmt",
    "read_summary",
    "scale_text",
    "short_scale_text",
    "command_line",
    "fill_lighting",
    "md_table",
    "run_label",
    "against_paper",
    "per_method",
    "tested_judge",
    "require_fields",
]


#: The fields a summary must have (the issue's list; ``translucency reproduce`` writes more).
REQUIRED_FIELDS = ("materials", "resolution", "spp", "wall_s", "method", "table2", "d_p", "figure3", "known")


def fmt(value: Any, digits: int = 3) -> str:
    """A number as the page writes it: ``digits`` significant digits, "n/a" for None or NaN."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    if isinstance(value, bool) or isinstance(value, int):
        return str(value)
    return f"{float(value):.{digits}g}"


def read_summary(path: str | os.PathLike) -> dict[str, Any]:
    """A reproduction summary, checked for :data:`REQUIRED_FIELDS`.

    Raises
    ------
    InputFileError
        The file is missing, not JSON, or lacks a field (named).
    """
    p = Path(path)
    if not p.is_file():
        raise InputFileError(f"{p}: no such summary (translucency reproduce --out DIR writes DIR/paper-count.json)")
    try:
        summary = json.loads(p.read_text())
    except ValueError as exc:
        raise InputFileError(f"{p} is not JSON: {exc}") from None
    missing = [f for f in REQUIRED_FIELDS if f not in summary]
    if missing:
        raise InputFileError(f"{p} lacks field(s) {', '.join(missing)}: it is not a translucency reproduce summary")
    return summary


def scale_text(s: dict[str, Any]) -> str:
    detail = s.get("spp_detail") or {}
    spp = f"median {s['spp']} spp"
    if detail.get("noise_target") is not None:
        spp += (
            f" (first batch {detail.get('first_batch')}, then up to {detail.get('max_spp')} until the noise ratio is "
            f"at most {fmt(detail['noise_target'])}; range {detail.get('min')}-{detail.get('max')}"
            + (f", {detail['above_target']} stimuli still above it" if detail.get("above_target") else "")
            + ")"
        )
    return f"{s['materials']} materials, {s['resolution']} px, {spp}, grid {s.get('grid_size', '?')} x {s.get('grid_size', '?')}"


def short_scale_text(s: dict[str, Any]) -> str:
    return f"{s['materials']} materials, {s['resolution']} px, median {s['spp']} spp"


#: Options whose values are folders or files of the machine that ran: the page writes placeholders.
_PLACEHOLDERS = {
    "--out": "OUT",
    "--cache": "CACHE",
    "--data": "DATA",
    "--envmap": "EXR",
    "--metric-weights": "WEIGHTS",
    "--summary": "JSON",
    "--page": "MD",
}


def command_line(command: list[str] | None) -> str:
    """The run's command with its folders as placeholders (OUT, CACHE, DATA, EXR, WEIGHTS)."""
    words = list(command or ["translucency", "reproduce", "..."])
    for i, word in enumerate(words[:-1]):
        if word in _PLACEHOLDERS:
            words[i + 1] = _PLACEHOLDERS[word]
    return " ".join(w for w in words if w != "--json")


def fill_lighting(s: dict[str, Any]) -> str:
    return lighting_fill("EXR" if s.get("envmap") else None)


def md_table(header: list[str], rows: list[list[Any]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return out


def run_label(name: str, other: dict[str, Any]) -> str:
    """How a table names a further run (``others``): its file, method and scale."""
    return f"run `{name}` ({other['method']}, {short_scale_text(other)})"


def against_paper(
    paper: list[Any],
    this_run: list[Any],
    others: Sequence[tuple[str, dict[str, Any]]],
    cells: Callable[[dict[str, Any]], list[Any]],
) -> list[list[Any]]:
    """The rows of a table that compares the paper's value with this run's and each further run's."""
    return [paper, this_run, *[[run_label(n, o), *cells(o)] for n, o in others]]


def per_method(
    s: dict[str, Any],
    others: Sequence[tuple[str, dict[str, Any]]],
    pick: Callable[[dict[str, Any]], dict[str, Any]],
) -> list[tuple[str, Any]]:
    """(method, entry) for this run's methods, then each further run's, named after that run."""
    return [*pick(s).items(), *[(f"{m} ({run_label(n, o)})", c) for n, o in others for m, c in pick(o).items()]]


def tested_judge(s: dict[str, Any]) -> bool:
    """Whether the summary is of a run whose judge leaves the returned-start points unrendered (issue
    29's): such a summary must have the fields that came with it; an older one records none of them."""
    return "returned_start" in (s.get("judge") or {})


def require_fields(entry: dict[str, Any] | None, name: str, fields: Sequence[str]) -> None:
    """One line naming what the summary's ``name`` (or the entry itself) lacks, not a default."""
    missing = [name] if entry is None else [f"{name}.{f}" for f in fields if f not in entry]
    if missing:
        raise InputFileError(f"summary lacks {', '.join(missing)}: rerun translucency reproduce")
