"""The editing study's render-based error (``translucency.studies.editing.render_error``)."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi.testclient import TestClient

from _editing_helpers import PARAMS, TOKEN, joined
from editor_helpers import TWO_TARGETS, write_study_config
from translucency.editor.server import create_app
from translucency.studies.editing import export_sessions
from translucency.studies.trials import read_trials


@pytest.mark.slow
def test_rendered_error_is_zero_for_the_target_and_grows_away_from_it(tmp_path, synthetic_manifold):
    """The error column renders the final parameters like the target (same scene, spp, seed), so
    submitting the target's own parameters gives 0 (up to float rounding of the reused Mitsuba scene)
    and other parameters a positive error."""
    path = write_study_config(tmp_path / "s", synthetic_manifold, extra_targets=TWO_TARGETS)
    db = tmp_path / "log.sqlite"
    app = create_app(user_study_config=path, db_path=db, admin_token=TOKEN, warm_up=False)
    targets = {
        "jade": dict(roughness=0.1, sigma_t=20.0, albedo=0.9, g=0.3),
        "milk": dict(roughness=0.3, sigma_t=200.0, albedo=0.99, g=0.0),
    }
    with TestClient(app) as c:
        state = joined(c)
        while state["stage"] != "done":
            if state["stage"] == "break":
                state = c.post("/api/study/continue", json={}).json()
                continue
            t = state["trial"]
            exact = t["phase"] == "main" and t["condition"] == "manifold"
            params = (
                targets.get(t["target_id"], PARAMS) if exact else dict(roughness=0.5, sigma_t=0.05, albedo=0.1, g=-0.5)
            )
            c.post("/api/study/submit", json={"seq": t["seq"], "params": params})
            state = c.post("/api/study/rate", json={"seq": t["seq"], "satisfaction": 4}).json()["state"]
    from translucency.studies.editing import rendered_error

    export_sessions(db, tmp_path / "out", error=rendered_error())
    trials = read_trials(tmp_path / "out" / "trials.csv")
    exact = trials[trials["condition"] == "manifold"]["error"]
    other = trials[trials["condition"] == "sliders"]["error"]
    assert (exact < 1e-6).all(), exact.tolist()
    assert (other > 0.01).all(), other.tolist()


def test_rendered_error_renders_each_target_reference_once():
    """Trials sharing a (target, lighting) reuse one reference render: one render per distinct
    final material plus one per reference, not two per trial."""
    from translucency.studies.editing import rendered_error

    calls = []

    def fake_render_image(scene, *, spp, seed, variant=None):
        albedo = scene["obj"]["interior"]["albedo"]
        calls.append(albedo)
        return np.full((8, 8, 3), albedo, np.float32)

    jade = dict(roughness=0.1, sigma_t=20.0, albedo=0.9, g=0.3)
    config = {
        "geometry": "sphere",
        "width": 8,
        "height": 8,
        "spp": 1,
        "target_images": {},
        "targets": [{"id": "jade", "material": jade, "geometry": None}],
    }
    error = rendered_error(render_image=fake_render_image)
    rows = [{"target_id": "jade", "lighting": "side", **jade, "albedo": a} for a in (0.9, 0.5, 0.2)]
    values = [error(row, config) for row in rows]
    assert values[0] == pytest.approx(0.0, abs=1e-9) and 0 < values[1] < values[2]
    # one render per distinct (material, lighting): the reference, and each final that differs
    # from it (the first trial's final is the target itself, served from the renderer's memory)
    assert calls == [0.9, 0.5, 0.2], calls
    assert error({"target_id": "jade", "lighting": "back", **jade}, config) == pytest.approx(0.0, abs=1e-9)
    assert calls == [0.9, 0.5, 0.2, 0.9]  # a new lighting is a new reference (and here the final too)


def test_rendered_error_renders_the_logged_scene_options_of_its_geometry():
    from translucency.studies.editing import rendered_error

    seen = []

    def fake_render_image(scene, *, spp, seed, variant=None):
        seen.append((scene["obj"]["bsdf"]["distribution"], scene["obj"]["interior"].get("scale", 1.0)))
        return np.full((8, 8, 3), 0.5, np.float32)

    jade = dict(roughness=0.1, sigma_t=20.0, albedo=0.9, g=0.3)
    config = {
        "geometry": "sphere",
        "width": 8,
        "height": 8,
        "spp": 1,
        "target_images": {},
        "scene_options": {"sphere": {"distribution": "ggx", "medium_scale": 0.25}},
        "targets": [
            {"id": "jade", "material": jade, "geometry": None},
            {"id": "box", "material": jade, "geometry": "cube"},
        ],
    }
    error = rendered_error(render_image=fake_render_image)
    error({"target_id": "jade", "lighting": "side", **jade, "albedo": 0.5}, config)
    assert set(seen) == {("ggx", 0.25)}
    seen.clear()
    error({"target_id": "box", "lighting": "side", **jade, "albedo": 0.5}, config)  # no options for the cube
    assert set(seen) == {("beckmann", 1.0)}
