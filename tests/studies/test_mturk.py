"""MTurk export: layout variables == batch input columns (parsed from the written files), crowd-form
layout, HTMLQuestion XML (AWS schema namespace, CDATA, FrameHeight), image folder, bad input."""

from __future__ import annotations

import csv
import json
import re
import xml.etree.ElementTree as ET

import pytest

from _twoafc_helpers import make_stimulus_set
from translucency.cli import main
from translucency.errors import StudyError
from translucency.studies.triplets.design import DesignSpec, create_study
from translucency.studies.io import read_study
from translucency.studies.triplets.mturk import HTMLQUESTION_NAMESPACE, export_mturk, html_question, render_layout

URL = "https://bucket.example.org/study-1/images/"


@pytest.fixture()
def exported(tmp_path):
    stimuli = make_stimulus_set(tmp_path / "set", n_materials=4)
    create_study(
        stimuli, tmp_path / "study", spec=DesignSpec(hit_size=7, controls_per_hit=2, answers_per_triplet=3, seed=2)
    )
    rc = main(
        ["study", "export", "--study", str(tmp_path / "study"), "--format", "mturk", "--image-url", URL, "--json"]
    )
    assert rc == 0
    return tmp_path / "study", tmp_path / "study" / "mturk"


def test_batch_columns_are_exactly_the_layout_variables(exported):
    study_dir, out = exported
    layout = (out / "layout.html").read_text()
    variables = re.findall(r"\$\{([^}]*)\}", layout)
    with open(out / "batch_input.csv", newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = list(reader)
    assert set(variables) == set(header) and len(header) == len(set(header))
    # no stray "${" anywhere else in the layout (MTurk would try to substitute it)
    assert layout.count("${") == len(variables)
    study = read_study(study_dir)
    assert len(rows) == len(study.hit_ids)
    first = dict(zip(header, rows[0]))
    hit = study.hit(first["hit_id"])
    assert first["t01_id"] == hit.iloc[0]["trial_id"]
    assert first["t01_ref"] == f"{URL}{hit.iloc[0]['reference']}.png"


def test_layout_is_a_crowd_form_with_keyboard_and_progress(exported):
    _, out = exported
    layout = (out / "layout.html").read_text()
    assert '<script src="https://assets.crowd.aws/crowd-html-elements.js"></script>' in layout
    assert "<crowd-form" in layout and "</crowd-form>" in layout
    assert "keydown" in layout and "ArrowLeft" in layout and "ArrowRight" in layout
    assert 'id="tl-count"' in layout  # progress indicator
    assert re.search(r'name="t01_choice"', layout) and 'name="layout"' in layout


def test_html_question_xml(exported):
    study_dir, out = exported
    study = read_study(study_dir)
    files = sorted((out / "questions").glob("*.xml"))
    assert [f.stem for f in files] == sorted(study.hit_ids)
    root = ET.parse(files[0]).getroot()
    assert root.tag == f"{{{HTMLQUESTION_NAMESPACE}}}HTMLQuestion"
    assert (
        HTMLQUESTION_NAMESPACE
        == "http://mechanicalturk.amazonaws.com/AWSMechanicalTurkDataSchemas/2011-11-11/HTMLQuestion.xsd"
    )
    content = root.find(f"{{{HTMLQUESTION_NAMESPACE}}}HTMLContent").text
    height = root.find(f"{{{HTMLQUESTION_NAMESPACE}}}FrameHeight").text
    assert int(height) >= 0
    assert "<![CDATA[" in files[0].read_text()
    assert "${" not in content and URL in content and "<crowd-form" in content
    assert int(height) == 0  # the whole window, as AWS's example
    for t in study.hit(files[0].stem).itertuples():  # this HIT's own trials and images are filled in
        assert (
            f'"{t.trial_id}"' in content
            and f"{URL}{t.reference}.png" in content
            and f"{URL}{t.candidate_b}.png" in content
        )
    with pytest.raises(StudyError, match="CDATA"):
        html_question("a ]]> b")


def test_images_and_properties(exported):
    study_dir, out = exported
    study = read_study(study_dir)
    used = set(study.design["reference"]) | set(study.design["candidate_a"]) | set(study.design["candidate_b"])
    assert {p.stem for p in (out / "images").glob("*.png")} == used
    for sid in used:  # the study's own PNGs, byte for byte
        assert (out / "images" / f"{sid}.png").read_bytes() == study.image_file(sid).read_bytes()
    props = json.loads((out / "hit_properties.json").read_text())
    assert props["MaxAssignments"] == 3
    assert (out / "provenance.json").is_file()


def test_layout_slots_skip_empty():
    layout = render_layout(3)
    assert layout.count('class="tl-trial"') == 3
    assert 'getAttribute("data-trial") !== ""' in layout  # empty slots of shorter HITs are dropped


def test_export_bad_url(exported, capsys):
    study_dir, _ = exported
    rc = main(["study", "export", "--study", str(study_dir), "--format", "mturk", "--image-url", "bucket/images"])
    err = capsys.readouterr().err
    assert rc == 1 and "--image-url" in err and len(err.strip().splitlines()) == 1
    with pytest.raises(StudyError, match="http"):
        export_mturk(study_dir, "ftp://x")


@pytest.mark.slow
@pytest.mark.browser
def test_layout_keyboard_in_chromium(exported, artifacts_dir):
    """The layout's own JavaScript (MTurk's script is blocked): keys fill the hidden answers in order."""
    from playwright.sync_api import sync_playwright

    from translucency.studies.triplets.mturk import substitute

    study_dir, out = exported
    with open(out / "batch_input.csv", newline="") as fh:
        record = next(csv.DictReader(fh))
    page_html = substitute((out / "layout.html").read_text(), record)
    n_trials = sum(1 for k, v in record.items() if k.endswith("_id") and k != "hit_id" and v)
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path="/usr/bin/chromium",
            args=["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"],
        )
        try:
            page = browser.new_page()

            def serve(route):  # the page and the images are served from the export; anything else is refused
                url = route.request.url
                if url == "https://hit.invalid/":
                    return route.fulfill(body=page_html, content_type="text/html")
                if url.startswith(URL):
                    return route.fulfill(body=(out / "images" / url[len(URL) :]).read_bytes(), content_type="image/png")
                return route.abort()

            page.route("**/*", serve)
            page.goto("https://hit.invalid/")
            assert page.inner_text("#tl-count") == f"Trial 1 of {n_trials}"
            page.keyboard.press("f")
            page.keyboard.press("ArrowRight")
            page.keyboard.press("Backspace")
            page.keyboard.press("j")
            page.screenshot(path=str(artifacts_dir / "mturk_layout.png"))
            values = page.eval_on_selector_all("input[name$='_choice']", "els => els.map(e => e.value)")
            assert values[:2] == ["a", "b"] and all(v == "" for v in values[2:])
            assert len(values) == n_trials  # empty slots removed
            assert page.inner_text("#tl-count") == f"Trial 3 of {n_trials}"
            for _ in range(n_trials - 2):
                page.keyboard.press("f")
            assert page.is_visible("#tl-done")
            rts = page.eval_on_selector_all("input[name$='_rt_ms']", "els => els.map(e => e.value)")
            assert all(v.isdigit() for v in rts)
        finally:
            browser.close()
