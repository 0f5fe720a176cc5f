"""--method paper | toolkit | both: each paper-explicit choice reaches the code that uses it.

The paper (Sections 3.2 and 4.1-4.4): Lucy, front/side/back, Isomap with 5
neighbours on raw cubic root distances averaged over the lightings, Eq. 5 as a plain weighted mean,
Adam with lr 0.025 for 100 iterations at 128 px from Eq. 5, Table 2 geometries re-scaled to Lucy's
thickness, Mitsuba 0.6's rough dielectric (Beckmann).
"""

from __future__ import annotations

import pytest

from translucency.errors import TranslucencyError
from translucency.reports.pipeline import (
    DEMO_CONFIG,
    DEPARTURES,
    PAPER_METHOD,
    TOOLKIT_METHOD,
    PipelineContext,
    configure,
    method_section,
    methods_of,
)
from translucency.reports.report import Report


def test_paper_method_is_the_papers_and_the_inverse_recipe_matches_section_4_3():
    from translucency.manifold.inverse import get_recipe

    assert (
        PAPER_METHOD.debias,
        PAPER_METHOD.blend,
        PAPER_METHOD.recipe,
        PAPER_METHOD.distribution,
        PAPER_METHOD.match_thickness,
        PAPER_METHOD.n_neighbors,
    ) == (False, "linear", "paper", "beckmann", True, 5)
    recipe = get_recipe(PAPER_METHOD.recipe)
    (level,) = recipe.levels
    assert (level.lr, level.iterations, recipe.resolution, level.debiased, recipe.search) == (
        0.025,
        100,
        128,
        False,
        (),
    )
    assert recipe.keep_start is False
    assert get_recipe(TOOLKIT_METHOD.recipe).name == "verified"


def test_configure_picks_the_method_and_the_papers_meshes(tmp_path):
    (tmp_path / "meshes").mkdir()
    for name in ("lucy.obj", "armadillo.obj", "bunny.obj"):
        (tmp_path / "meshes" / name).write_text("")
    assert configure("paper").method == "paper" and configure("demo").method == "toolkit"
    both = configure("demo", method="both", data_dir=tmp_path)
    assert both.geometry.endswith("lucy.obj")  # the paper's method uses Lucy even at demo scale
    assert [g.rsplit("/", 1)[-1] for g in both.generality_geometries] == [
        "armadillo.obj",
        "bunny.obj",
        "sphere",
        "cube",
    ]
    assert configure("demo", data_dir=tmp_path).geometry == DEMO_CONFIG.geometry
    assert configure("paper").resolution == 512  # the paper's native stimulus size (Sec. 4.3)
    assert configure("paper", method="both").resolution == 512  # shared renders: the paper's
    assert configure("paper", method="toolkit").resolution == 128  # measured: docs/reproduction.md
    assert configure("paper", method="toolkit", resolution=256).resolution == 256
    with pytest.raises(TranslucencyError, match="unknown method 'fast'"):
        configure("demo", method="fast")
    with pytest.raises(TranslucencyError, match="grid_size=0"):
        configure("demo", grid_size=0)
    assert [m.name for m in methods_of("both")] == ["paper", "toolkit"]


def test_method_section_lists_the_departures_with_reasons_and_what_the_paper_leaves_open():
    title, paragraphs, tables = method_section(configure("demo", method="both"))
    text = "\n".join(paragraphs)
    differing = [f for f in DEPARTURES if getattr(PAPER_METHOD, f) != getattr(TOOLKIT_METHOD, f)]
    assert differing  # debias, blend and recipe at least
    from dataclasses import fields

    from translucency.manifold.inverse import get_recipe
    from translucency.reports.pipeline import Method

    assert set(DEPARTURES) == {f.name for f in fields(Method)} - {"name"}  # one reason per choice, no stale ones
    toolkit = get_recipe(TOOLKIT_METHOD.recipe)
    first = toolkit.levels[0].resolution or toolkit.resolution
    assert DEPARTURES["recipe"].startswith(f"{toolkit.iterations} Adam steps at {first} px")
    assert (f"acceptance test at {toolkit.resolution} px" in DEPARTURES["recipe"]) == (toolkit.accept is not None)
    for field in differing:
        assert (
            f"**{field}** ({getattr(PAPER_METHOD, field)} -> {getattr(TOOLKIT_METHOD, field)}): {DEPARTURES[field]}"
            in text
        )
    for field in set(DEPARTURES) - set(differing):
        assert f"**{field}**" not in text
    silent = dict(tables)["method_paper_silent"] if isinstance(tables, dict) else tables[1][1]
    # every choice the paper leaves open, with what was chosen and why (issue 23's list among them)
    assert {
        "samples per pixel of the stimuli",
        "camera",
        "thickness of the pedestal",
        "fill light (environment)",
        "g range",
        "range of the sigma_t warp's xi",
        "unit of sigma_t",
        "Adam's parameterisation",
        "Table 2's distances",
        "Isomap's k and Eq. 3's N",
        "renderer",
    } <= set(silent["left open by the paper"])
    assert silent["why"].str.len().min() > 10
    assert "procedural sky" in silent.set_index("left open by the paper").loc["fill light (environment)", "chosen here"]
    # no benchmark's result in the prose every report prints (it belongs on its docs page)
    for literal in ("7.96", "11.66", "8.53", "8 of 12", "0.017"):
        assert literal not in text


def test_stimuli_step_renders_with_the_methods_distribution_and_scheduler(tmp_path):
    import translucency.reports.steps.stimuli as step
    from translucency.reports.ops import PipelineOps

    seen = {}

    def fake_render_set(**kwargs):
        seen.update(kwargs)
        raise RuntimeError("stop here")

    cfg = configure("demo", method="paper", scheduler="tcp://127.0.0.1:1")
    ctx = PipelineContext(
        config=cfg, work_dir=tmp_path, report=Report(tmp_path / "r"), ops=PipelineOps(render_set=fake_render_set)
    )
    with pytest.raises(RuntimeError, match="stop here"):
        step.run(ctx)
    assert seen["distribution"] == "beckmann" and seen["scheduler"] == "tcp://127.0.0.1:1"


def test_both_runs_every_departure_alone(monkeypatch):
    from translucency.reports.steps.manifold import ablation_variants

    labels = [label for label, _ in ablation_variants(methods_of("both"))]
    assert labels[0] == "paper" and labels[-1] == "toolkit"
    middle = dict(ablation_variants(methods_of("both"))[1:-1])
    assert middle  # the loop below checks something
    for label, method in middle.items():
        field = label.removeprefix("paper + ")
        assert getattr(method, field) == getattr(TOOLKIT_METHOD, field)
        others = [f for f in DEPARTURES if f != field]
        assert all(getattr(method, f) == getattr(PAPER_METHOD, f) for f in others)
    assert ablation_variants(methods_of("paper")) == [("paper", PAPER_METHOD)]
