"""The README's reproduction headline, generated from the kept summary (issue 30, item 8)."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from translucency.errors import InputFileError
from translucency.reports.readme_headline import (
    HEADLINE_END,
    HEADLINE_START,
    readme_headline,
    write_readme_headline,
)
from translucency.reports.reproduction_page import fmt, read_summary

_ROOT = Path(__file__).resolve().parents[2]
_KEPT = _ROOT / "docs" / "reproduction" / "paper-count.json"


def test_the_committed_readme_headline_is_what_the_generator_writes_from_the_kept_summary():
    """(after a new run: `translucency reproduce --page docs/reproduction.md --summary OUT/paper-count.json
    --readme README.md`)"""
    text = (_ROOT / "README.md").read_text()
    block = text.split(HEADLINE_START, 1)[1].split(HEADLINE_END, 1)[0]
    assert block == f"\n{readme_headline(read_summary(_KEPT))}\n"


def _tested_summary() -> dict:
    """The kept summary as a run with the tested judge and the 512 px known materials records it."""
    s = copy.deepcopy(read_summary(_KEPT))
    s["figure3"]["toolkit"].update(
        returned_start=79,
        kept_result=27,
        alpha=0.05,
        wilcoxon={"p_value": 0.00123, "median_difference": -0.0456},
    )
    s["known_hires"] = {"materials": 2, "resolution": 512, "mae": 0.171, "image_error": 0.0391}
    s["d_p_raw"] = 0.0123
    return s


def test_the_headline_gives_the_summarys_numbers_with_its_scale():
    s = _tested_summary()
    line = readme_headline(s)
    c = s["figure3"]["toolkit"]
    assert f"{s['materials']} materials on lucy at 128 px, median {s['spp']} spp, 12 x 12 grid" in line
    assert f"{float(s['wall_s']) / 3600:.2f} h over {s['invocations']} invocation(s)" in line
    assert f"returned Eq. 5 at 79 and its own result at 27; judged at alpha = 0.05, {c['below']} below" in line
    assert "Wilcoxon signed-rank p = 0.00123 (median difference -0.0456)" in line
    assert f"armadillo {fmt(s['table2']['armadillo'])}" in line and "raw distances, the paper's method: 0.0123" in line
    assert "2 of them at 512 px: 0.171 and 0.0391 (paper 0.16 and 0.037)" in line


def test_write_replaces_only_the_block_and_names_a_missing_marker(tmp_path):
    import json

    summary = tmp_path / "paper-count.json"
    summary.write_text(json.dumps(_tested_summary()))
    readme = tmp_path / "README.md"
    readme.write_text(f"# Tool\n\nbefore\n{HEADLINE_START}\nan old headline\n{HEADLINE_END}\nafter\n")
    write_readme_headline(summary, readme)
    text = readme.read_text()
    assert text.startswith("# Tool\n\nbefore\n") and text.endswith(f"{HEADLINE_END}\nafter\n")
    assert "an old headline" not in text and "returned Eq. 5 at 79" in text
    readme.write_text("# Tool\n\nno markers\n")
    with pytest.raises(InputFileError, match="README.md must hold the line .*reproduction headline"):
        write_readme_headline(summary, readme)
    assert readme.read_text() == "# Tool\n\nno markers\n"  # nothing written
    with pytest.raises(InputFileError, match="no such README"):
        write_readme_headline(summary, tmp_path / "missing.md")
