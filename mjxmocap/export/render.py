"""Side view of the simulated humanoid replaying ``qpos``, as mp4.

The camera looks horizontally across the motion (azimuth 90 deg: along world
+y, so world +x runs to the right of the image) from a fixed height and
distance, and follows the pelvis in x and y. The floor is the humanoid's own:
``humanoid.build_xml`` gives it a checker-textured plane (``material="grid"``),
so nothing is added.

Rendering uses MuJoCo's offscreen OpenGL renderer (``mujoco.Renderer``). Its
backend is chosen by the ``MUJOCO_GL`` environment variable *when mujoco is
first imported*; without a display set ``MUJOCO_GL=egl`` (works on CPU-only
machines through Mesa) before anything imports mujoco. When no GL context can
be made, ``backend="auto"`` falls back, with a warning, to a matplotlib
stick figure of the same poses (orthographic side view, MuJoCo kinematics
without GL), labelled as such on every frame, so the output always exists.
"""

from __future__ import annotations

import copy
import warnings
from pathlib import Path

import cv2
import mujoco
import numpy as np
from tqdm import tqdm

from mjxmocap.body import humanoid
from mjxmocap.body import skeleton as sk
from mjxmocap.export import _checks, _video
from mjxmocap.export.qpos import check_qpos

BACKENDS = ("auto", "mujoco", "matplotlib")
FALLBACK_LABEL = "matplotlib stick figure, not the MuJoCo render"


SHADOW_SIZE = 2048  # px of the shadow map: the same picture as MuJoCo's 4096 here, 30 % less time per frame


def _offscreen_model(model: mujoco.MjModel, width: int, height: int) -> mujoco.MjModel:
    """A copy (the spec's model is shared: never mutated) with a framebuffer large enough.

    Its lights follow the pelvis in x and y (``_follow_pelvis``), so the
    humanoid's shadow stays under it wherever it walks: a directional light
    shadows only a region of a few metres around its position, and the
    shadow is where a viewer sees a foot meet the floor.

    Its materials reflect nothing: the floor's mirror image of a leg reads as
    a leg sunk through the floor, the very thing a viewer checks the render
    for, and the mirror pass costs time (640 x 480 on a 2-core CPU, llvmpipe:
    73 -> 61 ms a frame; 2026-12-20).
    """
    g = model.vis.global_
    model = copy.deepcopy(model)
    model.vis.global_.offwidth = max(width, g.offwidth)
    model.vis.global_.offheight = max(height, g.offheight)
    model.vis.quality.shadowsize = min(int(model.vis.quality.shadowsize), SHADOW_SIZE)
    model.mat_reflectance[:] = 0.0
    return model


def _follow_pelvis(model: mujoco.MjModel, light_pos0: np.ndarray, qpos_row: np.ndarray) -> None:
    """Lights at their model position shifted by the free root's x, y (qpos[0:2]); apply before mj_forward."""
    model.light_pos[:, :2] = light_pos0[:, :2] + qpos_row[:2]


def _time_text(i: int, fps: float, seen: bool = True) -> str:
    return f"frame {i}  t = {i / fps:.2f} s" + ("" if seen else "  person not detected: pose held")


def _time_label(img: np.ndarray, i: int, fps: float, seen: bool = True) -> np.ndarray:
    return _video.put_label(np.ascontiguousarray(img), (_time_text(i, fps, seen),), bottom=True)


def body_positions(spec: humanoid.HumanoidSpec, qpos: np.ndarray) -> np.ndarray:
    """World positions [T, 24, 3] of the joints' bodies for each qpos row (MuJoCo kinematics, no GL)."""
    data = mujoco.MjData(spec.model)
    out = np.empty((qpos.shape[0], sk.NUM_JOINTS, 3))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(spec.model, data)
        out[i] = data.xpos[spec.body_ids]
    return out


def _render_mujoco(renderer, model, spec, q, fps, writer, cam_cfg, progress, seen) -> None:
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.azimuth, cam.elevation = cam_cfg["distance"], cam_cfg["azimuth"], cam_cfg["elevation"]
    pelvis = int(spec.body_ids[0])
    light_pos0 = model.light_pos.copy()
    img = None
    for i in tqdm(range(q.shape[0]), desc="render", unit="frame", disable=not progress):
        if img is None or not np.array_equal(q[i], q[i - 1]):  # a held pose (between segments) renders once
            data.qpos[:] = q[i]
            _follow_pelvis(model, light_pos0, q[i])
            mujoco.mj_forward(model, data)
            cam.lookat[:] = (data.xpos[pelvis, 0], data.xpos[pelvis, 1], cam_cfg["height"])
            renderer.update_scene(data, cam)
            img = renderer.render().copy()
        _video.write_frame(writer, _time_label(img, i, fps, bool(seen[i])))


def _render_matplotlib(spec, q, fps, writer, width, height, cam_cfg, reason, progress, seen) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    pos = body_positions(spec, q)
    az = np.deg2rad(cam_cfg["azimuth"])
    right = np.array([np.sin(az), -np.cos(az), 0.0])  # image-right for a camera looking along azimuth az
    stature = float(spec.shape[0])
    v0, v1 = -0.15 * stature, 1.35 * stature
    half_u = 0.5 * (v1 - v0) * width / height
    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(-half_u, half_u)
    ax.set_ylim(v0, v1)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.axhspan(v0, 0.0, color="0.8")
    ticks = ax.plot([], [], "|", color="0.45", markersize=12)[0]
    side = {"l_": "tab:blue", "r_": "tab:orange"}
    bones = []
    for j in range(1, sk.NUM_JOINTS):
        colour = side.get(sk.JOINT_NAMES[j][:2], "0.15")
        bones.append((j, ax.plot([], [], "-o", color=colour, lw=3, markersize=3)[0]))
    ax.text(0.01, 0.99, f"{FALLBACK_LABEL}\n({reason})", transform=ax.transAxes, va="top", fontsize=8, color="darkred",
            wrap=True)  # fmt: skip
    clock = ax.text(0.01, 0.01, "", transform=ax.transAxes, fontsize=9)
    for i in tqdm(range(q.shape[0]), desc="render (fallback)", unit="frame", disable=not progress):
        centre = pos[i, 0] * [1.0, 1.0, 0.0]
        u = (pos[i] - centre) @ right
        v = pos[i, :, 2]
        for j, line in bones:
            p = int(sk.PARENTS[j])
            line.set_data([u[p], u[j]], [v[p], v[j]])
        # Floor marks every 0.5 m of world distance along the view, so travel is visible.
        c = float(centre @ right)
        marks = np.arange(np.floor((c - half_u) / 0.5), np.ceil((c + half_u) / 0.5) + 1) * 0.5 - c
        ticks.set_data(marks, np.zeros_like(marks))
        clock.set_text(_time_text(i, fps, bool(seen[i])))
        canvas.draw()
        img = np.asarray(canvas.buffer_rgba())[..., :3]
        if img.shape[:2] != (height, width):
            img = cv2.resize(img, (width, height), interpolation=cv2.INTER_AREA)
        _video.write_frame(writer, img)


def render_side_view(
    out_path,
    qpos,
    fps: float,
    spec: humanoid.HumanoidSpec | None = None,
    width: int = 640,
    height: int = 480,
    progress: bool = True,
    *,
    backend: str = "auto",
    azimuth_deg: float = 90.0,
    elevation_deg: float = -8.0,
    distance: float | None = None,
    observed=None,
) -> str:
    """Render ``qpos`` [T, nq] rows of ``spec``'s humanoid to an mp4 at ``fps``; returns the backend used.

    Args:
      spec: the humanoid built with the capture's shape (default: ``humanoid.build()``,
        the average body; pass the capture's, or limbs will not match ``qpos``).
      backend: "auto" (MuJoCo, else the matplotlib fallback with a warning),
        "mujoco" (raise if OpenGL is unavailable) or "matplotlib".
      azimuth_deg / elevation_deg: MuJoCo free-camera angles (the fallback is
        orthographic and ignores the elevation).
      distance: camera distance from the pelvis, default 2 x stature.
      observed: [T] bool, the person was detected (default: every row); the
        other rows say so in their time label.
    Returns:
      "mujoco" or "matplotlib".
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    spec = spec or humanoid.build()
    q = check_qpos(qpos, spec.model.nq)
    fps = _checks.positive_fps(fps)
    seen = np.ones(q.shape[0], bool) if observed is None else _checks.bool_frames("observed", observed, (), q.shape[0])
    width, height = int(width), int(height)
    if width < 16 or height < 16:
        raise ValueError(f"image size must be at least 16 x 16, got {width} x {height}")
    stature = float(spec.shape[0])
    cam_cfg = {
        "azimuth": float(azimuth_deg),
        "elevation": float(elevation_deg),
        "distance": 2.0 * stature if distance is None else float(distance),
        "height": sk.rest_pelvis_height(spec.shape),
    }
    renderer, reason = None, ""
    model = _offscreen_model(spec.model, width, height)
    if backend != "matplotlib":
        try:
            renderer = mujoco.Renderer(model, height, width)
        except Exception as e:  # noqa: BLE001 - any GL failure (import, context, framebuffer) means: fall back
            if backend == "mujoco":
                raise RuntimeError(f"MuJoCo offscreen rendering is unavailable: {e}") from e
            reason = f"{type(e).__name__}: {e}".splitlines()[0][:160]
            reason = f"MuJoCo offscreen OpenGL unavailable: {reason}"
            warnings.warn(f"render_side_view: falling back to a {FALLBACK_LABEL} ({reason}); set MUJOCO_GL=egl "
                          "before anything imports mujoco", RuntimeWarning, stacklevel=2)  # fmt: skip
    else:
        reason = "backend='matplotlib' requested"
    writer, _ = _video.open_writer(Path(out_path), fps, width, height)
    try:
        if renderer is not None:
            _render_mujoco(renderer, model, spec, q, fps, writer, cam_cfg, progress, seen)
            return "mujoco"
        _render_matplotlib(spec, q, fps, writer, width, height, cam_cfg, reason, progress, seen)
        return "matplotlib"
    finally:
        writer.release()
        if renderer is not None:
            renderer.close()
