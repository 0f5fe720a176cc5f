"""Bad input to every subcommand: exit status 1, one ``translucency: ...`` line naming the culprit,
and every input and earlier output byte-identical afterwards (issue 13).

The command line runs in-process (``cli.main(argv)``) on tiny fixtures built once for the module:
a hand-written stimulus set (no rendering), a study designed from it, simulated and imported
answers, votes, a manifold and a trials table. Each case may write its own bad input into a fresh
folder first; every file under the fixtures and that folder is hashed before and after the run,
and no new file may appear. (The server routes have their own table in the server tests.)
"""

from __future__ import annotations

import hashlib
import json
import re
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from translucency import cli
from translucency.images import write_exr
from translucency.stimuli.io import write_stimulus_set
from translucency.stimuli.materials import Material

N_MATERIALS = 6
LIGHTINGS = ("front", "side")


def _write_set(root: Path, size: int = 8) -> Path:
    """A stimulus set of N_MATERIALS flat greys under two lightings, with noise column and mask."""
    rng = np.random.default_rng(0)
    materials = [Material(0.05 + 0.05 * i, 0.5 + i, 0.3 + 0.1 * i, 0.1 * i - 0.2) for i in range(N_MATERIALS)]
    rows, images = [], {}
    for k, lighting in enumerate(LIGHTINGS):
        for i in range(N_MATERIALS):
            sid = f"m{i:03d}_{lighting}"
            image = np.full((size, size, 3), 0.05 + 0.8 * i / N_MATERIALS, np.float32) * (1 + 0.1 * k)
            image += rng.normal(0, 0.01, image.shape).astype(np.float32)
            images[sid] = image
            rows.append(
                dict(
                    stimulus_id=sid,
                    material_id=f"m{i:03d}",
                    geometry="sphere",
                    lighting=lighting,
                    width=size,
                    height=size,
                    spp=4,
                    seed=0,
                    image=f"{sid}.exr",
                    preview=f"{sid}.png",
                    render_seconds=0.01,
                    mask="masks/mask.png",
                    noise_cubic_root=1e-4,
                )
            )
    write_stimulus_set(root, materials, rows, images, masks={"masks/mask.png": np.ones((size, size), bool)})
    # a set as `translucency render` leaves it
    (root / "provenance.json").write_text(
        json.dumps({"command": ["translucency", "render"], "translucency_command": "render"})
    )
    return root


def _run(argv) -> tuple[int, str, str]:
    import contextlib
    import io

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def _ok(argv) -> str:
    code, out, err = _run(argv)
    assert code == 0, err
    return out


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("world")
    w = SimpleNamespace(root=root, set=_write_set(root / "set"), cache=root / "cache")
    w.study = root / "study"
    _ok(["study", "design", "--stimuli", w.set, "--out", w.study, "--hit-size", "6", "--answers-per-triplet", "2"])
    w.batch = root / "batch.csv"
    _ok(["study", "simulate", "--study", w.study, "--participants", "4", "--out", w.batch])
    w.responses = root / "responses.csv"
    _ok(["study", "import", "--study", w.study, "--batch-results", w.batch, "--out", w.responses])
    w.runner = root / "runner.csv"
    pd.read_csv(w.responses, keep_default_na=False).to_csv(w.runner, index=False)
    w.votes = root / "votes.csv"
    r = pd.read_csv(w.responses, keep_default_na=False)
    r = r[~r["is_control"]]
    v = (
        r.assign(va=(r["choice"] == "a").astype(int), vb=(r["choice"] == "b").astype(int))
        .groupby(["reference", "candidate_a", "candidate_b", "lighting"], as_index=False)[["va", "vb"]]
        .sum()
        .rename(columns={"va": "votes_a", "vb": "votes_b"})
    )
    v.to_csv(w.votes, index=False)
    w.manifold = root / "manifold"
    _ok(["manifold", "build", "--stimuli", w.set, "--out", w.manifold, "--neighbors", "3"])
    w.trials = root / "trials.csv"
    rows = []
    for p in ("p1", "p2", "p3"):
        for cond in ("manifold", "sliders"):
            for t in range(2):
                rows.append(
                    dict(
                        participant_id=p,
                        task="matching",
                        condition=cond,
                        block=1,
                        trial=t,
                        target_id=f"t{t}",
                        lighting="front",
                        time_s=10.0 + t,
                        satisfaction=5,
                        error=0.1,
                        roughness=0.1,
                        sigma_t=1.0,
                        albedo=0.5,
                        g=0.0,
                        lighting_toggles=0,
                    )
                )
    pd.DataFrame(rows).to_csv(w.trials, index=False)
    w.sessions = root / "sessions"
    w.sessions.mkdir()
    (w.sessions / "notes.txt").write_text("not a session log\n")
    return w


# -- helpers that write one bad input into the case folder ``t`` ------------------------------


def _copy_set(w, t: Path) -> Path:
    dst = t / "set"
    shutil.copytree(w.set, dst)
    return dst


def _edit_csv(path: Path, func) -> Path:
    frame = pd.read_csv(path, dtype=str, keep_default_na=False)
    result = func(frame)
    (result if isinstance(result, pd.DataFrame) else frame).to_csv(path, index=False)
    return path


def _materials_file(t: Path, **change) -> Path:
    frame = pd.DataFrame(
        {
            "material_id": ["a", "b"],
            "roughness": [0.1, 0.2],
            "sigma_t": [1.0, 2.0],
            "albedo": [0.5, 0.6],
            "g": [0.0, 0.1],
        }
    )
    for key, (row, value) in change.items():
        frame[key] = frame[key].astype(object)
        frame.loc[row, key] = value
    p = t / "m.csv"
    frame.to_csv(p, index=False)
    return p


def _set_with(w, t, func) -> Path:
    s = _copy_set(w, t)
    func(s)
    return s


def _other_size(s: Path) -> None:
    write_exr(s / "m001_front.exr", np.full((12, 10, 3), 0.3, np.float32))
    _edit_csv(s / "stimuli.csv", lambda f: None)


def _nan_pixel(s: Path) -> None:
    img = np.full((8, 8, 3), 0.3, np.float32)
    img[2, 3, 1] = np.nan
    write_exr(s / "m002_front.exr", img)


def _hashed_set(s: Path) -> None:
    def add(f):
        f["image_sha256"] = [hashlib.sha256((s / x).read_bytes()).hexdigest() for x in f["image"]]

    _edit_csv(s / "stimuli.csv", add)
    write_exr(s / "m003_side.exr", np.full((8, 8, 3), 0.9, np.float32))  # a later render's image


def _batch_with(w, t, func) -> Path:
    p = t / "batch.csv"
    frame = pd.read_csv(w.batch, dtype=str, keep_default_na=False)
    frame = func(frame)
    frame.to_csv(p, index=False)
    return p


def _dup_assignment(f):
    extra = f.iloc[[0]].copy()
    extra["WorkerId"] = "SOMEONE_ELSE"
    return pd.concat([f, extra], ignore_index=True)


def _table_with(source: Path, out: Path, func) -> Path:
    """``source`` (read as strings) passed through ``func`` and written to ``out``."""
    func(pd.read_csv(source, dtype=str, keep_default_na=False)).to_csv(out, index=False)
    return out


def _responses_with(w, t, func, name="responses.csv") -> Path:
    return _table_with(w.responses, t / name, func)


def _votes_with(w, t, func) -> Path:
    return _table_with(w.votes, t / "votes.csv", func)


def _trials_with(w, t, func) -> Path:
    return _table_with(w.trials, t / "trials.csv", func)


def _same_candidates(frame):
    """The third answer's trial with candidate_b made candidate_a (a trial that asks nothing)."""
    frame.loc[2, "candidate_b"] = frame.loc[2, "candidate_a"]
    return frame


def _set_cell(column, row, value):
    def f(frame):
        frame.loc[row, column] = value
        return frame

    return f


def _text(t: Path, name: str, text: str) -> Path:
    p = t / name
    p.write_text(text)
    return p


def _render(w, t, *extra):
    return ["render", "--cache", w.cache, "--out", t / "out", *extra]


def _sky(t: Path, value: float) -> Path:
    """A 16 x 8 lat-long map of 0.5 with ``value`` at row 1, column 2 (everywhere when it is 0)."""
    sky = np.full((8, 16, 3), 0.5, np.float32)
    if value == 0:
        sky[:] = 0
    sky[1, 2, 0] = value
    return write_exr(t / "sky.exr", sky)


def _link(t: Path, name: str, target: Path) -> Path:
    (t / name).symlink_to(target, target_is_directory=True)
    return t / name


def _weights(t: Path) -> Path:
    """A readable learned-metric weights file (study learn-metric's format; one layer of two channels)."""
    from translucency.metrics.io import write_channel_weights
    from translucency.metrics.learned import ChannelWeights

    return write_channel_weights(t / "w.json", ChannelWeights(net="squeeze", layer_channels=(2,), weights=np.ones(2)))


def _kept_summary() -> Path:
    """The reproduction summary kept in docs/ (read in place, not copied)."""
    return Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "paper-count.json"


def _empty_dir(t: Path, name: str = "not-data") -> Path:
    (t / name).mkdir(exist_ok=True)
    return t / name


def _embed(w, t, *extra, responses=None, out=None):
    return [
        "study",
        "embed",
        "--responses",
        responses or w.responses,
        "--study",
        w.study,
        "--out",
        out or t / "e",
        *extra,
    ]


def _run_folder(t: Path, command: str, *, finished: bool = True) -> Path:
    """A report-like folder written by ``translucency COMMAND`` (finished: its provenance.json;
    else the marker a stopped run leaves)."""
    root = t / "run"
    root.mkdir()
    (root / "index.md").write_text("# a report\n")
    (root / "index.html").write_text("<h1>a report</h1>\n")
    record = json.dumps({"command": ["translucency", command], "translucency_command": command})
    (root / ("provenance.json" if finished else ".translucency-run.json")).write_text(record)
    return root


def _lagunas(t: Path, train: str) -> list:
    """``study embed --format lagunas2019`` on a data-set folder of 4 (empty) images whose train
    answers file is the JSON text ``train`` (the test file is a good one)."""
    root = t / "lagunas2019" / "data"
    (root / "havran1_ennis_298x298_LDR").mkdir(parents=True)
    for name in "abcd":
        (root / "havran1_ennis_298x298_LDR" / f"{name}.jpg").write_bytes(b"")
    (root / "answers_processed_train.json").write_text(train)
    (root / "answers_processed_test.json").write_text('{"answers": [[0, 1, 2]], "agreement": [[2, 1]]}')
    return ["study", "embed", "--format", "lagunas2019", root.parent, "--dims", "2", "--out", t / "e"]


def _tidy(t: Path, *, match_image: str = "images/b.exr", match_size=(8, 8)) -> Path:
    """A tidy matching study (trials.csv, candidates.csv, images/) in ``t/tidy``."""
    root = t / "tidy"
    (root / "images").mkdir(parents=True)
    write_exr(root / "images" / "a.exr", np.full((8, 8, 3), 0.2, np.float32))
    write_exr(root / "images" / "b.exr", np.full((*match_size, 3), 0.4, np.float32))
    pd.DataFrame(
        {"participant_id": ["p1", "p2"], "cell": ["c1", "c1"], "estimate": [1.0, 2.0], "truth": [1.0, 1.0]}
    ).to_csv(root / "trials.csv", index=False)
    pd.DataFrame(
        {
            "cell": ["c1", "c1"],
            "level": [1.0, 2.0],
            "target_image": ["images/a.exr"] * 2,
            "match_image": ["images/a.exr", match_image],
        }
    ).to_csv(root / "candidates.csv", index=False)
    return root


def _other_size_tidy(t: Path) -> Path:
    return _tidy(t, match_size=(12, 10))


def _loop(t: Path, name: str = "loop") -> Path:
    (t / name).symlink_to(name)
    return t / name


def _sqlite(t: Path, name: str, sql: str) -> Path:
    import sqlite3

    p = t / name
    with sqlite3.connect(p) as db:
        db.executescript(sql)
    db.close()
    return p


def _editing_log(t: Path) -> Path:
    """An empty session log of the editing study (serve --user-study): no answers table."""
    from translucency.studies.editing.session_log import _SCHEMA

    return _sqlite(t, "log.sqlite", _SCHEMA)


def _runner_db_of_another_study(t: Path) -> Path:
    """A 2AFC runner database whose answers are to trials the fixture's study does not have."""
    from translucency.studies.triplets.runner_sessions import _SCHEMA

    return _sqlite(
        t,
        "runner.sqlite",
        _SCHEMA
        + (
            "INSERT INTO participants (participant_id, hit_id, consented_at) VALUES ('PROLIFIC01', 'H9', '2026-01-01');"
            "INSERT INTO answers VALUES ('PROLIFIC01', 'other-t01', 'a', 500, '2026-01-01');"
        ),
    )


def _folder_with(t: Path, name: str, text: str) -> Path:
    (t / "d").mkdir()
    (t / "d" / name).write_text(text)
    return t / "d"


def _thin_box(t: Path) -> Path:
    """A closed 1 x 1 x 1e-6 box: 8 vertices, far too few to measure its thickness."""
    import trimesh

    p = t / "thin.obj"
    trimesh.creation.box(extents=(1.0, 1.0, 1e-6)).export(p)
    return p


def _dist(w, t, *extra, stimuli=None, out=None):
    return ["distances", "--stimuli", stimuli or w.set, "--metric", "cubic_root", "--out", out or t / "d.csv", *extra]


# -- the table: (id, argv builder, regex the one line must match) ------------------------------

CASES = [
    # render
    ("render-count-abc", lambda w, t: _render(w, t, "--count", "abc"), r"--count: invalid int value: 'abc'"),
    ("render-count-zero", lambda w, t: _render(w, t, "--count", "0"), r"--count 0"),
    ("render-count-negative", lambda w, t: _render(w, t, "--count", "-3"), r"--count -3"),
    ("render-seed-negative", lambda w, t: _render(w, t, "--count", "2", "--seed", "-5"), r"--seed -5"),
    ("render-seed-float", lambda w, t: _render(w, t, "--seed", "1.5"), r"--seed: invalid int value: '1.5'"),
    ("render-spp-3", lambda w, t: _render(w, t, "--count", "1", "--spp", "3"), r"spp=3"),
    ("render-spp-0", lambda w, t: _render(w, t, "--count", "1", "--spp", "0"), r"spp=0"),
    ("render-resolution-4", lambda w, t: _render(w, t, "--count", "1", "--resolution", "4"), r"resolution=4"),
    ("render-resolution-abc", lambda w, t: _render(w, t, "--resolution", "abc"), r"'abc'"),
    ("render-lighting-unknown", lambda w, t: _render(w, t, "--count", "1", "--lightings", "front,nowhere"), r"nowhere"),
    (
        "render-lighting-repeated",
        lambda w, t: _render(w, t, "--count", "1", "--lightings", "front,front"),
        r"front,front",
    ),
    ("render-lightings-empty", lambda w, t: _render(w, t, "--count", "1", "--lightings", ","), r"no lightings"),
    ("render-geometry-unknown", lambda w, t: _render(w, t, "--count", "1", "--geometry", "blob"), r"'blob'"),
    (
        "render-geometry-missing-mesh",
        lambda w, t: _render(w, t, "--count", "1", "--geometry", t / "none.ply"),
        r"none\.ply",
    ),
    ("render-sampler-unknown", lambda w, t: _render(w, t, "--sampler", "bogus"), r"invalid choice: 'bogus'"),
    ("render-noise-target-negative", lambda w, t: _render(w, t, "--count", "2", "--noise-target", "-1"), r"-1"),
    (
        "render-max-spp-odd",
        lambda w, t: _render(w, t, "--count", "2", "--noise-target", "0.1", "--max-spp", "6"),
        r"max_spp=6",
    ),
    (
        "render-max-spp-below-spp",
        lambda w, t: _render(w, t, "--count", "2", "--spp", "8", "--noise-target", "0.1", "--max-spp", "4"),
        r"max_spp=4",
    ),
    ("render-noise-scale-zero", lambda w, t: _render(w, t, "--count", "2", "--noise-scale", "0"), r"noise scale 0"),
    (
        "render-count-and-materials",
        lambda w, t: _render(w, t, "--count", "2", "--materials", _materials_file(t)),
        r"not both",
    ),
    ("render-materials-missing", lambda w, t: _render(w, t, "--materials", t / "none.csv"), r"none\.csv not found"),
    (
        "render-materials-escaping-id",
        lambda w, t: _render(w, t, "--materials", _materials_file(t, material_id=(0, "../../evil"))),
        r"m\.csv row 1 column material_id '\.\./\.\./evil'",
    ),
    (
        "render-materials-slash-id",
        lambda w, t: _render(w, t, "--materials", _materials_file(t, material_id=(1, "a/b"))),
        r"row 2 column material_id 'a/b'",
    ),
    (
        "render-materials-repeated-id",
        lambda w, t: _render(w, t, "--materials", _materials_file(t, material_id=(1, "a"))),
        r"repeats material_id 'a'",
    ),
    (
        "render-materials-albedo-range",
        lambda w, t: _render(w, t, "--materials", _materials_file(t, albedo=(1, 1.5))),
        r"m\.csv row 2.*1\.5",
    ),
    (
        "render-materials-text-value",
        lambda w, t: _render(w, t, "--materials", _materials_file(t, sigma_t=(0, "lots"))),
        r"m\.csv row 1.*lots",
    ),
    (
        "render-materials-no-g",
        lambda w, t: _render(w, t, "--materials", _text(t, "m.csv", "roughness,sigma_t,albedo\n0.1,1,0.5\n")),
        r"lacks column\(s\) g",
    ),
    ("render-materials-empty", lambda w, t: _render(w, t, "--materials", _text(t, "m.csv", "")), r"m\.csv is empty"),
    (
        "render-out-is-materials",
        lambda w, t: ["render", "--cache", w.cache, "--materials", _materials_file(t), "--out", t / "m.csv"],
        r"--out .*m\.csv is also the input --materials",
    ),
    ("render-envmap-missing", lambda w, t: _render(w, t, "--count", "1", "--envmap", t / "sky.exr"), r"sky\.exr"),
    # issue 31: a map Mitsuba would have rendered as NaN (before, every --envmap hung before this)
    *(
        (
            f"render-envmap-{name}",
            lambda w, t, v=value: _render(w, t, "--count", "1", "--envmap", _sky(t, v)),
            rf"sky\.exr {words}",
        )
        for name, value, words in (
            ("nan", np.nan, r"has 1 NaN value\(s\) \(first at row 1, column 2\)"),
            ("inf", np.inf, r"has 1 infinite value"),
            ("negative", -1.0, r"has 1 negative value"),
            ("black", 0.0, r"is black \(every value is 0\)"),
        )
    ),
    # issue 24: another command's folder, a symbolic-link loop, an unmeasurable mesh, a truth value
    (
        "render-out-is-a-manifold",
        lambda w, t: ["render", "--cache", w.cache, "--count", "2", "--out", w.manifold],
        r"--out .*manifold holds the provenance\.json of 'translucency manifold build'",
    ),
    (
        "render-out-symlink-loop",
        lambda w, t: ["render", "--cache", w.cache, "--count", "2", "--out", _loop(t)],
        r"--out .*loop is a loop of symbolic links",
    ),
    (
        "render-cache-symlink-loop",
        lambda w, t: ["render", "--cache", _loop(t), "--count", "2", "--out", t / "o"],
        r"--cache .*loop is a loop of symbolic links",
    ),
    (
        "render-cache-is-a-file",
        lambda w, t: ["render", "--cache", _text(t, "c.txt", "x"), "--count", "2", "--out", t / "o"],
        r"--cache .*c\.txt is a file",
    ),
    (
        "render-match-thickness-too-coarse",
        lambda w, t: [
            "render",
            "--cache",
            t.parent / "thin-cache",
            "--count",
            "1",
            "--geometry",
            "sphere",
            "--match-thickness",
            _thin_box(t),
            "--out",
            t / "o",
        ],
        r"--match-thickness .*thin\.obj: measured thickness 1\.73 .*smallest extent 1e-06.*too coarse",
    ),
    (
        "render-materials-true",
        lambda w, t: _render(w, t, "--materials", _text(t, "m.csv", "roughness,sigma_t,albedo,g\n0.1,1,True,0\n")),
        r"m\.csv row 1: material albedo=True is not a number",
    ),
    # distances
    ("distances-out-stimuli-csv", lambda w, t: _dist(w, t, out=w.set / "stimuli.csv"), r"would replace stimuli\.csv"),
    (
        "distances-out-materials-csv",
        lambda w, t: _dist(w, t, out=w.set / "materials.csv"),
        r"would replace materials\.csv",
    ),
    (
        "distances-out-provenance",
        lambda w, t: _dist(w, t, out=w.set / "provenance.json"),
        r"would replace provenance\.json",
    ),
    (
        "distances-out-an-image",
        lambda w, t: _dist(w, t, out=w.set / "m000_front.exr"),
        r"would replace m000_front\.exr",
    ),
    ("distances-out-is-stimuli", lambda w, t: _dist(w, t, out=w.set), r"is also the input --stimuli"),
    ("distances-out-folder", lambda w, t: _dist(w, t, out=t), r"is a folder"),
    (
        "distances-out-in-masks",
        lambda w, t: _dist(w, t, out=w.set / "masks" / "mask.png"),
        r"--out .*masks/mask\.png is inside masks of the input --stimuli",
    ),
    (
        "distances-out-new-in-masks",
        lambda w, t: _dist(w, t, out=w.set / "masks" / "other.png"),
        r"inside masks of the input",
    ),
    (
        "distances-stimuli-symlink-loop",
        lambda w, t: _dist(w, t, stimuli=_loop(t)),
        r"--stimuli .*loop is a loop of symbolic links",
    ),
    ("distances-stimuli-missing", lambda w, t: _dist(w, t, stimuli=t / "nowhere"), r"nowhere not found"),
    (
        "distances-metric-unknown",
        lambda w, t: ["distances", "--stimuli", w.set, "--metric", "psnr", "--out", t / "d.csv"],
        r"invalid choice: 'psnr'",
    ),
    ("distances-lighting-unknown", lambda w, t: _dist(w, t, "--lighting", "back"), r"'back'"),
    (
        "distances-debias-other-metric",
        lambda w, t: ["distances", "--stimuli", w.set, "--metric", "anisoshading", "--debias", "--out", t / "d.csv"],
        r"'anisoshading'",
    ),
    ("distances-lpips-option", lambda w, t: _dist(w, t, "--lpips-net", "alex"), r"--lpips-net"),
    (
        "distances-exr-other-size",
        lambda w, t: _dist(w, t, stimuli=_set_with(w, t, _other_size)),
        r"m001_front\.exr is 10 x 12 x 3 but m000_front\.exr is 8 x 8 x 3",
    ),
    (
        "distances-nan-pixel",
        lambda w, t: _dist(w, t, stimuli=_set_with(w, t, _nan_pixel)),
        r"m002_front\.exr has 1 non-finite",
    ),
    (
        "distances-image-escapes",
        lambda w, t: _dist(
            w,
            t,
            stimuli=_set_with(
                w,
                t,
                lambda s: _edit_csv(
                    s / "stimuli.csv", lambda f: f.__setitem__("image", ["../x.exr"] + list(f["image"][1:]))
                ),
            ),
        ),
        r"row 1 column image '\.\./x\.exr'",
    ),
    (
        "distances-image-absolute",
        lambda w, t: _dist(
            w,
            t,
            stimuli=_set_with(
                w,
                t,
                lambda s: _edit_csv(
                    s / "stimuli.csv", lambda f: f.__setitem__("image", ["/etc/x.exr"] + list(f["image"][1:]))
                ),
            ),
        ),
        r"row 1 column image '/etc/x\.exr'",
    ),
    (
        "distances-material-id-escapes",
        lambda w, t: _dist(
            w,
            t,
            stimuli=_set_with(
                w,
                t,
                lambda s: _edit_csv(
                    s / "materials.csv",
                    lambda f: f.__setitem__("material_id", ["../../evil"] + list(f["material_id"][1:])),
                ),
            ),
        ),
        r"materials\.csv row 1 column material_id '\.\./\.\./evil'",
    ),
    (
        "distances-stimulus-id-slash",
        lambda w, t: _dist(
            w,
            t,
            stimuli=_set_with(
                w,
                t,
                lambda s: _edit_csv(
                    s / "stimuli.csv", lambda f: f.__setitem__("stimulus_id", ["a/b"] + list(f["stimulus_id"][1:]))
                ),
            ),
        ),
        r"stimuli\.csv row 1 column stimulus_id 'a/b'",
    ),
    (
        "distances-interrupted-render",
        lambda w, t: _dist(w, t, stimuli=_set_with(w, t, lambda s: (s / ".rendering.json").write_text("{}"))),
        r"render was interrupted",
    ),
    (
        "distances-debias-mixed-set",
        lambda w, t: _dist(w, t, "--debias", stimuli=_set_with(w, t, _hashed_set)),
        r"m003_side\.exr does not match .*stimuli\.csv row 10 \(column image_sha256\)",
    ),
    (
        "distances-no-stimuli-csv",
        lambda w, t: _dist(w, t, stimuli=_set_with(w, t, lambda s: (s / "stimuli.csv").unlink())),
        r"stimuli\.csv not found",
    ),
    (
        "distances-stimuli-no-image-column",
        lambda w, t: _dist(
            w, t, stimuli=_set_with(w, t, lambda s: _edit_csv(s / "stimuli.csv", lambda f: f.drop(columns="image")))
        ),
        r"lacks column\(s\) image",
    ),
    (
        "distances-image-missing",
        lambda w, t: _dist(w, t, stimuli=_set_with(w, t, lambda s: (s / "m004_side.exr").unlink())),
        r"m004_side\.exr not found",
    ),
    (
        "distances-debias-no-noise",
        lambda w, t: _dist(
            w,
            t,
            "--debias",
            stimuli=_set_with(
                w, t, lambda s: _edit_csv(s / "stimuli.csv", lambda f: f.drop(columns="noise_cubic_root"))
            ),
        ),
        r"noise_cubic_root",
    ),
    (
        "distances-unknown-material",
        lambda w, t: _dist(
            w,
            t,
            stimuli=_set_with(
                w,
                t,
                lambda s: _edit_csv(
                    s / "stimuli.csv", lambda f: f.__setitem__("material_id", ["m999"] + list(f["material_id"][1:]))
                ),
            ),
        ),
        r"m999",
    ),
    # study design
    (
        "design-out-is-stimuli",
        lambda w, t: ["study", "design", "--stimuli", w.set, "--out", w.set],
        r"--out .* is also the input --stimuli",
    ),
    (
        "design-hit-size-abc",
        lambda w, t: ["study", "design", "--stimuli", w.set, "--out", t / "s", "--hit-size", "abc"],
        r"'abc'",
    ),
    (
        "design-stimuli-missing",
        lambda w, t: ["study", "design", "--stimuli", t / "none", "--out", t / "s"],
        r"none not found",
    ),
    (
        "design-lighting-unknown",
        lambda w, t: ["study", "design", "--stimuli", w.set, "--out", t / "s", "--lightings", "back"],
        r"'?back'?",
    ),
    (
        "design-materials-unknown",
        lambda w, t: ["study", "design", "--stimuli", w.set, "--out", t / "s", "--material-ids", "m000,m999"],
        r"--material-ids .*m999",
    ),
    (
        "design-count-too-many",
        lambda w, t: ["study", "design", "--stimuli", w.set, "--out", t / "s", "--count", "99"],
        r"--count 99: choose between 3 and",
    ),
    (
        "design-count-and-ids",
        lambda w, t: [
            "study",
            "design",
            "--stimuli",
            w.set,
            "--out",
            t / "s",
            "--count",
            "3",
            "--material-ids",
            "m000,m001,m002",
        ],
        r"not allowed with argument --count",
    ),
    (
        "design-image-display-smooth",
        lambda w, t: ["study", "design", "--stimuli", w.set, "--out", t / "s", "--image-display", "smooth"],
        r"invalid choice: 'smooth'",
    ),
    (
        "design-interrupted-set",
        lambda w, t: [
            "study",
            "design",
            "--stimuli",
            _set_with(w, t, lambda s: (s / ".rendering.json").write_text("{}")),
            "--out",
            t / "s",
        ],
        r"interrupted",
    ),
    # study export
    (
        "export-out-is-study",
        lambda w, t: ["study", "export", "--study", w.study, "--image-url", "https://x/", "--out", w.study],
        r"is also the input --study",
    ),
    (
        "export-study-missing",
        lambda w, t: ["study", "export", "--study", t / "none", "--image-url", "https://x/", "--out", t / "e"],
        r"none not found",
    ),
    (
        "export-no-image-url",
        lambda w, t: ["study", "export", "--study", w.study, "--out", t / "e"],
        r"required: --image-url",
    ),
    (
        "export-format-unknown",
        lambda w, t: [
            "study",
            "export",
            "--study",
            w.study,
            "--format",
            "prolific",
            "--image-url",
            "x",
            "--out",
            t / "e",
        ],
        r"'prolific'",
    ),
    # study export --format jspsych
    (
        "export-jspsych-save-url-without-url",
        lambda w, t: ["study", "export", "--format", "jspsych", "--study", w.study, "--save", "url", "--out", t / "e"],
        r"--save url needs one URL",
    ),
    (
        "export-jspsych-save-unknown",
        lambda w, t: ["study", "export", "--format", "jspsych", "--study", w.study, "--save", "box", "--out", t / "e"],
        r"--save 'box' is unknown",
    ),
    (
        "export-jspsych-bad-completion-code",
        lambda w, t: [
            "study",
            "export",
            "--format",
            "jspsych",
            "--study",
            w.study,
            "--completion-code",
            "a b",
            "--out",
            t / "e",
        ],
        r"completion code 'a b' must be",
    ),
    # study export-data (Psych-DS)
    (
        "export-data-two-sources",
        lambda w, t: ["study", "export-data", "--responses", w.responses, "--trials", t / "t.csv", "--out", t / "ds"],
        r"not allowed with argument",
    ),
    (
        "export-data-db-without-study",
        lambda w, t: ["study", "export-data", "--db", w.responses, "--out", t / "ds"],
        r"--db needs --study",
    ),
    (
        "export-data-responses-missing",
        lambda w, t: ["study", "export-data", "--responses", t / "none.csv", "--out", t / "ds"],
        r"none\.csv",
    ),
    (
        "export-data-out-not-empty",
        lambda w, t: ["study", "export-data", "--responses", w.responses, "--out", w.study],
        r"(not an empty folder|would replace)",
    ),
    (
        "export-data-bad-name",
        lambda w, t: ["study", "export-data", "--responses", w.responses, "--name", "!!!", "--out", t / "ds"],
        r"'!!!' gives an empty Psych-DS label",
    ),
    (
        "export-data-name-300",
        lambda w, t: ["study", "export-data", "--responses", w.responses, "--name", "a" * 300, "--out", t / "ds"],
        r"--name a{20}\.\.\. has 300 letters and digits: use at most 64",
    ),
    (
        "export-data-db-not-sqlite",
        lambda w, t: ["study", "export-data", "--db", w.responses, "--study", w.study, "--out", t / "ds"],
        r"--db .*responses\.csv is not a SQLite database",
    ),
    (
        "export-data-db-editing-log",
        lambda w, t: ["study", "export-data", "--db", _editing_log(t), "--study", w.study, "--out", t / "ds"],
        r"--db .*log\.sqlite is not a 2AFC runner database \(no such table: answers\)",
    ),
    (
        "export-data-db-of-another-study",
        lambda w, t: [
            "study",
            "export-data",
            "--db",
            _runner_db_of_another_study(t),
            "--study",
            w.study,
            "--out",
            t / "ds",
        ],
        r"--db .*runner\.sqlite answers trial 'other-t01' \(1 answers in all\), which the design of --study .* does not have",
    ),
    (
        "export-data-salt-in-dataset",
        lambda w, t: [
            "study",
            "export-data",
            "--responses",
            w.responses,
            "--out",
            t / "ds",
            "--salt-file",
            t / "ds" / "salt",
        ],
        r"--salt-file .* is inside the dataset",
    ),
    (
        # the salt's folder is a link to the dataset: inside it all the same
        "export-data-salt-through-a-link",
        lambda w, t: [
            "study",
            "export-data",
            "--responses",
            w.responses,
            "--out",
            t / "ds",
            "--salt-file",
            _link(t, "private", t / "ds") / "salt",
        ],
        r"--salt-file .* is inside the dataset",
    ),
    # study import
    (
        "import-duplicate-assignment",
        lambda w, t: [
            "study",
            "import",
            "--study",
            w.study,
            "--batch-results",
            _batch_with(w, t, _dup_assignment),
            "--out",
            t / "r.csv",
        ],
        r"AssignmentId '[^']+' appears 2 times \(WorkerId .*SOMEONE_ELSE",
    ),
    (
        "import-jspsych-no-files",
        lambda w, t: ["study", "import", "--format", "jspsych", "--study", w.study, "--out", t / "r.csv"],
        r"give the jsPsych data files",
    ),
    (
        "import-jspsych-file-missing",
        lambda w, t: [
            "study",
            "import",
            "--format",
            "jspsych",
            t / "none.json",
            "--study",
            w.study,
            "--out",
            t / "r.csv",
        ],
        r"none\.json: no such file",
    ),
    (
        "import-files-without-format",
        lambda w, t: ["study", "import", t / "x.json", "--study", w.study, "--out", t / "r.csv"],
        r"need --format jspsych",
    ),
    (
        "import-batch-missing",
        lambda w, t: ["study", "import", "--study", w.study, "--batch-results", t / "none.csv", "--out", t / "r.csv"],
        r"none\.csv not found",
    ),
    (
        "import-batch-unknown-hit",
        lambda w, t: [
            "study",
            "import",
            "--study",
            w.study,
            "--batch-results",
            _batch_with(w, t, _set_cell("Input.hit_id", 0, "H999")),
            "--out",
            t / "r.csv",
        ],
        r"row 1: Input\.hit_id 'H999'",
    ),
    (
        "import-batch-no-worker-column",
        lambda w, t: [
            "study",
            "import",
            "--study",
            w.study,
            "--batch-results",
            _batch_with(w, t, lambda f: f.drop(columns="WorkerId")),
            "--out",
            t / "r.csv",
        ],
        r"WorkerId",
    ),
    (
        "import-out-is-design",
        lambda w, t: [
            "study",
            "import",
            "--study",
            w.study,
            "--batch-results",
            w.batch,
            "--out",
            w.study / "design.csv",
        ],
        r"would replace design\.csv",
    ),
    (
        "import-out-in-study-images",
        lambda w, t: [
            "study",
            "import",
            "--study",
            w.study,
            "--batch-results",
            w.batch,
            "--out",
            w.study / "images" / "m000_front.png",
        ],
        r"--out .*images/m000_front\.png is inside images of the input --study",
    ),
    (
        "import-out-is-batch",
        lambda w, t: ["study", "import", "--study", w.study, "--batch-results", w.batch, "--out", w.batch],
        r"is also the input --batch-results",
    ),
    (
        "import-both-sources",
        lambda w, t: [
            "study",
            "import",
            "--study",
            w.study,
            "--batch-results",
            w.batch,
            "--runner-export",
            w.runner,
            "--out",
            t / "r.csv",
        ],
        r"not allowed with",
    ),
    (
        "import-runner-unknown-trial",
        lambda w, t: [
            "study",
            "import",
            "--study",
            w.study,
            "--runner-export",
            _responses_with(w, t, _set_cell("trial_id", 0, "T_NOPE")),
            "--out",
            t / "r.csv",
        ],
        r"row 1: trial_id 'T_NOPE'",
    ),
    (
        "import-runner-bad-choice",
        lambda w, t: [
            "study",
            "import",
            "--study",
            w.study,
            "--runner-export",
            _responses_with(w, t, _set_cell("choice", 1, "c")),
            "--out",
            t / "r.csv",
        ],
        r"row 2: choice is 'c'",
    ),
    # study filter
    (
        "filter-duplicate-response",
        lambda w, t: [
            "study",
            "filter",
            "--responses",
            _responses_with(w, t, lambda f: pd.concat([f, f.iloc[[3]]], ignore_index=True)),
            "--out",
            t / "kept.csv",
        ],
        r"row \d+: participant '[^']+' answers trial '[^']+' again \(first at row 4\)",
    ),
    (
        "filter-out-is-input",
        lambda w, t: ["study", "filter", "--responses", w.responses, "--out", w.responses],
        r"is also the input --responses",
    ),
    (
        "filter-threshold-abc",
        lambda w, t: ["study", "filter", "--responses", w.responses, "--out", t / "k.csv", "--threshold", "abc"],
        r"invalid float value: 'abc'",
    ),
    (
        "filter-bad-choice",
        lambda w, t: [
            "study",
            "filter",
            "--responses",
            _responses_with(w, t, _set_cell("choice", 2, "left")),
            "--out",
            t / "k.csv",
        ],
        r"row 3: column choice is 'left'",
    ),
    (
        "filter-responses-missing",
        lambda w, t: ["study", "filter", "--responses", t / "none.csv", "--out", t / "k.csv"],
        r"none\.csv not found",
    ),
    # study accuracy
    (
        "accuracy-responses-same-candidates",
        lambda w, t: [
            "study",
            "accuracy",
            "--responses",
            _responses_with(w, t, _same_candidates),
            "--images",
            w.set,
            "--metric",
            "cubic_root",
        ],
        r"responses\.csv row 3: candidate_a and candidate_b are both 'm\d+_\w+' \(trial '\w+'\)",
    ),
    (
        "accuracy-duplicate-response",
        lambda w, t: [
            "study",
            "accuracy",
            "--responses",
            _responses_with(w, t, lambda f: pd.concat([f, f.iloc[[0]]], ignore_index=True)),
            "--images",
            w.set,
            "--metric",
            "cubic_root",
        ],
        r"again \(first at row 1\)",
    ),
    (
        "accuracy-votes-negative",
        lambda w, t: [
            "study",
            "accuracy",
            "--votes",
            _votes_with(w, t, _set_cell("votes_a", 0, "-2")),
            "--images",
            w.set,
            "--metric",
            "cubic_root",
        ],
        r"row 1: column votes_a is '-2'",
    ),
    (
        "accuracy-votes-no-column",
        lambda w, t: [
            "study",
            "accuracy",
            "--votes",
            _votes_with(w, t, lambda f: f.drop(columns="votes_b")),
            "--images",
            w.set,
            "--metric",
            "cubic_root",
        ],
        r"votes_b",
    ),
    (
        "accuracy-metric-unknown",
        lambda w, t: ["study", "accuracy", "--votes", w.votes, "--images", w.set, "--metric", "psnr"],
        r"psnr",
    ),
    (
        "accuracy-both-sources",
        lambda w, t: [
            "study",
            "accuracy",
            "--votes",
            w.votes,
            "--responses",
            w.responses,
            "--images",
            w.set,
            "--metric",
            "cubic_root",
        ],
        r"not allowed with",
    ),
    (
        "accuracy-nan-image",
        lambda w, t: [
            "study",
            "accuracy",
            "--votes",
            w.votes,
            "--images",
            _set_with(w, t, _nan_pixel),
            "--metric",
            "cubic_root",
        ],
        r"m002_front\.exr.*non-finite",
    ),
    (
        "accuracy-images-escape",
        lambda w, t: [
            "study",
            "accuracy",
            "--votes",
            w.votes,
            "--metric",
            "cubic_root",
            "--images",
            _set_with(
                w,
                t,
                lambda s: _edit_csv(
                    s / "stimuli.csv", lambda f: f.__setitem__("image", ["../../x.exr"] + list(f["image"][1:]))
                ),
            ),
        ],
        r"row 1 column image '\.\./\.\./x\.exr'",
    ),
    (
        "accuracy-bootstrap-abc",
        lambda w, t: [
            "study",
            "accuracy",
            "--votes",
            w.votes,
            "--images",
            w.set,
            "--metric",
            "cubic_root",
            "--bootstrap",
            "abc",
        ],
        r"'abc'",
    ),
    # study simulate
    (
        "simulate-out-is-design",
        lambda w, t: ["study", "simulate", "--study", w.study, "--out", w.study / "design.csv"],
        r"would replace design\.csv",
    ),
    (
        "simulate-out-is-study-stimuli",
        lambda w, t: ["study", "simulate", "--study", w.study, "--out", w.study / "stimuli.csv"],
        r"would replace stimuli\.csv",
    ),
    (
        "simulate-out-in-study-images",
        lambda w, t: ["study", "simulate", "--study", w.study, "--out", w.study / "images" / "m000_front.png"],
        r"is inside images of the input --study",
    ),
    (
        "simulate-participants-abc",
        lambda w, t: ["study", "simulate", "--study", w.study, "--participants", "x", "--out", t / "b.csv"],
        r"'x'",
    ),
    (
        "simulate-answer-format",
        lambda w, t: ["study", "simulate", "--study", w.study, "--answer-format", "xml", "--out", t / "b.csv"],
        r"'xml'",
    ),
    (
        "simulate-study-missing",
        lambda w, t: ["study", "simulate", "--study", t / "none", "--out", t / "b.csv"],
        r"none not found",
    ),
    # study table / agreement
    (
        "table-out-is-images",
        lambda w, t: ["study", "table", "--votes", w.votes, "--images", w.set, "--out", w.set],
        r"is also the input --images",
    ),
    (
        "table-bootstrap-abc",
        lambda w, t: [
            "study",
            "table",
            "--votes",
            w.votes,
            "--images",
            w.set,
            "--out",
            t / "tab",
            "--bootstrap",
            "many",
        ],
        r"'many'",
    ),
    (
        "agreement-out-is-votes",
        lambda w, t: ["study", "agreement", "--votes", w.votes, "--out", w.votes],
        r"is also the input --votes",
    ),
    ("agreement-votes-missing", lambda w, t: ["study", "agreement", "--votes", t / "none.csv"], r"none\.csv not found"),
    # study evaluate-matching
    (
        "evaluate-matching-missing",
        lambda w, t: ["study", "evaluate-matching", t / "none", "--format", "tidy", "--metric", "cubic_root"],
        r"none/trials\.csv not found",
    ),
    (
        "evaluate-matching-not-lanza",
        lambda w, t: ["study", "evaluate-matching", t, "--metric", "cubic_root"],
        r"no website_interface/ folder",
    ),
    (
        "evaluate-matching-out-over-trials",
        lambda w, t: [
            "study",
            "evaluate-matching",
            _text(t, "trials.csv", "x\n").parent,
            "--format",
            "tidy",
            "--metric",
            "cubic_root",
            "--out",
            t / "trials.csv",
        ],
        r"would replace trials\.csv",
    ),
    (
        "evaluate-matching-out-in-images",
        lambda w, t: [
            "study",
            "evaluate-matching",
            _tidy(t),
            "--format",
            "tidy",
            "--metric",
            "cubic_root",
            "--out",
            t / "tidy" / "images" / "x.exr",
        ],
        r"--out .*images/x\.exr is inside images of the input --dir",
    ),
    (
        "evaluate-matching-out-is-a-folder",
        lambda w, t: [
            "study",
            "evaluate-matching",
            _tidy(t),
            "--format",
            "tidy",
            "--metric",
            "cubic_root",
            "--out",
            _folder_with(t, "keep.txt", "x"),
        ],
        r"--out .*d is a folder; give a file name",
    ),
    (
        "evaluate-matching-cache-is-a-file",
        lambda w, t: [
            "study",
            "evaluate-matching",
            _tidy(t),
            "--format",
            "tidy",
            "--metric",
            "cubic_root",
            "--cache",
            _text(t, "c.txt", "x"),
        ],
        r"--cache .*c\.txt is a file; give a folder name",
    ),
    (
        "evaluate-matching-candidate-escapes",
        lambda w, t: [
            "study",
            "evaluate-matching",
            _tidy(t, match_image="../x.exr"),
            "--format",
            "tidy",
            "--metric",
            "cubic_root",
        ],
        r"candidates\.csv row 3 column match_image '\.\./x\.exr' must be a relative path inside",
    ),
    (
        "evaluate-matching-candidate-absolute",
        lambda w, t: [
            "study",
            "evaluate-matching",
            _tidy(t, match_image=str(w.set / "m000_front.exr")),
            "--format",
            "tidy",
            "--metric",
            "cubic_root",
        ],
        r"candidates\.csv row 3 column match_image '/.*m000_front\.exr' must be a relative path inside",
    ),
    (
        "evaluate-matching-candidate-other-size",
        lambda w, t: [
            "study",
            "evaluate-matching",
            _other_size_tidy(t),
            "--format",
            "tidy",
            "--metric",
            "cubic_root",
            "--bootstrap",
            "0",
        ],
        r"match image .*b\.exr is 10 x 12 x 3 but its target .*a\.exr is 8 x 8 x 3",
    ),
    (
        "evaluate-matching-downsample-abc",
        lambda w, t: ["study", "evaluate-matching", t, "--metric", "cubic_root", "--downsample", "half"],
        r"'half'",
    ),
    # study matching-from-sessions
    (
        "matching-from-sessions-same-lighting",
        lambda w, t: ["study", "matching-from-sessions", "--trials", w.trials, "--out", t / "m"],
        r"share the lighting.*--target-lighting",
    ),
    (
        "matching-from-sessions-out-over-trials",
        lambda w, t: [
            "study",
            "matching-from-sessions",
            "--trials",
            w.trials,
            "--target-lighting",
            "back",
            "--out",
            w.trials.parent,
        ],
        r"would write over the input --trials",
    ),
    # study import-sessions / export-sessions
    (
        "import-sessions-missing",
        lambda w, t: ["study", "import-sessions", t / "none", "--out", t / "tr.csv"],
        r"none: no lanza2021 session files",
    ),
    (
        "import-sessions-out-in-dir",
        lambda w, t: ["study", "import-sessions", w.sessions, "--out", w.sessions / "notes.txt"],
        r"would replace notes\.txt",
    ),
    (
        "export-sessions-db-missing",
        lambda w, t: ["study", "export-sessions", "--db", t / "none.sqlite", "--out", t / "e"],
        r"none\.sqlite",
    ),
    (
        "export-sessions-out-holds-unrelated-trials",
        lambda w, t: ["study", "export-sessions", "--db", w.batch, "--out", _folder_with(t, "trials.csv", "mine\n")],
        r"--out .*d already holds trials\.csv but no provenance\.json",
    ),
    (
        "export-sessions-out-is-a-set",
        lambda w, t: ["study", "export-sessions", "--db", w.batch, "--out", w.set],
        r"holds the provenance\.json of 'translucency render'",
    ),
    (
        "export-sessions-out-over-db",
        lambda w, t: ["study", "export-sessions", "--db", _text(t, "trials.csv", "x\n"), "--out", t],
        r"would write over the input --db",
    ),
    # analyze user-study
    ("analyze-trials-missing", lambda w, t: ["analyze", "user-study", "--trials", t / "none.csv"], r"none\.csv"),
    (
        "analyze-satisfaction-9",
        lambda w, t: ["analyze", "user-study", "--trials", _trials_with(w, t, _set_cell("satisfaction", 0, "9"))],
        r"satisfaction.*9|9.*satisfaction",
    ),
    (
        "analyze-no-condition-column",
        lambda w, t: ["analyze", "user-study", "--trials", _trials_with(w, t, lambda f: f.drop(columns="condition"))],
        r"condition",
    ),
    (
        "analyze-figure-is-trials",
        lambda w, t: ["analyze", "user-study", "--trials", w.trials, "--figure", w.trials],
        r"--figure .* is also the input --trials",
    ),
    ("analyze-spp-abc", lambda w, t: ["analyze", "user-study", "--trials", w.trials, "--spp", "abc"], r"'abc'"),
    # manifold
    (
        "manifold-build-out-is-stimuli",
        lambda w, t: ["manifold", "build", "--stimuli", w.set, "--out", w.set],
        r"is also the input --stimuli",
    ),
    (
        "manifold-build-distances-in-out",
        lambda w, t: [
            "manifold",
            "build",
            "--stimuli",
            w.set,
            "--distances",
            w.manifold / "distances.csv",
            "--out",
            w.manifold,
        ],
        r"would write over the input --distances",
    ),
    (
        "manifold-build-neighbors-abc",
        lambda w, t: ["manifold", "build", "--stimuli", w.set, "--out", t / "m", "--neighbors", "k"],
        r"'k'",
    ),
    (
        "manifold-build-stimuli-missing",
        lambda w, t: ["manifold", "build", "--stimuli", t / "none", "--out", t / "m"],
        r"none not found",
    ),
    (
        "manifold-build-distances-missing",
        lambda w, t: ["manifold", "build", "--stimuli", w.set, "--distances", t / "d.csv", "--out", t / "m"],
        r"d\.csv",
    ),
    (
        "manifold-build-mixed-set",
        lambda w, t: ["manifold", "build", "--stimuli", _set_with(w, t, _hashed_set), "--out", t / "m"],
        r"m003_side\.exr does not match",
    ),
    (
        "manifold-stability-missing",
        lambda w, t: ["manifold", "stability", "--manifold", t / "none"],
        r"none/provenance\.json not found",
    ),
    ("manifold-compare-missing", lambda w, t: ["manifold", "compare", w.manifold, t / "none"], r"none"),
    (
        "manifold-compare-permutations",
        lambda w, t: ["manifold", "compare", w.manifold, w.manifold, "--permutations", "lots"],
        r"'lots'",
    ),
    ("manifold-grid-size-abc", lambda w, t: ["manifold", "grid", "--manifold", w.manifold, "--size", "abc"], r"'abc'"),
    (
        "manifold-grid-method",
        lambda w, t: ["manifold", "grid", "--manifold", w.manifold, "--size", "3", "--method", "magic"],
        r"'magic'",
    ),
    ("manifold-grid-missing", lambda w, t: ["manifold", "grid", "--manifold", t / "none", "--size", "3"], r"none"),
    (
        "manifold-invert-x-abc",
        lambda w, t: ["manifold", "invert", "--manifold", w.manifold, "--x", "left", "--y", "0"],
        r"'left'",
    ),
    (
        "manifold-invert-missing",
        lambda w, t: ["manifold", "invert", "--manifold", t / "none", "--x", "0", "--y", "0"],
        r"none",
    ),
    # the human space: study embed, manifold compare-human
    ("embed-dims-zero", lambda w, t: _embed(w, t, "--dims", "0"), r"dims=0"),
    ("embed-dims-abc", lambda w, t: _embed(w, t, "--dims", "two"), r"--dims: invalid int value: 'two'"),
    ("embed-method-unknown", lambda w, t: _embed(w, t, "--dims", "2", "--method", "mds"), r"invalid choice: 'mds'"),
    (
        "embed-no-study",
        lambda w, t: ["study", "embed", "--responses", w.responses, "--dims", "2", "--out", t / "e"],
        r"needs --responses CSV and --study DIR",
    ),
    (
        "embed-unknown-stimulus",
        lambda w, t: _embed(
            w,
            t,
            "--dims",
            "2",
            responses=_responses_with(
                w, t, lambda f: f.assign(reference=f["reference"].where(f["is_control"].astype(str) == "True", "zzz"))
            ),
        ),
        r"stimulus 'zzz' \(reference\) is not in the study's stimuli\.csv",
    ),
    ("embed-test-fraction", lambda w, t: _embed(w, t, "--dims", "2", "--test-fraction", "1.5"), r"test fraction 1\.5"),
    ("embed-out-is-study", lambda w, t: _embed(w, t, "--dims", "2", out=w.study), r"--out .*study"),
    ("embed-starts-zero", lambda w, t: _embed(w, t, "--dims", "2", "--starts", "0"), r"0 random starts"),
    (
        "embed-lagunas-test-fraction",
        lambda w, t: [
            "study",
            "embed",
            "--format",
            "lagunas2019",
            _empty_dir(t),
            "--dims",
            "2",
            "--test-fraction",
            "0.3",
            "--out",
            t / "e",
        ],
        r"drop --test-fraction",
    ),
    (
        "embed-lagunas-not-data",
        lambda w, t: ["study", "embed", "--format", "lagunas2019", _empty_dir(t), "--dims", "2", "--out", t / "e"],
        r"is not the lagunas2019 data set",
    ),
    # issue 31: tracebacks (a pandas ValueError, TypeErrors) and answers cut or dropped silently
    (
        "embed-responses-same-candidates",
        lambda w, t: _embed(w, t, "--dims", "2", responses=_responses_with(w, t, _same_candidates)),
        r"row 3: candidate_a and candidate_b are both",
    ),
    ("embed-dims-above-materials", lambda w, t: _embed(w, t, "--dims", "9"), r"dims=9: 6 items span at most 5"),
    *(
        (f"embed-lagunas-{name}", lambda w, t, text=text: _lagunas(t, text), pattern)
        for name, text, pattern in (
            (
                "nan-index",
                '{"answers": [[0, 1, 2], [0, NaN, 2]], "agreement": [[2, 1], [2, 1]]}',
                r"train\.json answers entry 1 is \[0, NaN, 2\]: NaN is not an integer",
            ),
            (
                "string-indices",
                '{"answers": [["0", "1", "2"]], "agreement": [[2, 1]]}',
                r"answers entry 0 is \[\"0\", \"1\", \"2\"\]: \"0\" is not an integer",
            ),
            ("top-level-list", "[[0, 1, 2]]", r"train\.json: expected an object .*, got list"),
            (
                "agreement-fraction",
                '{"answers": [[0, 1, 2]], "agreement": [[1.5, 1]]}',
                r"agreement entry 0 is \[1\.5, 1\]: 1\.5 is not an integer",
            ),
            (
                "answers-longer",
                '{"answers": [[0, 1, 2], [1, 2, 3]], "agreement": [[2, 1]]}',
                r"'answers' has 2 entries but 'agreement' 1",
            ),
            (
                "same-image-twice",
                '{"answers": [[0, 1, 1]], "agreement": [[2, 1]]}',
                r"answers entry 0 is \[0, 1, 1\]: a triplet needs three different images",
            ),
            ("negative-votes", '{"answers": [[0, 1, 2]], "agreement": [[-1, 1]]}', r"vote counts cannot be negative"),
        )
    ),
    # the learned metric: study learn-metric, --metric learned
    (
        "learn-metric-no-study",
        lambda w, t: ["study", "learn-metric", "--responses", w.responses, "--out", t / "l"],
        r"needs --responses CSV and --study DIR",
    ),
    (
        "learn-metric-unknown-stimulus",
        lambda w, t: [
            "study",
            "learn-metric",
            "--responses",
            _responses_with(
                w, t, lambda f: f.assign(reference=f["reference"].where(f["is_control"].astype(str) == "True", "zzz"))
            ),
            "--study",
            w.study,
            "--out",
            t / "l",
        ],
        r"stimulus 'zzz' \(reference\) is not in the study's stimuli\.csv",
    ),
    (
        "learn-metric-too-few-triplets",
        lambda w, t: [
            "study",
            "learn-metric",
            "--responses",
            w.responses,
            "--study",
            w.study,
            "--test-fraction",
            "0.95",
            "--out",
            t / "l",
        ],
        r"only \d+ training triplet\(s\) with an answer; learn-metric needs at least 20",
    ),
    (
        "learn-metric-lagunas-test-fraction",
        lambda w, t: [
            "study",
            "learn-metric",
            "--format",
            "lagunas2019",
            _empty_dir(t),
            "--test-fraction",
            "0.3",
            "--out",
            t / "l",
        ],
        r"drop --test-fraction",
    ),
    (
        "learn-metric-lagunas-not-data",
        lambda w, t: ["study", "learn-metric", "--format", "lagunas2019", _empty_dir(t), "--out", t / "l"],
        r"is not the lagunas2019 data set",
    ),
    (
        "learned-metric-weights-missing",
        lambda w, t: [
            "study",
            "accuracy",
            "--votes",
            w.votes,
            "--images",
            w.set,
            "--metric",
            "learned",
            "--metric-weights",
            t / "none.json",
        ],
        r"learned metric weights .*none\.json not found",
    ),
    (
        "compare-human-missing",
        lambda w, t: ["manifold", "compare-human", "--manifold", w.manifold, "--human", t / "none.csv"],
        r"none\.csv not found",
    ),
    (
        "compare-human-nan",
        lambda w, t: [
            "manifold",
            "compare-human",
            "--manifold",
            w.manifold,
            "--human",
            _text(t, "c.csv", "material_id,x1,x2\nm000,0,0\nm001,nan,1\n"),
        ],
        r"c\.csv row 2: material 'm001' has a non-finite coordinate",
    ),
    (
        "compare-human-no-shared",
        lambda w, t: [
            "manifold",
            "compare-human",
            "--manifold",
            w.manifold,
            "--human",
            _text(t, "c.csv", "material_id,x1,x2\na,0,0\nb,1,0\nc,0,1\n"),
        ],
        r"share 0 material id",
    ),
    # report / demo
    (
        "report-out-is-data",
        lambda w, t: ["report", "--data", w.sessions, "--out", w.sessions],
        r"is also the input --data",
    ),
    (
        "report-out-is-a-set",
        lambda w, t: ["report", "--out", w.set, "--steps", "stimuli"],
        r"--out .*set holds the provenance\.json of 'translucency render'",
    ),
    (
        "report-data-missing",
        lambda w, t: ["report", "--data", t / "nowhere", "--out", t / "r"],
        r"--data .*nowhere not found",
    ),
    ("report-scale-unknown", lambda w, t: ["report", "--scale", "huge", "--out", t / "r"], r"'huge'"),
    (
        "report-count-abc",
        lambda w, t: ["report", "--count", "many", "--out", t / "r"],
        r"--count: invalid int value: 'many'",
    ),
    ("demo-out-is-data", lambda w, t: ["demo", "--data", w.sessions, "--out", w.sessions], r"is also the input --data"),
    # the learned metric's weights are checked before anything renders (issue 34)
    (
        "report-metric-weights-missing",
        lambda w, t: ["report", "--metric-weights", t / "none.json", "--out", t / "r"],
        r"learned metric weights .*none\.json not found",
    ),
    (
        "demo-metric-weights-missing",
        lambda w, t: ["demo", "--metric-weights", t / "none.json", "--out", t / "r"],
        r"learned metric weights .*none\.json not found",
    ),
    (
        "report-metric-weights-not-weights",
        lambda w, t: ["report", "--metric-weights", _text(t, "w.json", '{"format": "other"}'), "--out", t / "r"],
        r"w\.json is not a learned metric's weights file",
    ),
    (
        "report-metric-weights-no-metric-step",
        lambda w, t: ["report", "--steps", "stimuli,manifold", "--metric-weights", _weights(t), "--out", t / "r"],
        r"--metric-weights .*w\.json: none of the steps stimuli,manifold computes image metrics; add metrics",
    ),
    ("reproduce-no-lucy", lambda w, t: ["reproduce", "--data", _empty_dir(t), "--out", t / "r"], r"meshes/lucy.obj"),
    ("reproduce-no-out", lambda w, t: ["reproduce", "--geometry", "sphere"], r"reproduce needs --out DIR"),
    (
        "reproduce-summary-missing",
        lambda w, t: ["reproduce", "--page", t / "p.md", "--summary", t / "none.json"],
        r"no such summary",
    ),
    (
        "reproduce-metric-weights-missing",
        lambda w, t: ["reproduce", "--geometry", "sphere", "--metric-weights", t / "none.json", "--out", t / "r"],
        r"learned metric weights .*none\.json not found",
    ),
    (
        "reproduce-page-metric-weights",
        lambda w, t: ["reproduce", "--page", t / "p.md", "--summary", t / "s.json", "--metric-weights", _weights(t)],
        r"--metric-weights .*w\.json applies to a run, not to --page",
    ),
    (
        "reproduce-readme-without-page",
        lambda w, t: ["reproduce", "--geometry", "sphere", "--out", t / "r", "--readme", t / "README.md"],
        r"--readme .*README\.md goes with --page",
    ),
    (
        "reproduce-readme-without-markers",
        lambda w, t: [
            "reproduce",
            "--page",
            t / "p.md",
            "--summary",
            _kept_summary(),
            "--readme",
            _text(t, "README.md", "# R\n"),
        ],
        r"README\.md must hold the line",
    ),
    (
        "reproduce-known-hires-above-known",
        lambda w, t: ["reproduce", "--geometry", "sphere", "--known", "1", "--known-hires", "2", "--out", t / "r"],
        r"known_hires=2 recovers the first of the known=1 materials again at 512 px: it cannot exceed known",
    ),
    (
        "reproduce-judge-one-seed",
        lambda w, t: ["reproduce", "--geometry", "sphere", "--judge-seeds", "1", "--out", t / "r"],
        r"at least two seeds",
    ),
    # issue 31: a reproduction over a report's folder replaced its index.md and left its index.html
    (
        "reproduce-out-is-a-report",
        lambda w, t: ["reproduce", "--geometry", "sphere", "--out", _run_folder(t, "report")],
        r"--out .*run holds the provenance\.json of 'translucency report'; 'translucency reproduce' would replace",
    ),
    (
        "reproduce-out-is-a-stopped-demo",
        lambda w, t: ["reproduce", "--geometry", "sphere", "--out", _run_folder(t, "demo", finished=False)],
        r"--out .*run holds an unfinished run of 'translucency demo'",
    ),
    (
        "report-out-is-a-reproduction",
        lambda w, t: ["report", "--out", _run_folder(t, "reproduce")],
        r"--out .*run holds the provenance\.json of 'translucency reproduce'",
    ),
    (
        "reproduce-envmap",
        lambda w, t: ["reproduce", "--geometry", "sphere", "--envmap", t / "sky.exr", "--out", t / "r"],
        r"--envmap .*sky\.exr: no such file",
    ),
    # argparse-level errors outside a subcommand
    ("unknown-subcommand", lambda w, t: ["rendr"], r"^translucency: argument COMMAND: invalid choice: 'rendr'"),
    (
        "unknown-option",
        lambda w, t: ["distances", "--stimuli", w.set, "--metric", "cubic_root", "--out", t / "d.csv", "--fast"],
        r"unrecognized arguments: --fast",
    ),
]


def _locks_at(w, t: Path, make) -> list:
    """A writing command whose lock folder (``$TMPDIR/translucency-locks-UID``, TMPDIR being
    ``t.parent / "tmp"`` in the process table) is first given the form ``make(path)``."""
    import os

    make(t.parent / "tmp" / f"translucency-locks-{os.getuid()}")
    return ["study", "design", "--stimuli", w.set, "--out", t / "study"]


def _foreign(path: Path) -> None:
    import os

    if os.getuid() != 0:
        pytest.skip("giving a folder to another user needs root (tests/core/test_output_locks.py checks the owner)")
    path.mkdir(mode=0o700)
    os.chown(path, 65534, 65534)


def _read_only(path: Path) -> None:
    path.mkdir(mode=0o700)
    path.chmod(0o500)


#: issue 31's cases, run as real processes (``python -m translucency``, ``$TMPDIR`` private to the
#: case): those of the table above by name, and a lock folder that is not a private folder.
PROCESS_CASES = [
    *(
        c
        for c in CASES
        if c[0].startswith(("render-envmap-", "embed-lagunas-", "embed-dims-above", "reproduce-out-", "reproduce-env"))
        or c[0]
        in ("report-out-is-a-reproduction", "accuracy-responses-same-candidates", "embed-responses-same-candidates")
    ),
    (
        "lock-folder-is-a-file",
        lambda w, t: _locks_at(w, t, lambda p: p.write_text("x")),
        r"the lock folder .*translucency-locks-\d+ is a file, not a folder: remove it",
    ),
    (
        "lock-folder-dangling-link",
        lambda w, t: _locks_at(w, t, lambda p: p.symlink_to(p.parent / "gone")),
        r"the lock folder .* is a symbolic link to nothing",
    ),
    (
        "lock-folder-read-only",
        lambda w, t: _locks_at(w, t, _read_only),
        r"the lock folder .* is read-only \(mode 0500\)",
    ),
    (
        "lock-folder-mode-0777",
        lambda w, t: _locks_at(w, t, lambda p: p.mkdir(mode=0o700) or p.chmod(0o777)),
        r"the lock folder .* has mode 0777: others may read or write it",
    ),
    (
        "lock-folder-foreign",
        lambda w, t: _locks_at(w, t, _foreign),
        r"the lock folder .* belongs to uid 65534, not to you",
    ),
]


@pytest.mark.parametrize("build, pattern", [c[1:] for c in PROCESS_CASES], ids=[c[0] for c in PROCESS_CASES])
def test_bad_input_as_a_process_is_one_line_exit_1_and_leaves_no_lock(world, tmp_path, build, pattern):
    import os
    import subprocess
    import sys

    case, tmp = tmp_path / "case", tmp_path / "tmp"
    case.mkdir()
    tmp.mkdir()
    argv = [str(a) for a in build(world, case)]
    before = _snapshot(world.root, case)
    env = {**os.environ, "TMPDIR": str(tmp), "PYTHONPATH": str(Path(cli.__file__).parents[2])}
    done = subprocess.run(
        [sys.executable, "-m", "translucency", *argv], capture_output=True, text=True, env=env, timeout=300
    )
    lines = done.stderr.splitlines()
    assert done.returncode == 1, (done.returncode, done.stderr)
    assert len(lines) == 1 and lines[0].startswith("translucency: "), done.stderr
    assert re.search(pattern, lines[0]), lines[0]
    assert _snapshot(world.root, case) == before
    folder = tmp / f"translucency-locks-{os.getuid()}"
    if folder.is_dir() and not folder.is_symlink() and os.access(folder, os.R_OK):
        assert [p.name for p in folder.iterdir()] == []  # the command's lock is gone with it


def _snapshot(*roots: Path) -> dict[str, str]:
    out = {}
    for root in roots:
        for p in sorted(root.rglob("*")):
            if p.is_file():
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.mark.parametrize("build, pattern", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_one_line_exit_1_and_touches_nothing(world, tmp_path, build, pattern):
    case = tmp_path / "case"
    case.mkdir()
    argv = build(world, case)
    before = _snapshot(world.root, case)
    code, out, err = _run(argv)
    lines = err.splitlines()
    assert code == 1, (code, err)
    assert len(lines) == 1 and lines[0].startswith("translucency: "), err
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in err
    assert _snapshot(world.root, case) == before  # no input or earlier output changed, nothing new written


def test_the_table_covers_every_subcommand(world, tmp_path):
    parser = cli.build_parser()
    top = next(a for a in parser._actions if a.dest == "command")
    names = set()
    for name, sub in top.choices.items():
        group = next((a for a in sub._actions if getattr(a, "dest", "") == f"{name}_command"), None)
        names.update([name] if group is None else [f"{name} {child}" for child in group.choices])
    covered = set()
    for i, (_, build, _) in enumerate(CASES):
        case = tmp_path / str(i)
        case.mkdir()
        argv = [str(a) for a in build(world, case)]
        covered.add(" ".join(argv[:2]) if argv[0] in ("study", "manifold", "analyze") else argv[0])
    # serve: its routes and options have their own table in the server tests
    missing = sorted(names - covered - {"serve"})
    assert len(CASES) >= 70 and not missing, missing


def test_json_prints_null_for_nan(world):
    code, out, err = _run(
        [
            "study",
            "accuracy",
            "--votes",
            world.votes,
            "--images",
            world.set,
            "--metric",
            "cubic_root",
            "--bootstrap",
            "0",
            "--json",
        ]
    )
    assert code == 0, err

    def no_constant(name):
        raise ValueError(f"{name} is not JSON")

    result = json.loads(out, parse_constant=no_constant)
    assert result["majority_ci"] == [None, None] and np.isfinite(result["majority"])


class _ClosedPipe:
    """stdout of ``| head -c 600`` after head has exited: the first flush raises."""

    def __init__(self, limit: int = 600) -> None:
        self.limit, self.written = limit, 0

    def write(self, text: str) -> int:
        self.written += len(text)
        if self.written > self.limit:
            raise BrokenPipeError(32, "Broken pipe")
        return len(text)

    def flush(self) -> None:
        if self.written > self.limit:
            raise BrokenPipeError(32, "Broken pipe")

    def fileno(self) -> int:
        raise ValueError("no descriptor")


@pytest.mark.parametrize(
    "argv",
    [
        lambda w: [
            "study",
            "accuracy",
            "--votes",
            w.votes,
            "--images",
            w.set,
            "--metric",
            "cubic_root",
            "--bootstrap",
            "0",
            "--json",
        ],
        lambda w: [
            "study",
            "accuracy",
            "--votes",
            w.votes,
            "--images",
            w.set,
            "--metric",
            "cubic_root",
            "--bootstrap",
            "0",
        ],
        lambda w: ["manifold", "stability", "--manifold", w.manifold, "--json"],
    ],
    ids=["accuracy-json", "accuracy-text", "stability-json"],
)
def test_a_reader_closing_the_pipe_ends_quietly(world, monkeypatch, capsys, argv):
    import sys

    pipe = _ClosedPipe(limit=20)
    monkeypatch.setattr(sys, "stdout", pipe)
    code = cli.main([str(a) for a in argv(world)])
    monkeypatch.undo()
    assert code == 0 and pipe.written > 20
    assert capsys.readouterr().err == ""


def test_a_second_writer_of_one_out_is_refused_while_the_first_runs(world, tmp_path):
    # Two renders into one --out at once raced on .rendering.json (a FileNotFoundError traceback in
    # 1 of 3 tries, issue 24); the second writer is refused with the first's pid instead.
    import os
    import subprocess
    import sys

    out = tmp_path / "set"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            (
                "import time; from translucency._io import output_lock\n"
                f"with output_lock('--out', {str(out)!r}):\n    print('held', flush=True); time.sleep(60)"
            ),
        ],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(Path(cli.__file__).parents[2])},
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        code, _, err = _run(["render", "--cache", world.cache, "--count", "2", "--out", out])
        assert code == 1 and err.count("\n") == 1, err
        assert re.search(rf"--out .*set is being written by another translucency process \(pid {holder.pid}\)", err), (
            err
        )
        assert not out.exists()
    finally:
        holder.kill()
        holder.wait()
    # released when its holder ends (also when killed): the next writer gets it
    from translucency._io import output_lock

    with output_lock("--out", out):
        pass


def test_library_warnings_do_not_precede_the_one_line_error(capsys):
    import warnings

    import numpy as np

    from translucency.errors import StudyError

    def failing(args):
        np.mean(np.array([]))  # NumPy's "Mean of empty slice" RuntimeWarning, from NumPy's own file
        raise StudyError("the one line")

    def succeeding(args):
        np.mean(np.array([]))
        return {"ok": True}

    # the real command tree, with two commands whose handlers warn from NumPy's file
    parser = cli.build_parser()
    top = next(a for a in parser._actions if a.dest == "command")
    cli.add_command(top, "warn-then-fail", failing, "test")
    cli.add_command(top, "warn-then-succeed", succeeding, "test")
    import sys

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        # print warnings on stderr, as the interpreter does outside pytest (which records them)
        warnings.showwarning = lambda m, c, f, n, file=None, line=None: sys.stderr.write(
            warnings.formatwarning(m, c, f, n, line)
        )
        assert cli.main(["warn-then-fail"], parser=parser) == 1
        assert capsys.readouterr().err == "translucency: the one line\n"
        assert cli.main(["warn-then-succeed"], parser=parser) == 0
        assert "RuntimeWarning: Mean of empty slice" in capsys.readouterr().err  # shown once the command succeeded


def test_provenance_records_the_subcommand_and_old_records_are_read(world, tmp_path):
    from translucency._io import provenance_command

    record = json.loads((world.manifold / "provenance.json").read_text())
    assert record["translucency_command"] == "manifold build"
    assert (
        provenance_command({"command": ["/usr/bin/translucency", "study", "export-sessions", "--db", "x"]})
        == "study export-sessions"
    )
    assert provenance_command({"command": ["/x/translucency/__main__.py", "render", "--out", "s"]}) == "render"
    assert provenance_command({"command": ["pytest", "-q"]}) is None
    # the same command may write its folder again; report and demo write one kind of folder
    assert _run(["manifold", "build", "--stimuli", world.set, "--out", tmp_path / "m", "--neighbors", "3"])[0] == 0
    assert _run(["manifold", "build", "--stimuli", world.set, "--out", tmp_path / "m", "--neighbors", "3"])[0] == 0
