"""The report folder: Markdown, HTML, tables as CSV, figures referenced, sections ordered."""
import pandas as pd

from translucency.reports import Report, markdown_table


def test_report_writes_markdown_html_and_tables(tmp_path):
    report = Report(tmp_path / "r", title="T")
    frame = pd.DataFrame({"metric": ["cubic_root"], "raw": [0.7012]})
    report.add_section("Second", "text b", tables=[("table1", frame, "Table 1")], order=2)
    report.add_section("First", "text a & <b>", figures=[("fig.png", "A figure")], order=1)
    index = report.write()
    md = index.read_text()
    assert md.index("## First") < md.index("## Second")
    assert "| cubic_root | 0.701 |" in md and "![A figure](figures/fig.png)" in md
    html = (tmp_path / "r" / "index.html").read_text()
    assert "text a &amp; &lt;b&gt;" in html and "<img src='figures/fig.png'" in html
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "r" / "tables" / "table1.csv"), frame)


def test_markdown_table_escapes_pipes_and_blanks_nan():
    text = markdown_table(pd.DataFrame({"a": ["x|y"], "b": [float("nan")]}))
    assert text.splitlines()[2] == "| x\\|y |  |"
