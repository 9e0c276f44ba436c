"""The committed motion bank (assets/motion) and its reader, split rules and viewer."""

import json

import numpy as np
import pytest

from mjxmocap.body import kinematics as kin
from mjxmocap.motion import bank as bank_mod
from mjxmocap.motion import build, show

BANK = bank_mod.DEFAULT_PATH
needs_bank = pytest.mark.skipif(not (BANK / "bank.npz").is_file(), reason="motion bank not built")


@pytest.fixture(scope="module")
def bank():
    return bank_mod.MotionBank.load()


@needs_bank
def test_manifest_matches_arrays(bank):
    a, man = bank.arrays, bank.manifest
    clips = man["clips"]
    assert man["fps"] == 30 and len(man["shape"]) == 5
    assert a["root_trans"].dtype == np.float32 and a["quat"].dtype == np.float32
    assert int(a["clip_len"].sum()) == a["root_trans"].shape[0] == man["num_frames"]
    np.testing.assert_allclose(np.linalg.norm(a["quat"], axis=-1), 1.0, atol=1e-4)
    assert np.all(a["quat"][..., 0] >= -1e-6)  # w >= 0 convention
    assert {c["split"] for c in clips} == {"train", "heldout"}
    assert len({c["name"] for c in clips}) == len(clips)
    for c in clips:
        assert c["fps"] == 30 and c["licence"] and c["source_file"]
        assert np.isfinite(c["retarget_error_mm"]) and c["retarget_error_mm"] < 60
    assert (BANK / "bank.npz").stat().st_size < 15e6
    for f in ("LICENSE_CMU.txt", "LICENSE_DeepMimic_MIT.txt", "LICENSE_AMP_BSD3.txt", "ACKNOWLEDGEMENT.txt"):
        assert (BANK / f).is_file()
    assert build.CMU_ACK in (BANK / "ACKNOWLEDGEMENT.txt").read_text()


@needs_bank
def test_split_rules_hold(bank):
    by_name = {c["name"]: c for c in bank.manifest["clips"]}
    for c in by_name.values():
        if c["mirror_of"]:
            assert by_name[c["mirror_of"]]["split"] == c["split"]
        if c["source_dataset"] == "cmu_asfamc":
            assert (c["split"] == "heldout") == c["cmu_take"].startswith("03_")
    assert by_name["cmubvh_131_03"]["split"] == "heldout"
    assert by_name["humanoid3d_jog"]["split"] == "heldout"
    assert by_name["humanoid3d_long_walk3_mirror"]["split"] == "heldout"
    assert by_name["cmu_01_01"]["split"] == "train"  # 01_01 is also an AMP clip (train)
    assert all(c["split"] == "train" for c in by_name.values() if c["source_dataset"] == "amp_cmu")


@needs_bank
def test_clips_and_mirror_augmentation(bank):
    held = bank.clips("heldout")
    both = bank.clips("heldout", mirror=True)
    assert len(both) == 2 * len(held)
    m, info = both[0]
    mm, minfo = both[1]
    assert minfo["mirrored"] and minfo["name"].endswith("@mirrored") and not info["mirrored"]
    assert m.rot6d.shape == (info["num_frames"], 24, 6) and m.fps == 30
    # Mirroring the mirror gives the clip back (FK positions).
    back = kin.motion_joints(kin.mirror_motion(mm))[0]
    np.testing.assert_allclose(np.asarray(back), np.asarray(kin.motion_joints(m)[0]), atol=1e-4)
    with pytest.raises(ValueError, match="split must be"):
        bank.clips("test")


@needs_bank
def test_bank_clips_stand_on_floor(bank):
    from mjxmocap.motion import retarget as rt

    m = bank.motion("cmu_02_01")  # a walk
    pos = np.asarray(kin.motion_joints(m)[0])
    soles = rt.sole_heights(pos)
    assert abs(np.percentile(soles.min(-1), 10)) < 0.02  # one foot is on the floor most of the time
    assert soles.min() > -0.05


def test_corrupt_bank_is_rejected(tmp_path):
    np.savez_compressed(tmp_path / "bank.npz", root_trans=np.zeros((5, 3), np.float32),
                        quat=np.zeros((5, 24, 4), np.float32), clip_start=np.array([0, 2]), clip_len=np.array([2, 2]))
    (tmp_path / "manifest.json").write_text(json.dumps({"clips": [{"name": "a", "num_frames": 2},
                                                                   {"name": "b", "num_frames": 2}]}))
    with pytest.raises(ValueError, match="do not tile"):
        bank_mod.read_bank(tmp_path)
    with pytest.raises(ValueError, match="no motion bank"):
        bank_mod.read_bank(tmp_path / "missing")


def test_split_helpers():
    clips = [
        {"name": "humanoid3d_long_walk3", "dataset": "deepmimic", "mirror_of": None, "same_motion_as": None,
         "cmu_take": None},
        {"name": "humanoid3d_long_walk3_mirror", "dataset": "deepmimic", "mirror_of": "humanoid3d_long_walk3",
         "same_motion_as": None, "cmu_take": None},
        {"name": "cmu_03_02", "dataset": "cmu_asfamc", "mirror_of": None, "same_motion_as": None,
         "cmu_take": "03_02"},
    ]
    for c in clips:
        c["split"] = build.split_of(c)
    assert [c["split"] for c in clips] == ["heldout", "heldout", "heldout"]
    build.check_split(clips)
    clips[1]["split"] = "train"
    with pytest.raises(ValueError, match="different split sides"):
        build.check_split(clips)


@needs_bank
def test_show_png_and_unknown_clip(tmp_path):
    out = show.show("humanoid3d_jog", tmp_path / "jog.png")
    assert out.stat().st_size > 10_000
    with pytest.raises(ValueError, match="available clips: .*cmu_01_01"):
        show.show("no_such_clip", tmp_path / "x.png")


def test_show_on_tmp_bank(tmp_path):
    # A tiny bank (2 frames of rest pose) renders to mp4 through OpenCV.
    q = np.zeros((3, 24, 4), np.float32)
    q[..., 0] = 1
    np.savez_compressed(tmp_path / "bank.npz", root_trans=np.tile(np.float32([0, 0, 0.96]), (3, 1)), quat=q,
                        clip_start=np.array([0]), clip_len=np.array([3]))
    (tmp_path / "manifest.json").write_text(json.dumps({"fps": 30, "shape": [1.7, 1, 1, 1, 70],
                                                        "clips": [{"name": "rest", "num_frames": 3}]}))
    out = show.show("rest", tmp_path / "rest.mp4", bank_path=tmp_path)
    assert out.stat().st_size > 1000
