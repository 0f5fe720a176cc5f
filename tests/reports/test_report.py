"""The report folder: Markdown, HTML, tables as CSV, figures referenced, sections ordered."""

import pandas as pd
import pytest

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
    assert "text a &amp; &lt;b&gt;" in html and '<img src="figures/fig.png" alt="A figure"' in html
    pd.testing.assert_frame_equal(pd.read_csv(tmp_path / "r" / "tables" / "table1.csv"), frame)


def test_html_renders_the_markdown_with_a_table_of_contents(tmp_path):
    report = Report(tmp_path / "r", title="T")
    frame = pd.DataFrame({"metric": ["cubic_root", "a|b"], "raw": [0.7012, 0.5]})
    report.add_section(
        "Metric study",
        "The **best** metric is `cubic_root`; see [the paper](https://example.org).",
        tables=[("t1", frame, "Table 1")],
        order=1,
    )
    report.add_section("Metric study", "again", order=2)  # a repeated title gets its own anchor
    report.write()
    html = (tmp_path / "r" / "index.html").read_text()
    assert "**" not in html and "`" not in html  # no raw Markdown left
    assert "<strong>best</strong>" in html and "<code>cubic_root</code>" in html
    assert '<a href="https://example.org">the paper</a>' in html
    assert "<table>" in html and "<td>a|b</td>" in html and "<td>0.701</td>" in html
    toc = html[html.index("<nav id='toc'>") : html.index("</nav>")]
    assert html.index("</h1>") < html.index("<nav id='toc'>") < html.index('<h2 id="metric-study">')
    assert "href='#metric-study'" in toc and "href='#metric-study-x'" in toc and '<h2 id="metric-study-x">' in html


def test_captions_keep_their_own_asterisks(tmp_path):
    # sigma_t* inside the caption's *...* emphasis used to close it early and leave a stray '*'.
    report = Report(tmp_path / "r", title="T")
    frame = pd.DataFrame({"a": [1]})
    report.add_section(
        "S",
        "p",
        tables=[("t", frame, "alpha* by row")],
        figures=[("f.png", "Figure 4: sigma_t* (log) and alpha* over the manifold.")],
    )
    report.write()
    html = (tmp_path / "r" / "index.html").read_text()
    assert "<em>Figure 4: sigma_t* (log) and alpha* over the manifold.</em>" in html
    assert "<strong>alpha* by row</strong>" in html
    assert 'alt="Figure 4: sigma_t* (log) and alpha* over the manifold."' in html


def test_markdown_table_escapes_pipes_and_blanks_nan():
    text = markdown_table(pd.DataFrame({"a": ["x|y"], "b": [float("nan")]}))
    assert text.splitlines()[2] == "| x\\|y |  |"


def test_configure_scales_overrides_and_the_papers_geometries(tmp_path):
    from translucency.errors import TranslucencyError
    from translucency.reports.pipeline import DEMO_CONFIG, PAPER_CONFIG, configure

    assert configure("demo") == DEMO_CONFIG
    assert configure("paper", spp=64, resolution=None).spp == 64
    assert configure("paper").resolution == PAPER_CONFIG.resolution
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    for name in ("lucy.obj", "armadillo.obj", "bunny.obj"):
        (meshes / name).write_text("")
    paper = configure("paper", data_dir=tmp_path)
    assert paper.geometry == str(meshes / "lucy.obj")
    assert paper.generality_geometries == (str(meshes / "armadillo.obj"), str(meshes / "bunny.obj"), "sphere", "cube")
    # The demo keeps its own small geometries; an explicit geometry wins at paper scale.
    assert configure("demo", data_dir=tmp_path).geometry == DEMO_CONFIG.geometry
    assert configure("paper", data_dir=tmp_path, geometry="statue").geometry == "statue"
    with pytest.raises(TranslucencyError, match="unknown scale 'huge'"):
        configure("huge")
    # known materials are recovered by inverse rendering: a count, and only with it on
    assert configure("paper", known=4).known == 4 and configure("demo").known == 0
    with pytest.raises(TranslucencyError, match="known=2 recovers materials by inverse rendering: turn invert on"):
        configure("demo", known=2, invert=False)
    with pytest.raises(TranslucencyError, match="known=-1 must be a non-negative integer"):
        configure("paper", known=-1)


def test_save_figure_writes_a_png_atomically_and_closes_the_figure(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from translucency.reports import save_figure

    fig, ax = plt.subplots(figsize=(2, 1))
    ax.plot([0, 1], [0, 1])
    number = fig.number
    plain = save_figure(fig, tmp_path / "a.png", dpi=50)
    assert plain.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert number not in plt.get_fignums()
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]
    from PIL import Image

    assert Image.open(plain).size == (100, 50)
    fig, ax = plt.subplots(figsize=(2, 1))
    ax.plot([0, 1], [0, 1])
    tight = save_figure(fig, tmp_path / "b.png", dpi=50, tight=True)
    assert Image.open(tight).size != (100, 50)


def test_too_few_materials_fail_before_anything_is_written(tmp_path, capsys):
    from translucency.cli import main

    out = tmp_path / "rep"
    assert main(["report", "--count", "6", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--count 6 is too few for --neighbors 5" in err[0]
    assert "--count 7 or more" in err[0] and "--neighbors 4 or fewer" in err[0]
    assert not out.exists()
    # --neighbors is the report's too, and moves the limit
    from translucency.cli.reports import _config
    from translucency.cli import build_parser

    args = build_parser().parse_args(["report", "--count", "6", "--neighbors", "4", "--out", str(out)])
    config = _config(args, "demo")
    assert config.neighbors == 4
    from translucency.reports.pipeline import check_config

    check_config(config)  # 6 materials are enough for 4 neighbours


def test_steps_print_progress_and_a_failed_step_leaves_an_index(tmp_path):
    import io

    from translucency.errors import ManifoldError
    from translucency.reports.pipeline import PipelineConfig, Step, run_pipeline

    def rendered(ctx):
        ctx.report.add_section("Stimuli", "rendered **3** images", order=1)

    def falls_apart(ctx):
        raise ManifoldError("the graph falls apart")

    ok = Step("ok", "a fake step that adds a section", run=rendered)
    bad = Step("bad", "a fake step that fails", run=falls_apart)
    log = io.StringIO()
    summary = run_pipeline(PipelineConfig(), tmp_path / "good", steps=(ok,), log=log)
    lines = log.getvalue().splitlines()
    assert lines[0].startswith("translucency: step 1/1") and "done in" in lines[1]
    assert (tmp_path / "good" / "index.html").is_file() and summary["sections"] == 3  # Method, the step's, Run
    log = io.StringIO()
    with pytest.raises(ManifoldError, match="falls apart"):
        run_pipeline(PipelineConfig(), tmp_path / "bad", steps=(ok, bad), log=log)
    html = (tmp_path / "bad" / "index.html").read_text()
    assert "Run failed" in html and "the graph falls apart" in html and "<strong>3</strong>" in html
    assert html.index("Run failed") < html.index("Stimuli")  # the error comes first
    assert "step 2/2" in log.getvalue()
    # the failed run's folder is marked as an unfinished report (so that a rerun may write it); the
    # finished one has its provenance.json instead
    from translucency._io import RUN_MARKER, check_output_folder_owner

    assert (tmp_path / "bad" / RUN_MARKER).is_file() and not (tmp_path / "bad" / "provenance.json").exists()
    assert (tmp_path / "good" / "provenance.json").is_file() and not (tmp_path / "good" / RUN_MARKER).exists()
    names = ("provenance.json", "index.md", "index.html", "work")
    check_output_folder_owner("--out", tmp_path / "bad", names, command="report", kinds=("demo",))


def test_report_steps_option_selects_those_steps_in_pipeline_order(tmp_path, capsys):
    from translucency.cli import main
    from translucency.reports.pipeline import select_steps

    assert [step.name for step in select_steps("manifold, stimuli".split(","))] == ["stimuli", "manifold"]
    # --steps reaches the pipeline, which refuses a step without what it needs before writing anything
    out = tmp_path / "r"
    assert main(["report", "--steps", "manifold,reproduction", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["translucency: the manifold step needs the stimuli artifacts: add stimuli to --steps"]
    assert not out.exists()
    assert main(["report", "--steps", "stimuli,figures", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown step(s) figures" in err[0] and "matching" in err[0]
    assert main(["report", "--steps", ",", "--out", str(out)]) == 1
    assert "(none given)" in capsys.readouterr().err


@pytest.mark.slow
def test_a_run_given_learned_weights_has_learned_in_its_metric_tables(tmp_path, uniform_learned_weights, monkeypatch):
    """A tiny real run (6 materials at 32 px, 4 spp): the metrics section and Table 1 list `learned`,
    and provenance.json records the weights' SHA-256 (issue 34)."""
    import io
    import json

    from translucency.metrics.learned import file_sha256
    from translucency.reports.pipeline import configure, run_pipeline, select_steps

    pytest.importorskip("lpips")
    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "empty-torch-home"))  # lpips itself is left out: quicker
    monkeypatch.delenv("TRANSLUCENCY_LPIPS_WEIGHTS", raising=False)
    weights = uniform_learned_weights
    config = configure(
        materials=6, neighbors=2, resolution=32, spp=4, cache_dir=tmp_path / "cache", metric_weights=weights
    )
    out = tmp_path / "out"
    run_pipeline(config, out, steps=select_steps(["stimuli", "metrics", "studies"]), log=io.StringIO())
    seconds = pd.read_csv(out / "tables" / "metrics_seconds.csv")
    assert "learned" in set(seconds["metric"])
    table1 = pd.read_csv(out / "tables" / "table1_simulated.csv").set_index("metric")
    assert "learned" in table1.index and 0.0 <= table1.loc["learned", "majority_all"] <= 1.0
    provenance = json.loads((out / "provenance.json").read_text())
    assert provenance["metric_weights_sha256"] == file_sha256(weights)
    assert provenance["config"]["metric_weights"] == str(weights)
