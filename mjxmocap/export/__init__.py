"""Output writers of a capture: pure functions from numpy arrays to files.

Inputs are in the world frame (z up, metres) at the video's frame rate:

- :func:`write_motion_npz` / :func:`read_motion_npz`: the motion with AMASS /
  SMPL keys where they apply (``motion_npz``).
- :func:`write_bvh`: BVH that Blender imports at the right size and axes with
  default settings (``bvh``).
- :func:`write_qpos`: MuJoCo qpos rows as ``.npy``, with a replay example (``qpos``).
- :func:`write_overlay`: the input video with the projected physics skeleton
  and the 2D detections (``overlay``).
- :func:`render_side_view`: the humanoid from the side, MuJoCo offscreen or a
  labelled matplotlib fallback (``render``).
- :func:`plot_summary`: foot heights / contacts, joint speeds, success (``plots``).
- :func:`motion_quality` / :func:`write_summary`: penetration, sliding,
  floating, as JSON (``summary``).
"""

from mjxmocap.export.bvh import write_bvh
from mjxmocap.export.motion_npz import read_motion_npz, write_motion_npz
from mjxmocap.export.overlay import write_overlay
from mjxmocap.export.plots import plot_summary
from mjxmocap.export.qpos import write_qpos
from mjxmocap.export.render import render_side_view
from mjxmocap.export.summary import motion_quality, write_summary

__all__ = [
    "motion_quality",
    "plot_summary",
    "read_motion_npz",
    "render_side_view",
    "write_bvh",
    "write_motion_npz",
    "write_overlay",
    "write_qpos",
    "write_summary",
]
