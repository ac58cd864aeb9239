"""The viewer's live panel (wtrace.app.viewer): the 2D panel follows the 3-D pane's camera through
LiveRenderer's worker thread (throttled, latest request wins), every frame equal to trace() from that
camera; ``h`` goes back to the scene camera; ``--screenshot --camera``. Off-screen, small images."""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np
import pytest

import wtrace
from wtrace.accel.device import scene_bvh
from wtrace.app import viewer as vw

W, H = 32, 24


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    vw.add_arguments(parser)
    return parser.parse_args(list(argv))


def _trace_ids(scene, cam) -> np.ndarray:
    o, d = cam.rays(W, H)
    return wtrace.trace(scene_bvh(scene), o, d).triangle.reshape(H, W)


@pytest.fixture
def window():
    win = vw.Viewer("bunny", W, H, "hilbert", "all", threads=1)
    p = win.plotter(off_screen=True)
    p.render()
    yield win
    win.close()


def _panel(win) -> np.ndarray:
    img = win._plotter.screenshot(None, return_img=True)[..., :3]
    return img[:, win.window_size()[0] // 2:].copy()


def _click(win, x: int, y: int) -> None:
    ren = win._plotter.renderers[1]
    ren.SetWorldPoint(*vw.pixel_to_world(x, y, H), 0.0, 1.0)
    ren.WorldToDisplay()
    dx, dy, _ = ren.GetDisplayPoint()
    it = win._plotter.iren.interactor
    it.SetEventPosition(int(round(dx)), int(round(dy)))
    it.InvokeEvent("LeftButtonPressEvent")
    it.InvokeEvent("LeftButtonReleaseEvent")


def test_a_scripted_orbit_moves_the_panel_and_picks_follow(window) -> None:
    st = window.state
    scene = st.scene
    assert not window.live.busy and st.camera == scene.camera  # setting up asks for nothing
    before = _panel(window)
    it = window._plotter.iren.interactor  # a left drag (orbit) and a wheel step (zoom) in the 3-D pane
    it.SetEventPosition(60, 60)
    it.InvokeEvent("LeftButtonPressEvent")
    for k in range(1, 6):
        it.SetEventPosition(60 + 8 * k, 60 + 3 * k)
        it.InvokeEvent("MouseMoveEvent")
    it.InvokeEvent("LeftButtonReleaseEvent")
    it.InvokeEvent("MouseWheelForwardEvent")
    assert st.picked is None  # a drag in the 3-D pane picks nothing
    assert window.live.wait_idle(60)
    assert window.poll()
    cam = vw.camera_of_view(*window._view_pose())
    assert st.camera == cam != scene.camera
    np.testing.assert_array_equal(st.result.triangle, _trace_ids(scene, cam))  # the frame is trace() from there
    np.testing.assert_array_equal(st.coherence.triangle, st.result.triangle)
    window._render()
    assert not np.array_equal(_panel(window), before)
    title = st.panel_title()
    assert "opt all" in title and " ms" in title and "view camera" in title
    assert st.frame_seconds > 0

    hits = np.argwhere(st.result.triangle >= 0)
    y, x = (int(v) for v in hits[len(hits) // 2])
    _click(window, x, y)
    info = st.picked
    assert (info.x, info.y) == (x, y)
    o, d = cam.pixel_ray(x, y, W, H)
    np.testing.assert_array_equal(info.origin, o)
    np.testing.assert_array_equal(info.direction, d)
    assert info.triangle == int(wtrace.trace(scene_bvh(scene), o[None], d[None]).triangle[0]) == st.result.triangle[y, x]

    window.on_key("h")  # back to the scene camera, panel included
    assert window.live.wait_idle(60) and window.poll()
    assert st.camera == scene.camera and "view camera" not in st.panel_title()
    np.testing.assert_array_equal(st.result.triangle, _trace_ids(scene, scene.camera))
    assert st.picked.triangle == st.result.triangle[y, x]  # the pick is refreshed for the new view


def test_latest_request_wins_throttled_and_the_window_stays_responsive(window) -> None:
    st, live = window.state, window.live
    live.interval = 0.2
    gate, starts = threading.Event(), []
    render = st.render_frame

    def gated(request):
        starts.append(time.perf_counter())
        assert gate.wait(60)
        return render(request)

    st.render_frame = gated  # the real render, held at its start until the test lets it go
    cam3d = window._plotter.renderers[0].camera
    cam3d.Azimuth(5.0)
    deadline = time.time() + 30
    while not starts and time.time() < deadline:
        time.sleep(0.005)
    assert len(starts) == 1 and live.busy
    for _ in range(7):  # more drags while the frame renders: each replaces the one waiting
        cam3d.Azimuth(5.0)
    t0 = time.perf_counter()
    window.on_key("n")  # the event thread is free: keys and picks work while the frame renders
    _click(window, 3, 4)
    assert time.perf_counter() - t0 < 5 and st.panel == "coherence" and (st.picked.x, st.picked.y) == (3, 4)
    assert live.busy and len(starts) == 1
    gate.set()
    assert live.wait_idle(60)
    assert len(starts) == 2 and live.rendered == 2  # the first drag and the last, nothing between
    assert starts[1] - starts[0] >= 0.2
    assert window.poll()
    final = vw.camera_of_view(*window._view_pose())
    assert st.camera == final
    np.testing.assert_array_equal(st.result.triangle, _trace_ids(st.scene, final))


def test_a_frame_overtaken_by_a_key_is_dropped(window) -> None:
    st = window.state
    window._plotter.renderers[0].camera.Azimuth(30.0)
    assert window.live.wait_idle(60)
    window.on_key("F1")  # pet off: re-rendered now, from the scene camera
    renders = st.renders
    assert not window.poll()  # the live frame had the old switches
    assert st.renders == renders and "pet" not in st.optimizations and st.camera == st.scene.camera


def test_live_renderer_survives_a_failed_frame() -> None:
    calls = []

    def render(request):
        calls.append(request)
        if request == "bad":
            raise RuntimeError("boom")
        return request

    live = vw.LiveRenderer(render, interval=0.0)
    try:
        live.request("bad")
        assert live.wait_idle(10) and live.take() is None and "boom" in live.error
        live.request("good")
        assert live.wait_idle(10) and live.take() == "good" and live.error is None
        assert live.rendered == 2 and calls == ["bad", "good"]
    finally:
        live.close()
    with pytest.raises(TypeError, match="render"):
        vw.LiveRenderer(None)
    with pytest.raises(ValueError, match="interval"):
        vw.LiveRenderer(render, interval=-1)


def test_state_camera_and_screenshot_camera(tmp_path, monkeypatch, capsys) -> None:
    import wtrace.output.gl as gl
    from wtrace.output import viz

    scene = wtrace.load_scene("bunny")
    cam = vw.parse_camera("0.3,0.2,0.45,-0.01,0.095,0,0,1,0", scene.camera.fov)
    assert cam == wtrace.Camera((0.3, 0.2, 0.45), (-0.01, 0.095, 0.0), (0.0, 1.0, 0.0), scene.camera.fov)
    assert vw.parse_camera("1,2,3,0,0,0").up == (0.0, 1.0, 0.0)
    st = vw.ViewerState(scene, W, H, camera=cam, threads=1)
    np.testing.assert_array_equal(st.result.triangle, _trace_ids(scene, cam))
    assert st.pick(5, 5).origin.tolist() == list(np.float32(cam.eye))

    monkeypatch.setattr(gl, "has_display", lambda: False)
    shots = {}
    for name, extra in (("scene", []), ("moved", ["--camera=0.3,0.2,0.45,-0.01,0.095,0,0,1,0"])):
        out = tmp_path / f"{name}.png"
        assert vw.run(_args("bunny", "--size", str(W), str(H), *extra, "--screenshot", str(out))) == 0
        shots[name] = viz.read_png(out)[..., :3]
    half = shots["scene"].shape[1] // 2
    assert not np.array_equal(shots["scene"][:, half:], shots["moved"][:, half:])  # the panel moved
    capsys.readouterr()
    for bad, message in (("1,2,3", "9 numbers"), ("1,2,3,1,2,3", "eye and target must differ"),
                         ("a,b,c,d,e,f", "takes numbers")):
        assert vw.run(_args("bunny", "--size", "8", f"--camera={bad}", "--screenshot", str(tmp_path / "x.png"))) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1
    with pytest.raises(TypeError, match="camera"):
        vw.ViewerState(scene, 8, camera="front")


def test_recording_the_panel_cameras_as_a_path(window, tmp_path, monkeypatch, capsys) -> None:
    st = window.state
    st.record_to = tmp_path / "rec.toml"
    window.on_key("k")
    assert "recording 1 frames" in st.status()
    cam3d = window._plotter.renderers[0].camera
    seen = [st.camera]
    for _ in range(3):
        cam3d.Azimuth(10.0)
        assert window.live.wait_idle(60) and window.poll()
        seen.append(st.camera)
    window.on_key("k")  # stop: written
    assert st.recording is None
    path = wtrace.CameraPath.load(tmp_path / "rec.toml")
    assert list(path) == seen and len(set(seen)) == 4
    r = wtrace.frame_coherence_map(st.scene, path, W, H)  # the recorded path replays: the panel's own frames
    np.testing.assert_array_equal(r.triangle[-1], st.result.triangle)

    import wtrace.output.gl as gl

    monkeypatch.setattr(gl, "has_display", lambda: False)
    out = tmp_path / "one.json"
    assert vw.run(_args("bunny", "--size", "8", "--record", str(out), "--screenshot", str(tmp_path / "s.png"))) == 0
    assert list(wtrace.CameraPath.load(out)) == [st.scene.camera]
    capsys.readouterr()
    assert vw.run(_args("bunny", "--size", "8", "--record", str(tmp_path / "p.txt"), "--screenshot", str(tmp_path / "s.png"))) == 2
    assert ".toml, .json" in capsys.readouterr().err
