"""Off-screen videos: real frames, the robot where its pose projects, decodable H.264 MP4s."""

from __future__ import annotations

import numpy as np
import pytest

from rcnav.analysis.cli import main

pytestmark = pytest.mark.slow      # not in the fast subset (-m 'not slow')


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    d = tmp_path_factory.mktemp("render")
    for seed in (0, 1):
        assert main(["generate", "--world", "maze64", "--steps", "2000", "--seed", str(seed), "--chunk-steps",
                     "1000", "--out", str(d / f"maze64_seed{seed}.zarr"), "--quiet"]) == 0
    assert main(["train", "--data", str(d / "maze64_seed0.zarr"), "--task", "location", "--seeds", "1",
                 "--neurons", "8", "--folds", "2", "--readout", "paper", "--out", str(d / "train"),
                 "--quiet"]) == 0       # 20 samples: too few for the nested selection's sub-blocks
    return d


def test_frames_show_the_robot_where_its_pose_projects(stores):
    from rcnav.analysis.render import RenderConfig, Replay

    replay = Replay(stores / "maze64_seed0.zarr", RenderConfig(view="top", rays=False), stores / "train")
    try:
        for k in (0, 150, 399):
            frame = replay.frame(k)
            assert frame.shape == (480, 640, 3) and frame.std() > 20          # not blank
            row = replay.frames[k][0]
            x, y, _ = replay.data["pose"][row]
            px, py = replay.project(np.array([[x, y, replay.spec.robot.radius]]))[0].round().astype(int)
            patch = frame[py - 1:py + 2, px - 1:px + 2].astype(float)
            assert patch.mean() < 90, (k, px, py, patch.mean())              # the dark shell
            floor = frame[py - 40:py + 40, px - 40:px + 40].astype(float)
            assert floor.mean() > patch.mean() + 40
        # with rays: the front ray (it hits a wall: blue) crosses the floor just ahead of the robot
        rays = Replay(stores / "maze64_seed0.zarr", RenderConfig(view="top"))
        heading = replay.data["pose"][row][2]
        ahead = np.array([[x + 0.16 * np.cos(heading), y + 0.16 * np.sin(heading), replay.spec.robot.radius]])
        with_rays = rays.frame(k)
        qx, qy = rays.project(ahead)[0].round().astype(int)
        ray_pixels = with_rays[qy - 2:qy + 3, qx - 2:qx + 3].reshape(-1, 3).astype(int)
        assert (ray_pixels[:, 2] > ray_pixels[:, 0] + 60).any(), ray_pixels
        rays.close()
        both = Replay(stores / "maze64_seed0.zarr", RenderConfig(view="both"))
        assert both.frame(10).shape == (480, 1280, 3)
        both.close()
    finally:
        replay.close()


def test_video_decodes_with_the_expected_frames(stores, capsys):
    import imageio_ffmpeg

    out = stores / "one.mp4"
    assert main(["render", "--data", str(stores / "maze64_seed0.zarr"), "--predictions", str(stores / "train"),
                 "--out", str(out), "--stride", "10", "--stop", "1500", "--quiet"]) == 0
    assert "150 frames, h264" in capsys.readouterr().out
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    assert tuple(meta["size"]) == (640, 480) and "h264" in meta["codec"]
    frames = list(reader)
    assert len(frames) == 150


def test_batch_renders_every_store(stores, capsys):
    out = stores / "videos"
    assert main(["render", "--data", str(stores / "maze64_seed0.zarr"), str(stores / "maze64_seed1.zarr"),
                 "--out", str(out), "--stride", "50", "--width", "320", "--height", "240", "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["maze64_seed0.mp4", "maze64_seed1.mp4"]


def test_bad_input(stores, tmp_path, capsys, monkeypatch):
    np.savez(tmp_path / "a.npz", inputs=np.ones((10, 3), np.float32), event=np.zeros(10, int))
    assert main(["import", str(tmp_path / "a.npz"), "--out", str(tmp_path / "a.zarr")]) == 0
    capsys.readouterr()
    assert main(["render", "--data", str(tmp_path / "a.zarr"), "--out", str(tmp_path / "a.mp4")]) == 2
    assert "has no poses" in capsys.readouterr().err
    assert main(["render", "--data", str(stores / "maze64_seed0.zarr"), "--width", "333",
                 "--out", str(tmp_path / "b.mp4")]) == 2
    assert "width = 333" in capsys.readouterr().err
    assert not (tmp_path / "b.mp4").exists()

    import ctypes.util

    from rcnav.analysis.render import RenderError, select_gl
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
    with pytest.raises(RenderError, match="libosmesa6"):
        select_gl()


def test_top_view_composite_equals_a_full_render(stores):
    """The top view draws its moving layer over a background rendered once, by depth: the
    pixels must be those of rendering the whole scene each frame."""
    from rcnav.analysis.render import CAPTION_BAND, RenderConfig, Replay

    replay = Replay(stores / "maze64_seed0.zarr", RenderConfig(view="top", rays=False))
    try:
        for k in (0, 200, 399):
            fast = replay.frame(k)[CAPTION_BAND:]            # the view below the caption band
            row, step, sample = replay.frames[k]
            pose = replay._set_state(row)
            replay.view.update_scene(replay.mj, replay._camera("top", pose), replay.option)
            full = replay.view.render().astype(int)
            differs = np.abs(fast.astype(int) - full).max(axis=-1) > 40
            # the location numbers are OpenCV overlays of the video frame only
            pix = replay.project_view(np.c_[replay.points, np.full(len(replay.points), 0.002)]).astype(int)
            for x, y in pix:
                differs[y - 14:y, x:x + 22] = False
            assert differs.mean() < 1e-4, (k, differs.mean(), np.argwhere(differs)[:10])
            x, y, _ = replay.data["pose"][row]
            px, py = replay.project_view(np.array([[x, y, replay.spec.robot.radius]]))[0].round().astype(int)
            assert not differs[py - 8:py + 9, px - 8:px + 9].any()        # the robot itself
    finally:
        replay.close()


def test_follow_view_with_the_floor_last_equals_a_full_render(stores):
    """The follow view adds the floor after everything else (the depth test then skips its
    hidden pixels): the pixels must be those of rendering the whole scene in model order."""
    from rcnav.analysis.render import CAPTION_BAND, RenderConfig, Replay

    replay = Replay(stores / "maze64_seed0.zarr", RenderConfig(view="follow", rays=False))
    try:
        for k in (0, 200, 399):
            fast = replay.frame(k)[CAPTION_BAND:].astype(int)
            pose = replay._set_state(replay.frames[k][0])
            replay.view.update_scene(replay.mj, replay._camera("follow", pose), replay.option)
            full = replay.view.render().astype(int)
            assert full.std() > 20                                    # a real view
            differs = np.abs(fast - full).max(axis=-1) > 40
            assert differs.mean() < 1e-4, (k, differs.mean(), np.argwhere(differs)[:10])
    finally:
        replay.close()


@pytest.mark.parametrize("view", ["top", "follow", "both"])
def test_event_outputs_are_drawn_as_bars_in_every_view(stores, tmp_path, view):
    """An event detector's predictions: its outputs drawn as bars at the bottom of each view."""
    from rcnav.analysis.render import CAPTION_BAND, RenderConfig, Replay

    plain = Replay(stores / "maze64_seed0.zarr", RenderConfig(view=view))
    samples = len(plain.data) // plain.factor
    outputs = np.tile(np.array([[1.0, -0.5, 0.8, -1.0]], np.float32), (samples, 1))
    np.savez(tmp_path / "predictions.npz", predicted=np.ones(samples, np.int64), outputs=outputs,
             task="events", classes=np.zeros(samples, np.int64))
    bars = Replay(stores / "maze64_seed0.zarr", RenderConfig(view=view), tmp_path)
    try:
        a, b = plain.frame(10).astype(int), bars.frame(10).astype(int)
        h, w = plain.view.height, plain.config.width
        for v in range(a.shape[1] // w):                  # each view's bottom strip, where the bars are
            strip = (slice(CAPTION_BAND + h - 90, CAPTION_BAND + h), slice(v * w, v * w + 130))
            assert (np.abs(a[strip] - b[strip]).max(axis=-1) > 40).mean() > 0.05
        assert np.array_equal(a[CAPTION_BAND:CAPTION_BAND + 100], b[CAPTION_BAND:CAPTION_BAND + 100])
    finally:
        plain.close()
        bars.close()


def test_yuv420_is_bt601_limited_range_with_averaged_chroma():
    """The encoder's input against a float64 NumPy conversion: Y per pixel, Cb and Cr of each
    2 x 2 block's mean colour (within one level: the block mean is rounded to 8 bits first)."""
    from rcnav.analysis.render import Yuv420

    rgb = np.random.default_rng(0).integers(0, 256, (48, 64, 3), np.uint8)
    rgb[:16] = (200, 30, 30)                                          # flat regions too
    out = Yuv420(48, 64)(rgb).astype(float)
    assert out.shape == (72, 64)
    r, g, b = np.moveaxis(rgb.astype(float), -1, 0)
    y = 16 + (65.481 * r + 128.553 * g + 24.966 * b) / 255
    assert np.abs(out[:48] - y).max() <= 1
    r, g, b = np.moveaxis(rgb.astype(float).reshape(24, 2, 32, 2, 3).mean(axis=(1, 3)), -1, 0)
    cb = 128 + (-37.797 * r - 74.203 * g + 112.0 * b) / 255
    cr = 128 + (112.0 * r - 93.786 * g - 18.214 * b) / 255
    assert np.abs(out[48:60].reshape(24, 32) - cb).max() <= 1
    assert np.abs(out[60:].reshape(24, 32) - cr).max() <= 1


@pytest.mark.parametrize("view", ["top", "follow", "both"])
def test_captions_are_drawn_once_in_a_band_above_the_world(stores, view):
    """Every caption of every view: the band of a rendered frame equals its caption drawn once
    on the band's background (no second text under it, e.g. a thick outline that OpenCV spaces
    wider than the text), and the world is drawn below the band only."""
    from rcnav.analysis.render import CAPTION_BAND, RenderConfig, Replay, caption_band

    replay = Replay(stores / "maze64_seed0.zarr", RenderConfig(view=view), stores / "train")
    try:
        width = replay.config.width
        for k in (0, 77, 399):
            frame = replay.frame(k)
            lines = replay.caption(replay.frames[k])
            assert len(lines) == 2 and lines[1].startswith("location: true ")
            expected = caption_band(lines, width)
            for v in range(frame.shape[1] // width):          # each view of the frame
                band = frame[:CAPTION_BAND, v * width:(v + 1) * width]
                np.testing.assert_array_equal(band, expected)
                assert (band != expected[0, 0]).any(axis=-1).mean() > 0.02      # the text is there
            other = caption_band([lines[0], lines[1] + "x"], width)
            assert (other != expected).any()                  # a different caption is a different band
            assert frame[CAPTION_BAND:].std() > 20            # the world, below
    finally:
        replay.close()
