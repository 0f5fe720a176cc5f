"""The editor app through FastAPI's TestClient: navigation images, parameters, preview, exports, safety."""

from __future__ import annotations

import io
import os
import time

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from translucency.editor import server as server_module
from translucency.editor import views as views_module
from translucency.editor.server import create_app
from translucency.errors import EditorError, InputFileError
from translucency.images import preview_8bit
from translucency.manifold import load_manifold

TOKEN = "admin-token-for-tests"


@pytest.fixture
def client(synthetic_manifold, fake_renderer):
    app = create_app(manifold_dir=synthetic_manifold, admin_token=TOKEN, renderer=fake_renderer)
    with TestClient(app) as c:
        yield c


def png(response) -> np.ndarray:
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "image/png"
    return np.asarray(Image.open(io.BytesIO(response.content)))


def test_manifold_info(client, synthetic_manifold):
    info = client.get("/api/manifold").json()
    model = load_manifold(synthetic_manifold)
    assert info["lightings"] == ["front", "side", "back"]
    np.testing.assert_allclose(info["hull"], model.hull_vertices)
    assert model.contains(info["start"])
    assert info["parameter_bounds"]["sigma_t"] == [0.01, 10000.0]


def test_field_tiles_follow_the_view_and_hull(client):
    view = dict(lighting="front", x0=-2.0, y0=-2.0, x1=2.0, y1=2.0, cols=8, rows=6, px=8)
    a = png(client.get("/api/field.png", params=view))
    assert a.shape == (6 * 8, 8 * 8, 4)
    assert a[0, 0, 3] == 0  # cell centre (-1.75, 1.67) is outside the hull: transparent
    assert a[24, 32, 3] == 255  # the middle is inside
    zoomed = png(client.get("/api/field.png", params={**view, "x0": -0.5, "x1": 0.5, "y0": -0.5, "y1": 0.5}))
    assert (zoomed[..., 3] == 255).all()  # a view inside the hull is filled
    assert not np.array_equal(a, zoomed)


class ImagesAskedFor:
    """A manifold (:class:`~translucency.editor.views.ManifoldView`) that records the lightings whose
    sample images are asked for: each is one set of thumbnails made."""

    def __init__(self, model):
        self.model, self.asked = model, []

    def images(self, lighting):
        self.asked.append(lighting)
        return self.model.images(lighting)

    def __getattr__(self, name):
        return getattr(self.model, name)


def test_field_thumbnails_are_made_once_per_lighting_and_size(synthetic_manifold):
    # Panning and zooming reuse the samples' thumbnails; only a new lighting or cell size makes new ones.
    model = ImagesAskedFor(load_manifold(synthetic_manifold))
    images = views_module.ManifoldImages(model)
    view = dict(lighting="side", x0=-1.0, y0=-1.0, x1=1.0, y1=1.0, cols=4, rows=4, px=6)
    for shift in (0.0, 0.1, 0.2):
        images.field(**{**view, "x0": -1.0 + shift, "x1": 1.0 + shift})
    images.field(**{**view, "px": 10})
    images.field(**{**view, "lighting": "back"})
    assert model.asked == ["side", "side", "back"]  # (side, 6), (side, 10), (back, 6)


def test_field_cell_is_the_thumbnail_of_eq3(synthetic_manifold):
    # Blending the samples' thumbnails with the model's weights must equal the thumbnail of the
    # full-size Eq. 3 image (both operations are linear).
    model = load_manifold(synthetic_manifold)
    tile = np.asarray(Image.open(io.BytesIO(server_module.field_png(model, "side", -0.6, -0.6, 0.6, 0.6, 2, 2, 8))))
    for (r, q), centre in {(0, 0): (-0.3, 0.3), (1, 1): (0.3, -0.3)}.items():
        expected = preview_8bit(views_module._resize(model.image_at(np.array(centre), "side"), 8))
        cell = tile[r * 8 : (r + 1) * 8, q * 8 : (q + 1) * 8, :3]
        np.testing.assert_allclose(cell.astype(int), expected.astype(int), atol=1)


def test_inset_is_eq3_at_the_point_and_changes_with_lighting(client, synthetic_manifold):
    model = load_manifold(synthetic_manifold)
    xy = (0.2, -0.1)
    a = png(client.get("/api/image.png", params=dict(lighting="side", x=xy[0], y=xy[1], size=24)))
    expected = preview_8bit(model.image_at(np.array(xy), "side"))
    np.testing.assert_allclose(a[..., :3].astype(int), expected.astype(int), atol=1)
    b = png(client.get("/api/image.png", params=dict(lighting="back", x=xy[0], y=xy[1], size=24)))
    assert np.abs(a.astype(int) - b.astype(int)).max() > 10
    right = png(client.get("/api/image.png", params=dict(lighting="side", x=0.6, y=-0.1, size=24)))
    assert right.mean() > a.mean()  # the synthetic manifold brightens to the right


def test_parameters_at_point(client, synthetic_manifold):
    model = load_manifold(synthetic_manifold)
    body = client.get("/api/params", params=dict(x=0.1, y=0.3)).json()
    assert body["params"] == model.parameters_at(np.array([0.1, 0.3])).to_dict()


@pytest.mark.parametrize(
    "params, message",
    [
        (dict(x=5, y=0), "outside the manifold's hull"),
        (dict(x="abc", y=0), "not a number"),
        (dict(x="nan", y=0), "not finite"),
        (dict(y=0), "not a number"),
    ],
)
def test_bad_points_are_4xx(client, params, message):
    r = client.get("/api/params", params=params)
    assert r.status_code == 422 and message in r.json()["detail"]


@pytest.mark.parametrize(
    "params, message",
    [
        (dict(lighting="moon", x0=0, y0=0, x1=1, y1=1), "lighting='moon'"),
        (dict(lighting="front", x0=1, y0=0, x1=0, y1=1), "x1 > x0"),
        (dict(lighting="front", x0=0, y0=0, x1=1, y1=1, cols=1000), "cols=1000"),
        (dict(lighting="front", x0=0, y0=0, x1=1, y1=1, px=4096), "px=4096"),
    ],
)
def test_bad_views_are_4xx(client, params, message):
    r = client.get("/api/field.png", params=params)
    assert r.status_code == 422 and message in r.json()["detail"]


def test_preview_progresses_and_restarts(client):
    g1 = client.post("/api/preview", json=dict(client="tab-1", lighting="front", x=0.0, y=0.0)).json()["generation"]
    deadline = time.monotonic() + 10
    while True:
        r = client.get("/api/preview.png", params=dict(client="tab-1", generation=g1, wait=1))
        if r.headers.get("X-Preview-Done") == "1" or time.monotonic() > deadline:
            break
    assert r.status_code == 200 and int(r.headers["X-Preview-Spp"]) == 64
    first = png(r)
    params = dict(roughness=0.1, sigma_t=3.0, albedo=0.1, g=0.0)
    g2 = client.post("/api/preview", json=dict(client="tab-1", lighting="front", params=params)).json()["generation"]
    assert g2 > g1
    r = client.get("/api/preview.png", params=dict(client="tab-1", generation=g2, after=0, wait=2))
    assert int(r.headers["X-Preview-Generation"]) == g2
    assert png(r).mean() < first.mean()  # lower albedo: darker (fake renderer)


@pytest.mark.parametrize(
    "body, message",
    [
        (
            dict(client="tab-1", lighting="front", params=dict(roughness=0.9, sigma_t=1, albedo=0.5, g=0)),
            "roughness=0.9",
        ),
        (
            dict(client="tab-1", lighting="front", params=dict(roughness=0.1, sigma_t=1, albedo=0.5)),
            "missing parameter",
        ),
        (dict(client="x", lighting="front", x=0, y=0), "client"),
        (dict(client="tab-1", lighting="front", x=9, y=0), "outside"),
    ],
)
def test_bad_preview_requests_are_4xx(client, body, message):
    r = client.post("/api/preview", json=body)
    assert r.status_code == 422 and message in r.json()["detail"]


def test_preview_of_unknown_client_is_404(client):
    assert client.get("/api/preview.png", params=dict(client="nobody")).status_code == 404


def test_exports(client):
    q = dict(roughness=0.16, sigma_t=40.0, albedo=0.9, g=0.2)
    j = client.get("/api/export/json", params={**q, "x": 0.1, "y": 0.2})
    assert j.json()["manifold_point"] == [0.1, 0.2] and "attachment" in j.headers["content-disposition"]
    assert "roughdielectric" in client.get("/api/export/mitsuba.xml", params=q).text
    assert client.get("/api/export/mitsuba.json", params=q).json()["interior"]["phase"]["g"] == 0.2
    assert client.get("/api/export/blender.json", params=q).json()["nodes"]["Glass BSDF"]["inputs"][
        "Roughness"
    ] == pytest.approx(0.4)
    assert "import bpy" in client.get("/api/export/blender.py", params=q).text
    bad = client.get("/api/export/json", params={**q, "sigma_t": 1e6})
    assert bad.status_code == 422 and "sigma_t" in bad.json()["detail"]
    assert client.get("/api/export/obj", params=q).status_code == 404


def test_pages_and_static_files(client):
    page = client.get("/")
    assert page.status_code == 200 and "/static/app.js" in page.text and '"interface": "manifold"' in page.text
    assert '"interface": "sliders"' in client.get("/sliders").text
    # Everything the page loads is local: no http(s) URL in the page or its script and style.
    for path in ("/", "/static/app.js", "/static/style.css"):
        text = client.get(path).text
        assert "http://" not in text and "https://" not in text, path
    assert client.get("/static/app.js").headers["content-type"].startswith("text/javascript")


@pytest.mark.parametrize(
    "path",
    [
        "/static/../server.py",
        "/static/%2e%2e/server.py",
        "/static/..%2fserver.py",
        "/static/%2e%2e%2f%2e%2e%2fpyproject.toml",
        "/static//etc/passwd",
        "/static/nope.js",
    ],
)
def test_static_cannot_leave_its_folder(client, path):
    r = client.get(path)
    assert r.status_code == 404 and "create_app" not in r.text and "[project]" not in r.text


def test_static_symlink_escape_is_refused(tmp_path):
    # the /static route serves static_file(name) of the editor's folder; here a folder with a link out of it
    static = tmp_path / "static"
    static.mkdir()
    (static / "ok.css").write_text("body{}")
    secret = tmp_path / "secret.txt"
    secret.write_text("secret")
    os.symlink(secret, static / "link.css")
    assert views_module.static_file("ok.css", folder=static).status_code == 200
    assert views_module.static_file("link.css", folder=static).status_code == 404


def test_study_routes_absent_in_editor_mode(client):
    assert client.post("/api/study/join", json={}).status_code == 404
    assert client.get("/admin", params={"token": TOKEN}).status_code == 404


def test_create_app_errors(synthetic_manifold, tmp_path):
    with pytest.raises(EditorError, match="exactly one"):
        create_app(admin_token=TOKEN)
    with pytest.raises(EditorError, match="at least 8"):
        create_app(manifold_dir=synthetic_manifold, admin_token="short")
    with pytest.raises(InputFileError, match="manifold folder .*missing not found"):
        create_app(manifold_dir=tmp_path / "missing", admin_token=TOKEN)


def test_field_covers_the_hull_to_its_edges(tmp_path):
    # A wide 5:1 hull in a view fitted to it: every pixel inside the hull is drawn (cells cut by
    # the hull edge included, showing the nearest hull point's thumbnail), every pixel outside is not.
    from editor_helpers import write_synthetic_manifold

    model = load_manifold(write_synthetic_manifold(tmp_path, aspect=5.0))
    x0, y0, x1, y1 = model.bounds
    w, h = (x1 - x0) * 1.06, (y1 - y0) * 1.06 * 4  # the editor's canvas is 640 x 160 for this hull
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    cols, rows, px = 16, 4, 40
    tile = np.asarray(
        Image.open(
            io.BytesIO(
                server_module.field_png(model, "side", cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2, cols, rows, px)
            )
        )
    )
    xs = cx - w / 2 + (np.arange(cols * px) + 0.5) * w / (cols * px)
    ys = cy + h / 2 - (np.arange(rows * px) + 0.5) * h / (rows * px)
    inside = model.contains_many(np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)).reshape(rows * px, cols * px)
    assert inside.mean() > 0.15  # the hull fills a fair part of the fitted view
    np.testing.assert_array_equal(tile[..., 3] == 255, inside)
    # a cell whose centre is outside but which the hull crosses is drawn: not black where inside
    centres_inside = model.contains_many(np.array([(x, y) for y in ys[px // 2 :: px] for x in xs[px // 2 :: px]]))
    cut = [
        (r, q)
        for r in range(rows)
        for q in range(cols)
        if not centres_inside[r * cols + q] and inside[r * px : (r + 1) * px, q * px : (q + 1) * px].any()
    ]
    assert cut, "the test needs a cell cut by the hull edge"
    r, q = cut[0]
    cell = tile[r * px : (r + 1) * px, q * px : (q + 1) * px]
    assert cell[..., :3][cell[..., 3] == 255].max() > 0


def test_the_manifold_model_is_what_the_editor_needs(synthetic_manifold):
    model = load_manifold(synthetic_manifold)
    assert isinstance(model, views_module.ManifoldView)

    class NoHull:  # a model that cannot clamp a point onto its hull is not one
        coords = model.coords
        hull_vertices = model.hull_vertices
        lightings = model.lightings
        contains, contains_many, weights = model.contains, model.contains_many, model.weights
        images, image_at, parameters_at = model.images, model.image_at, model.parameters_at

    assert not isinstance(NoHull(), views_module.ManifoldView)
    NoHull.clamp = model.clamp
    assert isinstance(NoHull(), views_module.ManifoldView)


def test_settings_are_frozen(client):
    from dataclasses import FrozenInstanceError

    settings = client.app.state.editor
    with pytest.raises(FrozenInstanceError):
        settings.geometry = "sphere"
    assert settings.study_service is None and settings.log is None


def test_offered_lightings_come_from_the_lighting_registry(monkeypatch):
    from translucency.stimuli import lighting

    assert server_module.offered_lightings(["back", "envmap", "front", "side"]) == ("back", "front", "side")
    monkeypatch.setitem(lighting.LIGHTINGS, "top", (0.0, 90.0))  # a new rig is offered without editing the editor
    assert server_module.offered_lightings(["top", "envmap"]) == ("top",)
    assert server_module.offered_lightings(["envmap"]) == ("envmap",)  # no rig: everything the model has
