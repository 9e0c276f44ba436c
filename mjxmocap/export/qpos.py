"""MuJoCo ``qpos`` of the simulated humanoid, one row per video frame, as ``.npy``.

Row layout is that of :func:`mjxmocap.body.humanoid.build`: ``qpos[0:3]`` the
pelvis position (m), ``qpos[3:7]`` its orientation quaternion (w, x, y, z),
then the 69 hinge angles (rad) at ``spec.hinge_qpos_adr``. The humanoid must be
built with the capture's body shape (``shape`` in the motion npz) for the rows
to mean the same pose.

Replay in MuJoCo's viewer::

    import time
    import mujoco, mujoco.viewer
    import numpy as np
    from mjxmocap.body import humanoid
    from mjxmocap.export import read_motion_npz

    motion = read_motion_npz("out/motion.npz")
    config = humanoid.default_config()
    config.shape = tuple(motion["shape"])
    spec = humanoid.build(config)
    qpos = np.load("out/qpos.npy")
    data = mujoco.MjData(spec.model)
    with mujoco.viewer.launch_passive(spec.model, data) as viewer:
        for q in qpos:
            data.qpos[:] = q
            mujoco.mj_forward(spec.model, data)  # kinematics only: a replay, not a re-simulation
            viewer.sync()
            time.sleep(1.0 / motion["fps"])

Without a display, :func:`mjxmocap.export.render.render_side_view` renders the
same rows to an mp4.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mjxmocap.body import humanoid
from mjxmocap.export import _checks


def check_qpos(qpos, nq: int = humanoid.QPOS_SIZE) -> np.ndarray:
    """``qpos`` as a float64 [T, nq] array with unit root quaternions, or ValueError."""
    q = _checks.frames_array("qpos", qpos, (nq,))
    norm = np.linalg.norm(q[:, 3:7], axis=1)
    bad = np.abs(norm - 1.0) > 1e-3
    if np.any(bad):
        t = int(np.argmax(bad))
        raise ValueError(f"qpos[{t}, 3:7] (root quaternion) has norm {norm[t]:.4g}, expected 1")
    return q


def write_qpos(path, qpos) -> Path:
    """Save ``qpos`` [T, 76] (float64) with ``np.save``; returns the path (``.npy`` is appended if missing)."""
    q = check_qpos(qpos)
    path = Path(path)
    if path.suffix != ".npy":
        path = path.with_name(path.name + ".npy")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, q, allow_pickle=False)
    return path
