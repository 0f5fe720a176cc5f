"""The progressive preview worker: accumulation, spp schedule, cancellation of stale renders."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from translucency.editor.preview import PreviewWorker
from translucency.errors import EditorError
from translucency.stimuli.materials import Material

A = Material(0.1, 1.0, 0.5, 0.0)
B = Material(0.2, 5.0, 0.9, 0.3)


def constant_render(calls):
    def render(material, lighting, spp, seed):
        calls.append((material, lighting, spp, seed))
        # The value encodes the seed so the accumulated mean can be checked exactly.
        return np.full((4, 4, 3), float(seed), np.float32)

    return render


def wait_done(worker, client, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        frame = worker.wait(client, after_spp=0, timeout=0.2)
        if frame is not None and frame.done:
            return frame
    raise AssertionError("preview did not finish")


def test_spp_schedule_and_sample_weighted_mean():
    calls = []
    worker = PreviewWorker(constant_render(calls), first_spp=4, max_spp=64).start()
    try:
        worker.request("c1", A, "front")
        frame = wait_done(worker, "c1")
    finally:
        worker.close()
    spps = [c[2] for c in calls]
    assert spps == [4, 4, 8, 16, 32]  # totals 4, 8, 16, 32, 64
    assert [c[3] for c in calls] == [0, 1, 2, 3, 4]  # increasing seeds
    expected = sum(s * seed for s, seed in zip(spps, range(5))) / 64.0
    assert frame.spp == 64 and frame.done
    np.testing.assert_allclose(frame.image, expected, rtol=1e-6)


def test_same_request_keeps_progress_new_request_gets_new_generation():
    calls = []
    worker = PreviewWorker(constant_render(calls), first_spp=2, max_spp=4).start()
    try:
        g1 = worker.request("c1", A, "front")
        wait_done(worker, "c1")
        assert worker.request("c1", A, "front") == g1
        g2 = worker.request("c1", A, "side")
        assert g2 > g1
        assert wait_done(worker, "c1").generation == g2
    finally:
        worker.close()


def test_moving_selection_cancels_the_stale_render():
    started, release = threading.Event(), threading.Event()
    seen = []

    def render(material, lighting, spp, seed):
        seen.append(material)
        if material == A:
            started.set()
            release.wait(5)
        return np.full((2, 2, 3), material.albedo, np.float32)

    worker = PreviewWorker(render, first_spp=1, max_spp=2).start()
    try:
        worker.request("c1", A, "front")
        assert started.wait(5)
        g2 = worker.request("c1", B, "front")  # the selection moved while A renders
        release.set()
        frame = wait_done(worker, "c1")
    finally:
        worker.close()
    assert frame.generation == g2
    np.testing.assert_allclose(frame.image, B.albedo)
    assert worker.dropped_batches == 1
    assert seen.count(A) == 1  # A was never continued


def test_render_failure_is_reported_not_fatal():
    def render(material, lighting, spp, seed):
        if material == A:
            raise RuntimeError("boom")
        return np.zeros((2, 2, 3), np.float32)

    worker = PreviewWorker(render, first_spp=1, max_spp=1).start()
    try:
        worker.request("bad", A, "front")
        assert "boom" in wait_done(worker, "bad").error
        worker.request("good", B, "front")
        assert wait_done(worker, "good").error is None
    finally:
        worker.close()


def test_bad_spp_schedule():
    with pytest.raises(EditorError, match="first_spp"):
        PreviewWorker(lambda *a: None, first_spp=8, max_spp=4)


def test_mitsuba_preview_renders_the_stimulus_sets_scene(tmp_path):
    """The preview of a manifold whose set was rendered with GGX at medium scale 0.25 renders GGX at
    0.25 (it rendered build_scene's Beckmann at scale 1 before); without a set, the defaults."""
    from translucency._io import write_provenance
    from translucency.editor.preview import mitsuba_preview_renderer

    seen = []

    def fake_render(scene, *, spp, seed, variant=None):
        obj = scene["obj"]
        seen.append(
            (
                obj["bsdf"]["distribution"],
                obj["interior"].get("scale", 1.0),
                spp,
                seed,
                scene["sensor"]["film"]["width"],
                scene["sensor"]["film"]["height"],
            )
        )
        return np.zeros((12, 16, 3), np.float32)

    write_provenance(
        tmp_path, config={"distribution": "ggx", "geometry": {"spec": "sphere", "thickness_match": {"scale": 0.25}}}
    )
    material = Material(0.1, 10.0, 0.5, 0.0)
    options = {"width": 16, "height": 12, "render_image": fake_render}
    render = mitsuba_preview_renderer("sphere", **options, stimuli=tmp_path)
    assert render(material, "front", 4, 1).shape == (12, 16, 3)
    mitsuba_preview_renderer("sphere", **options)(material, "front", 8, 2)
    # another geometry than the set's: the set's distribution, but not its thickness-matched scale
    mitsuba_preview_renderer("cube", **options, stimuli=tmp_path)(material, "front", 2, 3)
    assert seen == [("ggx", 0.25, 4, 1, 16, 12), ("beckmann", 1.0, 8, 2, 16, 12), ("ggx", 1.0, 2, 3, 16, 12)]


@pytest.mark.parametrize("threads", [1, 2])
def test_threads_render_clients_at_once_and_one_clients_batches_in_order(threads):
    """threads=N: up to N clients' batches in flight together; one client's never overlap, and its
    accumulated image is the same as with one thread."""
    lock = threading.Lock()
    in_flight: dict[str, int] = {}
    most = {"all": 0, "per_client": 0}
    calls = []

    def render(material, lighting, spp, seed):
        with lock:
            in_flight[lighting] = in_flight.get(lighting, 0) + 1
            most["all"] = max(most["all"], sum(in_flight.values()))
            most["per_client"] = max(most["per_client"], in_flight[lighting])
            calls.append((lighting, seed))
        time.sleep(0.05)  # long enough that a second thread, if there is one, starts meanwhile
        with lock:
            in_flight[lighting] -= 1
        return np.full((4, 4, 3), float(seed), np.float32)

    worker = PreviewWorker(render, first_spp=4, max_spp=64, threads=threads).start()
    try:
        for client in ("c1", "c2", "c3"):
            worker.request(client, A, client)  # the lighting names the client in the fake render
        frames = [wait_done(worker, c, timeout=20) for c in ("c1", "c2", "c3")]
    finally:
        worker.close()
    assert most["all"] == threads
    assert most["per_client"] == 1
    for client in ("c1", "c2", "c3"):
        assert [seed for lighting, seed in calls if lighting == client] == [0, 1, 2, 3, 4]
    expected = sum(s * seed for s, seed in zip([4, 4, 8, 16, 32], range(5))) / 64.0
    for frame in frames:
        np.testing.assert_allclose(frame.image, expected, rtol=1e-6)


def test_bad_thread_count():
    with pytest.raises(EditorError, match="threads"):
        PreviewWorker(lambda *a: None, threads=0)


# -- denoising (issue 35) -----------------------------------------------------------------------


def test_frames_show_the_denoised_mean_while_the_raw_mean_refines_underneath():
    calls, denoised = [], []

    def denoise(image):
        denoised.append(float(image.mean()))
        return np.full_like(image, -1.0)  # unmistakable: never a mean of renders

    worker = PreviewWorker(constant_render(calls), first_spp=4, max_spp=64, denoise=denoise).start()
    try:
        worker.request("c1", A, "front")
        frame = wait_done(worker, "c1")
    finally:
        worker.close()
    expected = sum(s * seed for s, seed in zip([4, 4, 8, 16, 32], range(5))) / 64.0
    np.testing.assert_allclose(frame.raw, expected, rtol=1e-6)  # the batches' mean, not of denoised frames
    np.testing.assert_allclose(frame.image, -1.0)
    # each batch's new raw mean was denoised, the last one being the 64-spp mean
    assert len(denoised) == 5 and denoised[-1] == pytest.approx(expected)


def test_without_pyoidn_the_preview_is_raw_with_one_warning():
    from translucency.editor.preview import oidn_preview_denoiser
    from translucency.errors import RenderError

    def missing():
        raise RenderError("denoising needs Intel Open Image Denoise: run 'pip install pyoidn'")

    with pytest.warns(UserWarning, match="not denoised.*pip install pyoidn") as caught:
        denoise = oidn_preview_denoiser(load=missing)
    assert denoise is None and len(caught) == 1
    calls = []
    worker = PreviewWorker(constant_render(calls), first_spp=2, max_spp=4, denoise=denoise).start()
    try:
        worker.request("c1", A, "front")
        frame = wait_done(worker, "c1")
    finally:
        worker.close()
    assert frame.error is None and frame.image is frame.raw
    np.testing.assert_allclose(frame.image, 0.5)  # seeds 0 and 1, 2 spp each


def test_a_failing_denoiser_warns_once_and_the_frames_stay_raw():
    def broken(image):
        raise RuntimeError("no OIDN device")

    calls = []
    worker = PreviewWorker(constant_render(calls), first_spp=4, max_spp=64, denoise=broken)
    with pytest.warns(UserWarning, match="no OIDN device") as caught:
        worker.start()
        try:
            worker.request("c1", A, "front")
            frame = wait_done(worker, "c1")
        finally:
            worker.close()
    assert len(caught) == 1 and worker.denoise is None
    assert frame.error is None and frame.spp == 64
    np.testing.assert_allclose(frame.image, frame.raw)


def test_preview_scenes_are_box_filtered_and_the_stimuli_keep_the_default():
    from translucency.editor.preview import PREVIEW_RFILTER, preview_material_renderer
    from translucency.stimuli.material_renderer import MaterialRenderer
    from translucency.stimuli.scene import DEFAULT_RFILTER

    preview = preview_material_renderer("sphere", width=16, height=16).scene(A, "front", spp=4)
    stimuli = MaterialRenderer("sphere", resolution=16, spp=4).scene(A, "front")
    assert PREVIEW_RFILTER == "box" and preview["sensor"]["film"]["rfilter"] == {"type": "box"}
    assert DEFAULT_RFILTER == "gaussian" and stimuli["sensor"]["film"]["rfilter"] == {"type": "gaussian"}
    # nothing else differs
    preview["sensor"]["film"].pop("rfilter"), stimuli["sensor"]["film"].pop("rfilter")
    assert repr(preview) == repr(stimuli)


@pytest.mark.slow
def test_a_denoised_box_filtered_frame_is_closer_to_the_reference_than_the_raw_frame(tmp_path):
    """32 px sphere, 4 spp, front and back, against a 512-spp reference (cube-root distance).
    Measured here: the denoised frame's error is 0.31 (front) and 0.42 (back) of the raw one's
    (docs/editor.md has the 128 px benchmark); the test asks for below 0.8."""
    pytest.importorskip("pyoidn")
    from translucency.editor.preview import oidn_preview_denoiser, preview_material_renderer
    from translucency.metrics.cubic_root import cubic_root_distance

    renderer = preview_material_renderer("sphere", width=32, height=32)
    denoise = oidn_preview_denoiser()
    assert denoise is not None
    for lighting in ("front", "back"):
        reference = np.mean([renderer.render(B, lighting, spp=256, seed=100 + k) for k in range(2)], axis=0)
        worker = PreviewWorker(
            lambda m, l, spp, seed: renderer.render(m, l, spp=spp, seed=seed), first_spp=4, max_spp=4, denoise=denoise
        ).start()
        try:
            worker.request("c1", B, lighting)
            frame = wait_done(worker, "c1", timeout=60)
        finally:
            worker.close()
        raw_error = cubic_root_distance(frame.raw, reference)
        denoised_error = cubic_root_distance(frame.image, reference)
        if not denoised_error < 0.8 * raw_error:
            from translucency.images import write_exr

            write_exr(tmp_path / f"denoised-{lighting}.exr", frame.image)
            write_exr(tmp_path / f"raw-{lighting}.exr", frame.raw)
        assert denoised_error < 0.8 * raw_error, (lighting, raw_error, denoised_error)
