"""Look at a bank clip: ``python -m mjxmocap.motion.show CLIP [--out file.png|file.mp4] [--bank DIR]``.

PNG: a filmstrip of skeleton frames (3D, floor drawn). MP4: the clip played
at its rate (matplotlib frames written with OpenCV's VideoWriter).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mjxmocap.body import kinematics as kin  # noqa: E402
from mjxmocap.body import skeleton as sk  # noqa: E402
from mjxmocap.motion.bank import MotionBank  # noqa: E402

_LEFT = {j for j, n in enumerate(sk.JOINT_NAMES) if n.startswith("l_")}


def _draw(ax, pos: np.ndarray, centre: np.ndarray, half: float = 1.0, trail: np.ndarray | None = None):
    ax.cla()
    gx, gy = np.meshgrid(np.linspace(-half, half, 9) + centre[0], np.linspace(-half, half, 9) + centre[1])
    ax.plot_wireframe(gx, gy, np.zeros_like(gx), color="0.75", linewidth=0.5)
    for j in range(1, sk.NUM_JOINTS):
        p = sk.PARENTS[j]
        c = "tab:blue" if j in _LEFT else ("tab:red" if sk.JOINT_NAMES[j].startswith("r_") else "k")
        ax.plot(*pos[[p, j]].T, color=c, linewidth=2)
    ax.scatter(*pos.T, s=6, color="k")
    if trail is not None:
        ax.plot(trail[:, 0], trail[:, 1], np.zeros(len(trail)), color="tab:green", linewidth=1)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(0, 2 * half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()
    ax.view_init(elev=15, azim=-60)


def render_png(pos: np.ndarray, out: Path, title: str, num: int = 8) -> None:
    idx = np.linspace(0, len(pos) - 1, num).round().astype(int)
    fig = plt.figure(figsize=(2.2 * num, 3.0))
    for k, t in enumerate(idx):
        ax = fig.add_subplot(1, num, k + 1, projection="3d")
        _draw(ax, pos[t], pos[t, 0], trail=pos[:, 0])
        ax.set_title(f"t={t / 30:.1f}s", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.savefig(out, dpi=80)
    plt.close(fig)


def render_mp4(pos: np.ndarray, out: Path, fps: float, title: str) -> None:
    import cv2

    fig = plt.figure(figsize=(4, 4), dpi=80)
    ax = fig.add_subplot(projection="3d")
    fig.canvas.draw()
    w, h = fig.canvas.get_width_height()
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise RuntimeError(f"OpenCV cannot write {out}")
    try:
        for t in range(len(pos)):
            _draw(ax, pos[t], pos[t, 0], trail=pos[: t + 1, 0])
            ax.set_title(f"{title}  {t / fps:.2f}s", fontsize=8)
            fig.canvas.draw()
            rgba = np.asarray(fig.canvas.buffer_rgba())
            writer.write(cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGR))
    finally:
        writer.release()
        plt.close(fig)


def show(clip: str, out: Path | None = None, bank_path=None) -> Path:
    bank = MotionBank.load(bank_path)
    motion = bank.motion(clip)  # ValueError listing the clips for an unknown name
    out = Path(out) if out is not None else Path(f"{clip}.png")
    pos = np.asarray(kin.motion_joints(motion)[0])
    suffix = out.suffix.lower()
    if suffix == ".png":
        render_png(pos, out, clip)
    elif suffix == ".mp4":
        render_mp4(pos, out, motion.fps, clip)
    else:
        raise ValueError(f"--out must end in .png or .mp4, got {out}")
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("clip")
    ap.add_argument("--out", type=Path, default=None, help="output .png (filmstrip) or .mp4 (default CLIP.png)")
    ap.add_argument("--bank", type=Path, default=None, help="bank folder (default assets/motion)")
    args = ap.parse_args(argv)
    try:
        print(show(args.clip, args.out, args.bank))
    except ValueError as e:
        raise SystemExit(f"error: {e}") from None


if __name__ == "__main__":
    main()
