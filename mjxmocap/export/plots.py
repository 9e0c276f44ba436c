"""One PNG summarising a capture over time: foot heights with contacts, joint speeds, tracking success.

Drawn with matplotlib's Agg canvas directly (no pyplot, no global backend
switch), so it works headless and inside other programs' figures.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from mjxmocap.body import skeleton as sk
from mjxmocap.export import _checks
from mjxmocap.export.summary import sole_clearance

FOOT_COLOURS = ("tab:blue", "tab:orange")  # left, right


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index runs where ``mask`` [T] is True."""
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    d = np.diff(m)
    return list(zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0], strict=True))


def plot_summary(path, joints, fps: float, contacts, success, floor_z: float = 0.0, *, shape=None,
                 observed=None, foot_locked=None) -> Path:  # fmt: skip
    """Write a 3-panel PNG; returns the path.

    Panels (time in seconds): (1) sole clearance of each foot in cm
    (``summary.sole_clearance``: < 0 is under the floor) with the frames the
    capture marks as contact shaded in the foot's colour; (2) joint speeds in
    m/s: every joint thin, the pelvis and the mean over joints bold; (3)
    physics tracking success, failures shaded red. Frames where the person was
    not seen (``observed`` False: between the capture's segments) are shaded
    grey in every panel, nothing is drawn there, and the success figure counts
    the seen frames. With ``foot_locked`` (``capture.footlock``), a bar in the
    foot's colour along the foot panel's bottom marks the frames where that
    foot is held still.

    Args:
      joints: [T, 24, 3] world joints; contacts: [T, 2] bool (left, right);
      success: [T] bool; floor_z: floor height; shape: skeleton shape for the
      rest sole heights (default the average adult); observed: [T] bool or None (all);
      foot_locked: [T, 2] bool or None (no bars).
    """
    joints = _checks.frames_array("joints", joints, (sk.NUM_JOINTS, 3))
    t = joints.shape[0]
    fps = _checks.positive_fps(fps)
    contacts = _checks.bool_frames("contacts", contacts, (2,), t)
    success = _checks.bool_frames("success", success, (), t)
    seen = np.ones(t, bool) if observed is None else _checks.bool_frames("observed", observed, (), t)
    shape = sk.DEFAULT_SHAPE if shape is None else sk.validate_shape(shape)
    time = np.arange(t) / fps
    dt = 1.0 / fps

    fig = Figure(figsize=(10, 8), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax_foot, ax_speed, ax_ok = fig.subplots(3, 1, sharex=True, height_ratios=(3, 3, 1))

    clearance_cm = 100.0 * sole_clearance(joints, floor_z, shape)
    clearance_cm[~seen] = np.nan  # a held pose: not drawn
    for k, (side, colour) in enumerate(zip(("left", "right"), FOOT_COLOURS, strict=True)):
        ax_foot.plot(time, clearance_cm[:, k], color=colour, lw=1.5, label=f"{side} foot")
        for a, b in _runs(contacts[:, k]):
            ax_foot.axvspan(time[a] - dt / 2, time[b - 1] + dt / 2, color=colour, alpha=0.15, lw=0)
    ax_foot.axhline(0.0, color="k", lw=0.8, ls="--")
    handles, _ = ax_foot.get_legend_handles_labels()
    handles += [Patch(color=c, alpha=0.25, label=f"{s} contact") for s, c in zip(("left", "right"), FOOT_COLOURS,
                                                                                  strict=True)]  # fmt: skip
    if foot_locked is not None:
        locked = _checks.bool_frames("foot_locked", foot_locked, (2,), t)
        for k, colour in enumerate(FOOT_COLOURS):
            for a, b in _runs(locked[:, k]):  # axes-fraction y: along the bottom, whatever the heights
                ax_foot.plot([time[a] - dt / 2, time[b - 1] + dt / 2], [0.03 + 0.04 * k] * 2, color=colour, lw=5,
                             solid_capstyle="butt", transform=ax_foot.get_xaxis_transform(), scalex=False,
                             scaley=False)  # fmt: skip
        sides = zip(("left", "right"), FOOT_COLOURS, strict=True)
        handles += [Patch(color=c, label=f"{s} locked (--foot-lock)") for s, c in sides]
    ax_foot.legend(handles=handles, loc="upper right", ncols=2, fontsize=8)
    ax_foot.set_ylabel("sole height above floor (cm)")
    ax_foot.set_title("Feet: estimated sole height (< 0 = under the floor), capture's contacts shaded")

    if t > 1:
        speed = np.linalg.norm(np.diff(joints, axis=0), axis=-1) * fps  # [T-1, 24], m/s
        speed[~(seen[1:] & seen[:-1])] = np.nan  # no speed into, out of or across an unseen stretch
        tm = 0.5 * (time[1:] + time[:-1])
        ax_speed.plot(tm, speed, color="0.75", lw=0.6)
        ax_speed.plot(tm, speed[:, 0], color="k", lw=1.5, label="pelvis")
        ax_speed.plot(tm, speed.mean(-1), color="tab:green", lw=1.5, label="mean over joints")
        ax_speed.legend(loc="upper right", fontsize=8)
    ax_speed.set_ylabel("joint speed (m/s)")
    ax_speed.set_title("Joint speeds (grey: each joint)")

    ax_ok.step(time, np.where(seen, success.astype(float), np.nan), where="mid", color="tab:green")
    for a, b in _runs(~success & seen):
        ax_ok.axvspan(time[a] - dt / 2, time[b - 1] + dt / 2, color="tab:red", alpha=0.3, lw=0)
    ax_ok.set_ylim(-0.1, 1.1)
    ax_ok.set_yticks([0, 1], ["failed", "tracked"])
    ax_ok.set_xlabel("time (s)")
    title = f"Physics tracking: {100.0 * success[seen].mean() if seen.any() else 0.0:.0f}% of frames tracked"
    if not seen.all():
        title += f" (of the {100.0 * seen.mean():.0f}% with the person detected; grey: not detected)"
        for ax in (ax_foot, ax_speed, ax_ok):
            for a, b in _runs(~seen):
                ax.axvspan(time[a] - dt / 2, time[b - 1] + dt / 2, color="0.6", alpha=0.35, lw=0)
    ax_ok.set_title(title)

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, format="png")
    return path
