"""Off-screen trajectory videos (``rcnav render``): a recorded trajectory replayed from its
poses and obstacle states, rendered with MuJoCo through OSMesa (EGL as a fallback).

Each frame shows a top-down camera and/or a camera following the robot, under a caption
band (world, step, time, sample; with predictions, the true and predicted class) that
covers nothing of the world; the 17 rays
(cast again from the pose, coloured by the class of what they hit); the location
points with their numbers; with predictions (``rcnav train`` writes
``predictions.npz``), the predicted location (green when right, red when wrong) and
the event detector's outputs, drawn with OpenCV. Videos are H.264 MP4 (yuv420p,
through imageio-ffmpeg's ffmpeg) that browsers play; OpenCV's ``mp4v`` is the fallback.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from rcnav.kinds import View, one_of, values

from .offscreen import OffscreenView, RenderError, select_gl


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    width: int = 640
    height: int = 480
    view: View = "top"           # "top", "follow" or "both" (side by side)
    fps: int = 30
    stride: int = 5              # control steps per frame (full-rate data); 1 sample per frame otherwise
    start: int = 0               # first control step
    stop: int | None = None      # last control step (exclusive)
    rays: bool = True            # draw the 17 rays

    def validate(self) -> "RenderConfig":
        if self.view not in values(View):
            raise RenderError(f"view = {self.view!r}: must be {one_of(View)}")
        for name, low in (("width", 16), ("height", CAPTION_BAND + 16)):  # H.264 with yuv420p needs even sizes
            v = getattr(self, name)
            if not (low <= v <= 4096 and v % 2 == 0):
                raise RenderError(f"{name} = {v}: must be even and in [{low}, 4096]")
        if not 1 <= self.fps <= 240:
            raise RenderError(f"fps = {self.fps}: must be in [1, 240]")
        if self.stride < 1:
            raise RenderError(f"stride = {self.stride}: must be >= 1")
        if self.start < 0 or (self.stop is not None and self.stop <= self.start):
            raise RenderError(f"time range {self.start}:{self.stop}: must be 0 <= start < stop")
        return self


CAPTION_BAND = 40          # pixels above each view for the caption's two lines
CAPTION_BACKGROUND = (40, 40, 40)


def caption_band(lines: list[str], width: int) -> np.ndarray:
    """The band drawn above a view: ``lines`` (at most two) in light text on a dark band,
    each drawn once (RGB, CAPTION_BAND x width x 3)."""
    import cv2
    band = np.empty((CAPTION_BAND, width, 3), np.uint8)
    band[:] = CAPTION_BACKGROUND
    for k, text in enumerate(lines[:2]):
        cv2.putText(band, text, (8, 15 + 17 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (240, 240, 240), 1, cv2.LINE_AA)
    return band


# the rays' colours by the class they hit: nothing, wall, obstacle, target
CLASS_RGBA = {c: np.array([*rgb, 255], np.float32) / 255 for c, rgb in
              {0: (150, 150, 150), 1: (50, 89, 217), 2: (217, 64, 51), 3: (242, 217, 26)}.items()}
_ZEROS, _IDENTITY = np.zeros(3), np.eye(3).ravel()        # mjv_initGeom's size, pos; mat of lines and markers


class Replay:
    """The frames of one store."""

    def __init__(self, store: str | Path, config: RenderConfig, predictions: str | Path | None = None):
        select_gl()
        import mujoco

        from rcnav.mjcf import constants as C
        from rcnav.sim.backend_c import RayCaster
        from rcnav.sim.params import host_params
        from rcnav.sim.dataset import open_dataset, store_world
        from rcnav.sim.world import make_world

        self.config = config.validate()
        self.store = Path(store)
        full = open_dataset(store, "full") if _has_group(store, "full") else None
        data = full or open_dataset(store)
        if "pose" not in data.arrays:
            raise RenderError(f"store {str(store)!r}: has no poses to replay (an imported store?)")
        self.factor = int(data.attrs.get("resample_factor", 1))
        self.full = full is not None
        self.data = data
        try:
            spec = store_world(data)             # the store's own copy of its world
        except KeyError as exc:
            raise RenderError(str(exc).strip("'\"")) from None
        self.world = make_world(spec)
        self.spec = self.world.spec
        self.model = self.world.model
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, config.width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, config.height)
        # box faces as one quad each, not 4 x 4: the world's lights are directional, so the
        # subdivision lights nothing differently (a few edge pixels in 10^5 differ), and the
        # walls' vertices are a fifth of the follow view's cost (the replay's model only)
        self.model.vis.quality.numquads = 1
        self.mj = mujoco.MjData(self.model)
        self.rays = RayCaster(self.world)
        self.ray_params = host_params(self.world.params)       # for step.ray_frame, as the C backend
        self.view = OffscreenView(self.model, config.width, config.height - CAPTION_BAND)
        # everything; the follow view's two parts (everything but the floor, then the floor,
        # added last: `_draw`); the static part (the top view's background, rendered once) and
        # the moving part (the top view's per-frame layer)
        above_floor = (C.GROUP_WALL, C.GROUP_OBSTACLE, C.GROUP_TARGET, C.GROUP_ROBOT)
        self.option = _option(C, (C.GROUP_FLOOR, *above_floor), markers=True)
        self.follow_option = _option(C, above_floor, markers=True)
        self.floor_option = _option(C, (C.GROUP_FLOOR,), markers=False)
        self.perturb = mujoco.MjvPerturb()
        self.static_option = _option(C, (C.GROUP_FLOOR, C.GROUP_WALL), markers=True)
        self.moving_option = _option(C, (C.GROUP_OBSTACLE, C.GROUP_TARGET, C.GROUP_ROBOT), markers=False)
        self.background = self._composite = None
        self.C = C
        self.points = np.asarray(self.spec.location_points, np.float64).reshape(-1, 2)
        self.predicted = self.outputs = None
        if predictions is not None:
            path = Path(predictions)
            path = path / "predictions.npz" if path.is_dir() else path
            if not path.exists():
                raise RenderError(f"--predictions {str(predictions)!r}: no predictions.npz (rcnav train writes it)")
            with np.load(path) as f:
                self.predicted, self.outputs, self.task = f["predicted"], f["outputs"], str(f["task"])
                self.truth = f["classes"]
            samples = len(data) // self.factor if self.full else len(data)
            if len(self.predicted) != samples:
                raise RenderError(f"--predictions {str(path)!r}: {len(self.predicted)} samples; the store "
                                  f"{str(store)!r} has {samples} (predictions of another store, or of several "
                                  "trained together: `rcnav predict` writes one file per store)")
        # frames: (row of the arrays, control step, resampled sample)
        total = len(data) * (1 if self.full else self.factor)
        stop = total if config.stop is None else min(config.stop, total)
        if self.full:
            self.frames = [(t, t, t // self.factor) for t in range(config.start, stop, config.stride)]
        else:               # resampled data only: one frame per sample (block-mean poses)
            self.frames = [(i, i * self.factor, i) for i in range(-(-config.start // self.factor),
                                                                  stop // self.factor)]
        if not self.frames:
            raise RenderError(f"time range {config.start}:{config.stop}: no frames in {total} steps")

    def _set_state(self, row: int) -> np.ndarray:
        import mujoco
        ids, arrays = self.world.ids, self.data.arrays
        pose = arrays["pose"][row]
        self.mj.qpos[ids.qpos_adr] = pose
        if len(ids.obstacle_mocap) and "obstacles" in arrays:
            obs = arrays["obstacles"][row]
            z = np.where(obs[:, 2] > 0.5, self.C.OBSTACLE_HALF_HEIGHT, self.C.HIDDEN_Z)
            self.mj.mocap_pos[ids.obstacle_mocap] = np.c_[obs[:, :2], z]
        if len(ids.target_mocap) and "targets" in arrays:
            visible = arrays["targets"][row] > 0.5
            xy = np.asarray(self.spec.target_points, np.float64).reshape(-1, 2)
            z = np.where(visible, self.spec.targets.half_size, self.C.HIDDEN_Z)
            self.mj.mocap_pos[ids.target_mocap] = np.c_[xy, z]
        mujoco.mj_kinematics(self.model, self.mj)
        return pose

    def _camera(self, view: str, pose):
        import mujoco
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        w, h = self.spec.size
        if view == "top":
            cam.lookat[:] = (w / 2, h / 2, 0.0)
            aspect = self.view.width / self.view.height
            fovy = np.radians(self.model.vis.global_.fovy)
            extent = max(h, w / aspect) * 1.08
            cam.distance = extent / 2 / np.tan(fovy / 2)
            cam.elevation, cam.azimuth = -90.0, 90.0
        else:
            cam.lookat[:] = (pose[0], pose[1], 0.1)
            cam.distance, cam.elevation, cam.azimuth = 1.6, -40.0, float(np.degrees(pose[2]))
        return cam

    def _add_line(self, a, b, rgba, width=2.0):
        import mujoco
        scn = self.view.scene
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, _ZEROS, _ZEROS, _IDENTITY, rgba)
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
        scn.ngeom += 1

    def _add_marker(self, xy, rgba, size=0.06):
        import mujoco
        scn = self.view.scene
        if scn.ngeom >= scn.maxgeom:
            return
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_CYLINDER, np.array([size, size, 0.01]),
                            np.array([xy[0], xy[1], 0.02]), _IDENTITY, np.asarray(rgba, np.float32))
        scn.ngeom += 1

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixel (x, y) of world points (N, 3) in a frame of one view, as the last rendered view
        shows them (below the caption band; with ``view="both"`` the follow view's x is offset
        by ``width``)."""
        return self.project_view(points) + (0.0, CAPTION_BAND)

    def project_view(self, points: np.ndarray) -> np.ndarray:
        """Pixel (x, y) of world points (N, 3) in the last rendered view's own image."""
        cam = self.view.scene.camera[0]
        pos, fwd, up = np.array(cam.pos), np.array(cam.forward), np.array(cam.up)
        right = np.cross(fwd, up)
        v = np.asarray(points, np.float64) - pos
        z = v @ fwd
        x, y = (v @ right) * cam.frustum_near / z, (v @ up) * cam.frustum_near / z
        w, h = self.view.width, self.view.height
        half = cam.frustum_width or (cam.frustum_top - cam.frustum_bottom) / 2 * w / h
        left, width = cam.frustum_center - half, 2 * half     # frustum_width 0: from the aspect ratio
        px = (x - left) / width * w
        py = (cam.frustum_top - y) / (cam.frustum_top - cam.frustum_bottom) * h
        return np.stack([px, py], axis=-1)

    def _top_background(self, pose):
        """The top view's static part (floor, walls, location markers and numbers) and its depth,
        rendered once: the camera does not move and nothing in it does."""
        import cv2
        if self.background is None:
            self.view.update_scene(self.mj, self._camera("top", pose), self.static_option)
            rgb, depth = self.view.render(depth=True)
            rgb, depth = rgb.copy(), depth.copy()
            if len(self.points):
                pix = self.project_view(np.c_[self.points, np.full(len(self.points), 0.002)])
                for i, (x, y) in enumerate(pix):
                    cv2.putText(rgb, str(i), (int(x) + 4, int(y) - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.3,
                                (20, 90, 20), 1, cv2.LINE_AA)
            self.background = rgb, depth
        return self.background

    def _sense(self, row: int):
        """The pose of a row (set into the MuJoCo state) and its rays cast again: origin,
        directions, length drawn and class hit (0: nothing within range)."""
        from rcnav.sim.step import ray_frame
        pose = self._set_state(row)
        origin, directions = ray_frame(np, self.ray_params, pose)
        dist, geom = self.rays.cast(self.mj, origin, directions)
        reach = np.where(geom >= 0, dist, self.spec.robot.radius + self.spec.sensors.range)
        classes = np.where(geom >= 0, self.world.ids.geom_class[np.maximum(geom, 0)], 0)
        return pose, origin, directions, reach, classes

    def _draw(self, view: str, frame: tuple[int, int, int], sensed, out: np.ndarray) -> None:
        """Draws one view of one frame into ``out`` (the view's pixels of the video frame). The
        top view is the static background with the moving layer (robot, obstacles, targets,
        rays, predicted location) rendered over it where that layer is nearer the camera
        (MuJoCo's depth buffer): the same pixels as rendering everything, at the cost of the
        few moving geoms only."""
        import cv2
        import mujoco
        _, _, sample = frame
        pose, origin, directions, reach, classes = sensed
        if view == "top":
            background, background_depth = self._top_background(pose)
        self.view.update_scene(self.mj, self._camera(view, pose),
                               self.moving_option if view == "top" else self.follow_option)
        for direction, d, c in zip(directions, reach, classes) if self.config.rays else ():
            self._add_line(origin, origin + d * direction, CLASS_RGBA.get(int(c), CLASS_RGBA[0]))
        if self.predicted is not None and sample < len(self.predicted) and self.task == "location" and len(self.points):
            p = int(self.predicted[sample])
            right = p == int(self.truth[sample])
            self._add_marker(self.points[p], (0.1, 0.8, 0.1, 0.9) if right else (0.9, 0.1, 0.1, 0.9))
        if view == "top":
            rgb, depth = self.view.render(depth=True)
            nearer = (depth > background_depth).view(np.uint8)        # larger depth is nearer
            if self._composite is None:
                self._composite = np.empty_like(background)
            image = self._composite
            image[:] = background
            cv2.copyTo(rgb, nearer, image)
        else:
            # the floor last: the depth test then skips its pixels behind walls, robot and
            # rays (the same image; a third less rasterisation, the textured floor being most
            # of the follow view's pixels and the dearest to shade)
            mujoco.mjv_addGeoms(self.model, self.mj, self.floor_option, self.perturb, mujoco.mjtCatBit.mjCAT_ALL,
                                self.view.scene)
            image = self.view.render()
        out[:] = image
        if self.outputs is not None and self.task == "events" and sample < len(self.outputs):
            self._event_bars(out, self.outputs[sample])

    def caption(self, frame: tuple[int, int, int]) -> list[str]:
        """The caption lines of one frame (row, step, sample)."""
        _, step, sample = frame
        lines = [f"{self.spec.name}  step {step}  t = {step * self.spec.timestep:.1f} s  sample {sample}"]
        if self.predicted is not None and sample < len(self.predicted):
            lines.append(f"{self.task}: true {int(self.truth[sample])}  predicted {int(self.predicted[sample])}"
                         + ("" if self.task != "location" or not len(self.points) else
                            ("  (right)" if self.predicted[sample] == self.truth[sample] else "  (wrong)")))
        return lines

    def _event_bars(self, frame, outputs):
        import cv2
        h = self.view.height
        # bars scaled to the sequence's outputs: +-1 targets (rcnav's readout) and fisher targets
        # (the paper's, up to ~15) both fill about 60 pixels
        if getattr(self, "_bar_scale", None) is None:
            self._bar_scale = 60.0 / max(float(np.percentile(np.abs(self.outputs), 99)), 1e-6)
        scale = self._bar_scale
        for k, v in enumerate(outputs):
            x0 = 10 + 28 * k
            top = int(h - 20 - max(min(v * scale, 60.0), -60.0))
            cv2.rectangle(frame, (x0, min(top, h - 20)), (x0 + 18, max(top, h - 20)),
                          (200, 40, 40) if v > 0 else (120, 120, 120), -1)
            cv2.putText(frame, f"E{k + 1}", (x0, h - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1)
        cv2.line(frame, (6, h - 20), (10 + 28 * len(outputs), h - 20), (0, 0, 0), 1)

    def frame(self, k: int, out: np.ndarray | None = None) -> np.ndarray:
        """Frame ``k`` of the video (RGB, height x width x 3): each view under its caption band,
        the pose set and the rays cast once for both; drawn into ``out`` when given (a buffer
        reused from frame to frame)."""
        f = self.frames[k]
        views = ("top", "follow") if self.config.view == "both" else (self.config.view,)
        w = self.config.width
        if out is None:
            out = np.empty((self.config.height, w * len(views), 3), np.uint8)
        band = caption_band(self.caption(f), w)
        sensed = self._sense(f[0])
        for i, view in enumerate(views):
            out[:CAPTION_BAND, i * w:(i + 1) * w] = band
            self._draw(view, f, sensed, out[CAPTION_BAND:, i * w:(i + 1) * w])
        return out

    @property
    def size(self) -> tuple[int, int]:
        return (self.config.width * (2 if self.config.view == "both" else 1), self.config.height)

    def close(self):
        self.view.close()


def _option(C, geomgroups, markers: bool):
    """A visual option showing these geom groups, and the marker sites if ``markers``."""
    import mujoco
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0                 # MuJoCo shows groups 0-2 by default
    option.sitegroup[:] = 0
    for group in geomgroups:
        option.geomgroup[group] = 1
    option.sitegroup[C.GROUP_MARKER] = int(markers)
    return option


def _has_group(store, group: str) -> bool:
    return (Path(store) / group).is_dir()


class Yuv420:
    """RGB frames of one size (height x width x 3, even sizes) as planar yuv420p (I420: height *
    3 / 2 x width), BT.601 limited range as ffmpeg's rgb24 conversion, each chroma sample the
    mean of its 2 x 2 pixels (OpenCV's I420 conversion alone takes the top-left pixel's, which
    fringes the thin rays and the caption letters with colour). The buffers are reused: a
    result holds until the next call."""

    def __init__(self, height: int, width: int):
        self.size = (width, height)
        self.out = np.empty((height * 3 // 2, width), np.uint8)
        self.chroma = np.empty_like(self.out)
        self.half = np.empty((height // 2, width // 2, 3), np.uint8)
        self.means = np.empty((height, width, 3), np.uint8)

    def __call__(self, rgb: np.ndarray) -> np.ndarray:
        import cv2
        w, h = self.size
        cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_I420, dst=self.out)
        cv2.resize(rgb, (w // 2, h // 2), dst=self.half, interpolation=cv2.INTER_AREA)      # block means
        cv2.resize(self.half, (w, h), dst=self.means, interpolation=cv2.INTER_NEAREST)      # spread over the block
        cv2.cvtColor(self.means, cv2.COLOR_RGB2YUV_I420, dst=self.chroma)
        self.out[h:] = self.chroma[h:]
        return self.out


def write_video(frames, path: Path, size: tuple[int, int], fps: int) -> str:
    """Writes RGB frames to ``path``: H.264 through imageio-ffmpeg, else OpenCV's mp4v."""
    try:
        import imageio_ffmpeg
    except ImportError:
        imageio_ffmpeg = None
    tmp = path.with_name(path.stem + ".partial" + path.suffix)
    if imageio_ffmpeg is not None:
        # one encoder thread: the other core renders the next frames (measured faster on 2 cores);
        # frames go in as yuv420p (under half the cost of ffmpeg's own conversion, half the bytes
        # through the pipe)
        writer = imageio_ffmpeg.write_frames(str(tmp), size, fps=fps, codec="libx264", pix_fmt_in="yuv420p",
                                             pix_fmt_out="yuv420p", quality=None, bitrate=None,
                                             output_params=["-crf", "23", "-preset", "veryfast", "-threads", "1"],
                                             macro_block_size=2)
        writer.send(None)
        yuv420 = Yuv420(size[1], size[0])
        for f in frames:
            writer.send(yuv420(f))
        writer.close()
        codec = "h264"
    else:
        import cv2
        out = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
        for f in frames:
            out.write(f[:, :, ::-1])
        out.release()
        codec = "mp4v"
    os.replace(tmp, path)
    return codec


def render(store: str | Path, out: str | Path, config: RenderConfig = RenderConfig(),
           predictions: str | Path | None = None, progress: bool = True) -> tuple[Path, int, str]:
    """Renders one store to ``out``; returns (path, frames, codec)."""
    from tqdm import tqdm

    replay = Replay(store, config, predictions)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        buffer = np.empty((replay.size[1], replay.size[0], 3), np.uint8)      # each frame sent before the next
        frames = (replay.frame(k, buffer) for k in tqdm(range(len(replay.frames)), unit="frame",
                                                        disable=not progress, desc=Path(store).name))
        codec = write_video(frames, out, replay.size, config.fps)
    finally:
        replay.close()
    return out, len(replay.frames), codec


def _render_one(args):
    store, out, config, predictions = args
    return render(store, out, config, predictions, progress=False)


def render_jobs(jobs: list[tuple], progress: bool = True) -> list:
    """Renders ``(store, out, RenderConfig, predictions or None)`` jobs in parallel processes
    (one per core); returns their (path, frames, codec)."""
    from tqdm import tqdm

    from rcnav.sim.processes import cpu_process_pool

    with cpu_process_pool(min(len(jobs), os.cpu_count() or 1)) as pool, \
            tqdm(total=len(jobs), unit="video", disable=not progress) as bar:
        results = []
        for r in pool.map(_render_one, jobs):
            results.append(r)
            bar.update(1)
    return results


def render_many(stores: list, out_dir: str | Path, config: RenderConfig, progress: bool = True) -> list:
    """One video per store, ``out_dir/<store name>.mp4``, in parallel processes."""
    out_dir = Path(out_dir)
    return render_jobs([(s, out_dir / (Path(s).name.removesuffix(".zarr") + ".mp4"), config, None)
                        for s in stores], progress)
