"""Human3.6M readers on tiny synthetic files written in the same layouts (no real data)."""

import json
import os
import pickle

import jax
import numpy as np
import pytest

from mjxmocap.body import skeleton as sk
from mjxmocap.camera import camera_center, look_at, project
from mjxmocap.datasets import h36m
from mjxmocap.safe_pickle import UnsafePickleError, load_npz, restricted_loads

SUBJECT_ACTIONS = {"S9": ("Walking", "Walking 1"), "S11": ("Directions", "Eating")}
CAM_IDS = ("54138969", "55011271", "58860488", "60457274")
T3D = 20
# 2D length per (subject, action) where it differs from the 3D: longer (the
# videos' extra frames) and shorter.
T2D = {("S9", "Walking"): 23, ("S9", "Walking 1"): 18}
K_RADIAL = (-0.2, 0.24, -0.002)


# ---------------------------------------------------------------------------
# Synthetic data in the Human3.6M layouts
# ---------------------------------------------------------------------------
def _rest32() -> np.ndarray:
    """Our rest pose written as the 32 Human3.6M mocap joints (duplicates filled like the real data)."""
    p = sk.rest_positions()
    j = lambda n: p[sk.JOINT_ID[n]]
    hip = (j("l_hip") + j("r_hip")) / 2
    thorax = (j("l_shoulder") + j("r_shoulder")) / 2
    toe = np.array([0.05, 0.0, 0.0])
    top = j("head") + np.array([0.0, 0.0, 0.15])
    rows = [
        hip, j("r_hip"), j("r_knee"), j("r_ankle"), j("r_foot"), j("r_foot") + toe,
        j("l_hip"), j("l_knee"), j("l_ankle"), j("l_foot"), j("l_foot") + toe,
        hip, j("spine2"), thorax, j("head"), top, thorax,
        j("l_shoulder"), j("l_elbow"), j("l_wrist"), j("l_wrist"), j("l_hand"), j("l_hand"), j("l_hand"),
        thorax, j("r_shoulder"), j("r_elbow"), j("r_wrist"), j("r_wrist"), j("r_hand"), j("r_hand"), j("r_hand"),
    ]  # fmt: skip
    return np.array(rows)


def _motion(seed: int, n: int) -> np.ndarray:
    """[n, 32, 3] at 50 fps: walking forward 1 m/s, turning slowly, joints swaying ~3 cm."""
    rng = np.random.default_rng(seed)
    t = np.arange(n)[:, None] / h36m.FPS
    yaw = 0.3 * np.sin(2 * np.pi * 0.5 * t[:, 0]) + rng.uniform(-np.pi, np.pi)
    c, s, z, o = np.cos(yaw), np.sin(yaw), np.zeros_like(yaw), np.ones_like(yaw)
    rot = np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], 1)
    rest = _rest32()
    phase = rng.uniform(0, 2 * np.pi, (1, 32, 3))
    sway = 0.03 * np.sin(2 * np.pi * 1.5 * t[:, :, None] + phase)
    pos = np.einsum("tij,tkj->tki", rot, rest + sway)
    return (pos + np.concatenate([1.0 * t, 0.1 * np.sin(t), 0 * t], -1)[:, None, :]).astype(np.float32)


def _cameras(subject: str) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(K, R, C) per camera: 4.5 m around the subject, 1.5 m high; S11's rig is shifted 20 cm."""
    shift = 0.2 if subject == "S11" else 0.0
    out = []
    for i in range(4):
        a = np.pi / 4 + i * np.pi / 2
        eye = np.array([4.5 * np.cos(a) + shift, 4.5 * np.sin(a), 1.5])
        R, _ = look_at(eye, np.array([0.5, 0.0, 1.0]))
        K = np.array([[1145.0 + i, 0.0, 512.0 - i], [0.0, 1144.0 + i, 515.0 + i], [0.0, 0.0, 1.0]])
        out.append((K, np.asarray(R, np.float64), eye))
    return out


def _project_hand(x_m: np.ndarray, K, R, C) -> np.ndarray:
    """Human3.6M convention by hand: p_cam_mm = R p_mm + t_mm with t_mm = -R C_mm; radial distortion."""
    t_mm = -R @ (C * 1000.0)
    pc = (x_m * 1000.0) @ R.T + t_mm
    x, y = pc[..., 0] / pc[..., 2], pc[..., 1] / pc[..., 2]
    r2 = x * x + y * y
    k1, k2, k3 = K_RADIAL
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    return np.stack([K[0, 0] * x * radial + K[0, 2], K[1, 1] * y * radial + K[1, 2]], -1)


def _write_files(tmp_path, layout_name="h36m", metadata=None):
    pos3d, pos2d, truth = {}, {}, {}
    for si, (subject, actions) in enumerate(SUBJECT_ACTIONS.items()):
        pos3d[subject], pos2d[subject] = {}, {}
        cams = _cameras(subject)
        for ai, action in enumerate(actions):
            n2 = T2D.get((subject, action), T3D)
            full = _motion(10 * si + ai, max(T3D, n2))
            pos3d[subject][action] = full[:T3D]
            pos2d[subject][action] = [
                _project_hand(full[:n2], K, R, C)[:, h36m.H36M17_FROM_32].astype(np.float32) for K, R, C in cams
            ]
            truth[subject, action] = full
    meta = metadata or {
        "layout_name": layout_name,
        "num_joints": 17,
        "keypoints_symmetry": [[4, 5, 6, 11, 12, 13], [1, 2, 3, 14, 15, 16]],
    }
    p3, p2, pc = tmp_path / "data_3d_h36m.npz", tmp_path / "data_2d_h36m_gt.npz", tmp_path / "camera-parameters.json"
    # As the public preprocessing writes them: dicts saved as 0-d object arrays.
    np.savez_compressed(p3, positions_3d=pos3d)
    np.savez_compressed(p2, positions_2d=pos2d, metadata=meta)
    doc = {"intrinsics": {}, "extrinsics": {}}
    for subject in SUBJECT_ACTIONS:
        doc["extrinsics"][subject] = {}
        for cid, (K, R, C) in zip(CAM_IDS, _cameras(subject), strict=True):
            doc["intrinsics"][cid] = {
                "calibration_matrix": K.tolist(),
                # Tangential terms present, as in the real file; the loader drops them.
                "distortion": [K_RADIAL[0], K_RADIAL[1], 1e-3, -1e-3, K_RADIAL[2]],
            }
            doc["extrinsics"][subject][cid] = {"R": R.tolist(), "t": (-R @ (C * 1000.0)).reshape(3, 1).tolist()}
    pc.write_text(json.dumps(doc))
    return p3, p2, pc, truth


@pytest.fixture
def files(tmp_path):
    return _write_files(tmp_path)


# ---------------------------------------------------------------------------
# Sequences
# ---------------------------------------------------------------------------
def test_load_sequences_shapes_and_resampling(files):
    p3, p2, pc, _ = files
    seqs = h36m.load_sequences(p3, p2, pc)
    # 2 + 2 actions x 4 cameras, minus S11 "Directions" camera 0 (corrupt video).
    assert len(seqs) == 15
    assert ("S11", "Directions", 0) not in {(q.subject, q.action, q.camera_index) for q in seqs}
    by = {(q.subject, q.action, q.camera_index): q for q in seqs}
    # 20 frames at 50 fps span 0.38 s -> frames at 0, 1/30, ..., 11/30 s: 12.
    q = by["S11", "Eating", 2]
    assert q.joints3d.shape == (12, 17, 3) and q.kp2d.shape == (12, 23, 2) and q.conf.shape == (12, 23)
    assert q.fps == 30.0 and q.layout == "h36m" and q.camera_id == CAM_IDS[2] and q.num_truncated == 0
    # 2D longer (23): truncated to 20 -> 12 frames; 2D shorter (18): 17 * 0.6 + 1 -> 11 frames.
    assert by["S9", "Walking", 0].num_truncated == 3 and len(by["S9", "Walking", 0].joints3d) == 12
    assert by["S9", "Walking 1", 1].num_truncated == 2 and len(by["S9", "Walking 1", 1].kp2d) == 11
    kept = h36m.load_sequences(p3, p2, pc, subjects="S11", actions=["Directions"], skip_known_bad=False)
    assert [q.camera_index for q in kept] == [0, 1, 2, 3]


def test_actions_filter_selects_numbered_takes(files):
    p3, p2, pc, _ = files
    seqs = h36m.load_sequences(p3, p2, pc, subjects=("S9",), actions=("Walking",), camera_indices=(1,))
    assert [(q.action, q.camera_index) for q in seqs] == [("Walking", 1), ("Walking 1", 1)]


def test_projection_with_loaded_camera_reproduces_kp2d(files):
    p3, p2, pc, truth = files
    src = h36m.LANDMARK_FROM_LAYOUT["h36m"]
    have = src >= 0
    for q in h36m.load_sequences(p3, p2, pc, fps_out=50.0):
        # At 50 fps nothing is interpolated: joints are the file's 17-joint subset.
        np.testing.assert_array_equal(q.joints3d, truth[q.subject, q.action][: len(q.joints3d), h36m.H36M17_FROM_32])
        uv, depth = project(q.camera, q.joints3d[:, src[have]])
        assert np.all(np.asarray(depth) > 3.0)
        np.testing.assert_allclose(np.asarray(uv), q.kp2d[:, have], atol=1e-3)
        assert np.all(q.conf[:, have] == 1.0) and np.all(q.conf[:, ~have] == 0.0)
    # Resampled to 30 fps both streams are interpolated from the same frame
    # 0, so they stay aligned; the residual is the non-linearity of
    # projection over one 20 ms step.
    for q in h36m.load_sequences(p3, p2, pc, fps_out=30.0):
        uv, _ = project(q.camera, q.joints3d[:, src[have]])
        np.testing.assert_allclose(np.asarray(uv), q.kp2d[:, have], atol=0.05)


def test_camera_conversion_golden():
    # Camera at C = (-5, 0, 1) m looking along world +x (z up): camera x =
    # -world y, camera y = -world z, camera z = world x; t = -R C = (0, 1, 5)
    # m = (0, 1000, 5000) mm. Point (0, 0.5, 1.5) m: p_cam = R p + t =
    # (-0.5, -1.5, 0) + (0, 1, 5) = (-0.5, -0.5, 5) -> x = y = -0.1.
    # No distortion: u = 1000 * -0.1 + 500 = 400, v = 1000 * -0.1 + 400 = 300.
    # k1 = -0.2: r2 = 0.02, radial = 0.996 -> u = 400.4, v = 300.4.
    R = [[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]
    K = [[1000.0, 0.0, 500.0], [0.0, 1000.0, 400.0], [0.0, 0.0, 1.0]]
    cam = h36m.camera_from_h36m(K, [0.0] * 5, R, [[0.0], [1000.0], [5000.0]])
    np.testing.assert_allclose(np.asarray(cam.t), [0.0, 1.0, 5.0], atol=1e-6)
    np.testing.assert_allclose(np.asarray(camera_center(cam)), [-5.0, 0.0, 1.0], atol=1e-6)
    uv, depth = project(cam, np.array([0.0, 0.5, 1.5]))
    np.testing.assert_allclose(np.asarray(uv), [400.0, 300.0], atol=1e-3)
    assert float(depth) == pytest.approx(5.0)
    cam = h36m.camera_from_h36m(K, [-0.2, 0.0, 1e-3, 2e-3, 0.0], R, [0.0, 1000.0, 5000.0], image_size=(1000, 1002))
    np.testing.assert_allclose(np.asarray(project(cam, np.array([0.0, 0.5, 1.5]))[0]), [400.4, 300.4], atol=1e-3)
    np.testing.assert_array_equal(np.asarray(cam.dist), np.float32([-0.2, 0.0, 0.0, 0.0, 0.0]))
    assert (float(cam.width), float(cam.height)) == (1000.0, 1002.0)
    with pytest.raises(ValueError, match="not a rotation"):
        h36m.camera_from_h36m(K, [0.0] * 5, np.diag([1.0, 1.0, -1.0]), [0.0, 0.0, 0.0])


def test_camera_table_order_and_errors(files, tmp_path):
    _, _, pc, _ = files
    table = h36m.load_cameras(pc)
    assert table.ids == CAM_IDS and set(table.cameras) == {"S9", "S11"}
    K, R, C = _cameras("S11")[3]
    np.testing.assert_allclose(np.asarray(camera_center(table.get("S11", 3))), C, atol=1e-5)
    assert float(table.get("S9", 0).fx) == 1145.0
    with pytest.raises(ValueError, match="subject 'S1'"):
        table.get("S1", 0)
    doc = json.loads(pc.read_text())
    del doc["extrinsics"]["S9"][CAM_IDS[1]]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=f"extrinsics/S9: missing key '{CAM_IDS[1]}'"):
        h36m.load_cameras(bad)
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        h36m.load_cameras(bad)


# ---------------------------------------------------------------------------
# Flat layout and converter
# ---------------------------------------------------------------------------
def test_convert_cli_writes_pickle_free_flat_layout(files, tmp_path, capsys):
    p3, p2, pc, _ = files
    out = tmp_path / "h36m_flat"  # no suffix: written as given
    assert h36m.main(["convert", str(p3), str(p2), str(out)]) == 0
    assert "4 3D sequences, 16 2D sequences" in capsys.readouterr().out
    with np.load(out, allow_pickle=False) as data:
        keys = set(data.files)
        assert data["S9/Walking/positions_3d"].shape == (T3D, 32, 3)
        assert data["S9/Walking/cam0/positions_2d"].shape == (23, 17, 2)
        assert str(data["metadata/layout_name"]) == "h36m"
    assert {"S11/Directions/cam3/positions_2d", "metadata/num_joints", "metadata/keypoints_left"} <= keys
    a = h36m.load_sequences(p3, p2, pc)
    b = h36m.load_sequences(out, out, pc)
    assert [(q.subject, q.action, q.camera_index) for q in a] == [(q.subject, q.action, q.camera_index) for q in b]
    for qa, qb in zip(a, b, strict=True):
        np.testing.assert_array_equal(qa.joints3d, qb.joints3d)
        np.testing.assert_array_equal(qa.kp2d, qb.kp2d)
        assert qa.num_truncated == qb.num_truncated
    # A user mistake on the command line is one line on stderr, exit 2.
    assert h36m.main(["convert", str(tmp_path / "nope.npz"), str(p2), str(out)]) == 2
    assert capsys.readouterr().err.startswith("error: ")


def test_save_flat_refuses_names_with_slashes(tmp_path):
    with pytest.raises(ValueError, match="cannot be stored"):
        h36m.save_flat(tmp_path / "x.npz", {"S9": {"Walk/ing": _motion(0, 4)}})


# ---------------------------------------------------------------------------
# Safe unpickling
# ---------------------------------------------------------------------------
class _Evil:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_restricted_unpickler_refuses_code_execution(tmp_path, capsys):
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil_3d.npz"
    np.savez(evil, positions_3d={"S9": {"Walking": _Evil(marker)}})
    with pytest.raises(UnsafePickleError, match=r"refusing to load the pickled global (posix|os)\.system"):
        h36m.load_positions_3d(evil)
    assert not marker.exists()
    # Through the command line: a one-line error, nothing run.
    assert h36m.main(["convert", str(evil), str(evil), str(tmp_path / "o.npz")]) == 2
    assert "refusing to load the pickled global" in capsys.readouterr().err
    assert not marker.exists()
    with pytest.raises(UnsafePickleError, match="builtins.eval"):
        restricted_loads(b"cbuiltins\neval\n(S'1+1'\ntR.")


def test_restricted_unpickler_reads_numpy1_pickles():
    # Files written by numpy 1.x name numpy.core.multiarray (numpy 2 says
    # numpy._core); protocol 3 spells globals as text, so the path can be swapped.
    obj = np.empty((), dtype=object)
    obj[()] = {"S9": {"Walking": np.arange(6, dtype=np.float32).reshape(2, 3)}, "n": np.int64(17)}
    data = pickle.dumps(obj, protocol=3).replace(b"numpy._core.multiarray", b"numpy.core.multiarray")
    assert b"numpy.core.multiarray\n_reconstruct" in data
    back = restricted_loads(data).item()
    np.testing.assert_array_equal(back["S9"]["Walking"], obj.item()["S9"]["Walking"])
    assert back["n"] == 17


def test_load_npz_plain_members_and_missing_key(tmp_path):
    p = tmp_path / "plain.npz"
    np.savez(p, a=np.arange(3))
    np.testing.assert_array_equal(load_npz(p)["a"], np.arange(3))
    with pytest.raises(ValueError, match="no array 'b'"):
        load_npz(p, ["b"])


# ---------------------------------------------------------------------------
# Joint and landmark mappings
# ---------------------------------------------------------------------------
def test_joint_mapping_tables():
    # The common 17-of-32 subset, named.
    assert h36m.H36M17_FROM_32.tolist() == [0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27]
    assert h36m.H36M17_NAMES[9] == "neck_nose" and h36m.H36M17_NAMES[10] == "head_top"
    assert [h36m.EVAL_JOINT_NAMES[i] for i in h36m.EVAL_ROOT_JOINTS] == ["l_hip", "r_hip"]
    assert [h36m.EVAL_JOINT_NAMES[i] for i in h36m.EVAL_FOOT_JOINTS] == ["l_ankle", "r_ankle"]
    assert "spine" not in h36m.SMPL24_TO_H36M17 and "head_top" not in h36m.SMPL24_TO_H36M17
    np.testing.assert_allclose(h36m.EVAL_FROM_SMPL24.sum(1), 1.0)


def test_smpl24_and_h36m17_to_eval():
    rest = sk.rest_positions()
    ev = np.asarray(jax.jit(h36m.smpl24_to_eval)(rest))
    assert ev.shape == (14, 3)
    n = h36m.EVAL_JOINT_NAMES.index
    j = lambda name: rest[sk.JOINT_ID[name]]
    np.testing.assert_allclose(ev[n("l_knee")], j("l_knee"), atol=1e-6)
    np.testing.assert_allclose(ev[n("r_wrist")], j("r_wrist"), atol=1e-6)
    # Thorax = mid-shoulder: on the body's mid-plane (y = 0) at shoulder height.
    np.testing.assert_allclose(ev[n("thorax")], (j("l_shoulder") + j("r_shoulder")) / 2, atol=1e-6)
    assert abs(ev[n("thorax"), 1]) < 1e-6
    np.testing.assert_allclose(ev[n("neck_nose")], j("head"), atol=1e-6)
    # The synthetic 32-joint body maps onto the same 14 points.
    j17 = _rest32()[h36m.H36M17_FROM_32]
    np.testing.assert_allclose(np.asarray(h36m.h36m17_to_eval(j17[None]))[0], ev, atol=1e-6)
    with pytest.raises(ValueError, match=r"\[\.\.\., 24, 3\]"):
        h36m.smpl24_to_eval(np.zeros((17, 3)))


def test_to_landmarks_coco_scores_and_h36m_proxy():
    kp = np.random.default_rng(0).uniform(0, 1000, (5, 17, 3))
    kp[..., 2] = 0.8
    kp[2, 0, :2] = np.nan  # a missing nose in frame 2
    lm, conf = h36m.to_landmarks(kp, "coco")
    L = sk.LANDMARK_ID
    np.testing.assert_array_equal(lm[:, L["l_ear"]], kp[:, 3, :2].astype(np.float32))
    np.testing.assert_array_equal(lm[:, L["r_ankle"]], kp[:, 16, :2].astype(np.float32))
    assert conf[0, L["l_ear"]] == pytest.approx(0.8)
    assert conf[2, L["nose"]] == 0.0 and lm[2, L["nose"]].tolist() == [0, 0]
    for absent in ("l_hand", "r_hand", "l_heel", "r_heel", "l_toe", "r_toe"):
        assert np.all(conf[:, L[absent]] == 0.0)
    lm, conf = h36m.to_landmarks(kp[..., :2], "h36m", proxy_conf=0.5)
    np.testing.assert_array_equal(lm[:, L["nose"]], kp[:, h36m.H36M17_ID["neck_nose"], :2].astype(np.float32))
    np.testing.assert_array_equal(lm[:, L["l_wrist"]], kp[:, h36m.H36M17_ID["l_wrist"], :2].astype(np.float32))
    assert np.all(conf[:, L["nose"]] == 0.5) and np.all(conf[:, L["r_knee"]] == 1.0)
    assert int((conf[0] > 0).sum()) == 13 and np.all(conf[:, L["l_eye"]] == 0.0)
    with pytest.raises(ValueError, match="unknown 2D layout 'mpii'"):
        h36m.to_landmarks(kp, "mpii")
    with pytest.raises(ValueError, match=r"\[T, 17, 2\]"):
        h36m.to_landmarks(kp[:, :16], "coco")


def test_resample_golden():
    # x = frame index at 50 fps; at 30 fps frame k samples time k/30, i.e. source frame 5k/3.
    x = np.arange(20, dtype=np.float64)[:, None]
    y = h36m.resample_linear(x, 50.0, 30.0)
    np.testing.assert_allclose(y[:, 0], np.arange(12) * 5 / 3, atol=1e-9)
    assert len(h36m.resample_linear(x, 50.0, 25.0)) == 10  # exact multiple keeps frame 18
    # Confidence of an interpolated point = min of its neighbours: frame 1 (source 1.67) uses 1 and 2.
    kp = np.zeros((20, 1, 2))
    conf = np.ones((20, 1))
    conf[2, 0] = 0.0
    _, c = h36m.resample_keypoints(kp, conf, 50.0, 30.0)
    assert c[:3, 0].tolist() == [1.0, 0.0, 1.0]


# ---------------------------------------------------------------------------
# Clear errors
# ---------------------------------------------------------------------------
def test_errors_missing_files_subjects_actions(files, tmp_path):
    p3, p2, pc, _ = files
    with pytest.raises(FileNotFoundError, match="no such file"):
        h36m.load_sequences(tmp_path / "missing.npz", p2, pc)
    with pytest.raises(FileNotFoundError, match="no such file"):
        h36m.load_sequences(p3, p2, tmp_path / "missing.json")
    with pytest.raises(ValueError, match=r"subject 'S5' is not in the 3D file \(has \['S11', 'S9'\]\)"):
        h36m.load_sequences(p3, p2, pc, subjects=("S5",))
    with pytest.raises(ValueError, match=r"actions \['Smoking'\] match nothing"):
        h36m.load_sequences(p3, p2, pc, actions=("Walking", "Smoking"))
    with pytest.raises(ValueError, match="camera index 4"):
        h36m.load_sequences(p3, p2, pc, camera_indices=(4,))


def test_errors_wrong_layouts(files, tmp_path):
    p3, p2, pc, _ = files
    with pytest.raises(ValueError, match="no 2D data: expected the key 'positions_2d'"):
        h36m.load_sequences(p3, p3, pc)
    other = tmp_path / "other.npz"
    np.savez(other, poses=np.zeros((2, 72)))
    with pytest.raises(ValueError, match=r"no 3D data.*the file has \[poses\]"):
        h36m.load_positions_3d(other)
    not_zip = tmp_path / "x.npz"
    not_zip.write_text("hello")
    with pytest.raises(ValueError, match="not an .npz file"):
        h36m.load_positions_3d(not_zip)
    (tmp_path / "mpii").mkdir()
    mpii_meta = {"layout_name": "mpii", "num_joints": 16, "keypoints_symmetry": [[], []]}
    mpii = _write_files(tmp_path / "mpii", metadata=mpii_meta)
    with pytest.raises(ValueError, match="unsupported 2D layout 'mpii'"):
        h36m.load_positions_2d(mpii[1])
    bad = tmp_path / "bad_3d.npz"
    np.savez_compressed(bad, positions_3d={"S9": {"Walking": np.zeros((5, 16, 3))}})
    with pytest.raises(ValueError, match=r"\[T, 32, 3\] or \[T, 17, 3\], got \(5, 16, 3\)"):
        h36m.load_positions_3d(bad)


def test_errors_units_and_axes(tmp_path):
    mm = tmp_path / "mm.npz"
    np.savez_compressed(mm, positions_3d={"S9": {"Walking": _motion(0, 5) * 1000.0}})
    with pytest.raises(ValueError, match="look like millimetres"):
        h36m.load_positions_3d(mm)
    y_up = tmp_path / "y_up.npz"
    np.savez_compressed(y_up, positions_3d={"S9": {"Walking": _motion(0, 5)[..., [0, 2, 1]]}})
    with pytest.raises(ValueError, match="not z-up"):
        h36m.load_positions_3d(y_up)
