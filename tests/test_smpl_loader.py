"""SMPL loader on small synthetic files (npz and chumpy-style pkl), and pickle safety."""

import os
import pickle
import sys
import types

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.sparse

from mjxmocap.body import skeleton as sk
from mjxmocap.body import smpl

J = sk.NUM_JOINTS
V = 2 * J  # two vertices per joint
DELTA = np.array([0.01, 0.02, 0.03])


def _ours_to_smpl(p):
    # ours = (smpl_z, smpl_x, smpl_y)  <=>  smpl = (ours_y, ours_z, ours_x).
    return p[..., [1, 2, 0]]


def _arrays():
    """Joint j sits at the middle of vertices 2j, 2j+1 (J_regressor 0.5, 0.5)."""
    joints = _ours_to_smpl(sk.rest_positions())
    vt = np.empty((V, 3))
    vt[0::2], vt[1::2] = joints + DELTA, joints - DELTA
    jr = np.zeros((J, V))
    jr[np.arange(J), 2 * np.arange(J)] = 0.5
    jr[np.arange(J), 2 * np.arange(J) + 1] = 0.5
    sd = np.zeros((V, 3, 3))
    sd[:, 1, 0] = 0.1  # beta 0 lifts everything 0.1 m along SMPL y (up)
    sd[:, :, 1] = vt  # beta 1 scales about the origin by (1 + beta 1)
    kt = np.stack([np.where(sk.PARENTS < 0, 2**32 - 1, sk.PARENTS), np.arange(J)]).astype(np.int64)
    w = np.zeros((V, J))
    w[np.arange(V), np.arange(V) // 2] = 1.0
    return {
        "v_template": vt,
        "shapedirs": sd,
        "posedirs": np.zeros((V, 3, 207)),
        "J_regressor": jr,
        "kintree_table": kt,
        "weights": w,
        "f": np.array([[0, 1, 2], [2, 3, 4]], dtype=np.uint32),
    }


def _check_model(model):
    a = _arrays()
    np.testing.assert_allclose(model.v_template, a["v_template"])
    np.testing.assert_allclose(model.J_regressor, a["J_regressor"])
    np.testing.assert_allclose(model.shapedirs, a["shapedirs"])
    np.testing.assert_array_equal(model.parents, sk.PARENTS)
    np.testing.assert_array_equal(model.faces, a["f"])
    assert model.posedirs.shape == (V, 3, 207) and model.num_betas == 3


@pytest.fixture
def npz_path(tmp_path):
    p = tmp_path / "SMPL_NEUTRAL.npz"
    np.savez(p, **_arrays())
    return p


class _FakeCh:
    """Looks like chumpy.ch.Ch to pickle: state is its __dict__ with 'x' (and a set, as chumpy's)."""

    def __init__(self, x):
        self.x = x
        self._dirty_vars = {"x"}


_FakeCh.__module__, _FakeCh.__qualname__, _FakeCh.__name__ = "chumpy.ch", "Ch", "Ch"


class _FakeSelect:
    """A chumpy.reordering expression: no stored value."""

    def __init__(self, a):
        self.a = a


_FakeSelect.__module__, _FakeSelect.__qualname__, _FakeSelect.__name__ = "chumpy.reordering", "Select", "Select"


def _pickle_with_fake_chumpy(obj, protocol, monkeypatch):
    ch, ro = types.ModuleType("chumpy.ch"), types.ModuleType("chumpy.reordering")
    ch.Ch, ro.Select = _FakeCh, _FakeSelect
    with monkeypatch.context() as m:  # modules exist only while pickling
        m.setitem(sys.modules, "chumpy", types.ModuleType("chumpy"))
        m.setitem(sys.modules, "chumpy.ch", ch)
        m.setitem(sys.modules, "chumpy.reordering", ro)
        data = pickle.dumps(obj, protocol=protocol)
    assert "chumpy.ch" not in sys.modules
    return data


@pytest.fixture(params=[0, 2])
def pkl_path(tmp_path, monkeypatch, request):
    a = _arrays()
    d = dict(a)
    d["v_template"] = _FakeCh(a["v_template"])
    d["shapedirs"] = _FakeCh(a["shapedirs"])
    d["J_regressor"] = scipy.sparse.csc_matrix(a["J_regressor"])
    d["J"] = _FakeSelect(_FakeCh(np.zeros((J, 3))))  # extra keys are ignored
    d["bs_style"] = "lbs"
    p = tmp_path / "basicModel_neutral.pkl"
    p.write_bytes(_pickle_with_fake_chumpy(d, request.param, monkeypatch))
    return p


def test_load_npz(npz_path):
    _check_model(smpl.load_smpl_model(npz_path))


def test_load_pkl_with_chumpy_and_sparse(pkl_path):
    _check_model(smpl.load_smpl_model(pkl_path))


def test_joints_and_offsets_golden(npz_path):
    model = smpl.load_smpl_model(npz_path)
    joints0 = _ours_to_smpl(sk.rest_positions())
    # betas = 0: each joint is the mean of joint +- DELTA = the joint itself.
    np.testing.assert_allclose(smpl.smpl_joints(model, jnp.zeros(3)), joints0, atol=1e-6)
    # betas (0.3, 0.1): J = 1.1 J0 + 0.3 * (0, 0.1, 0) in SMPL's frame.
    expect = 1.1 * joints0 + np.array([0.0, 0.03, 0.0])
    np.testing.assert_allclose(smpl.smpl_joints(model, jnp.array([0.3, 0.1])), expect, atol=1e-5)
    # In our frame and order the offsets are ours x 1.1 (the lift cancels).
    off = smpl.skeleton_offsets_from_smpl(model, jnp.array([0.3, 0.1]))
    np.testing.assert_allclose(off, 1.1 * sk.scaled_offsets(), atol=1e-5)
    # Sanity of the axis map: l_hip is to the left (+y), l_knee below (-z).
    assert off[sk.JOINT_ID["l_hip"], 1] > 0 and off[sk.JOINT_ID["l_knee"], 2] < -0.3
    # Rest vertices in our frame: vertex 0 = pelvis + DELTA mapped (z, x, y).
    v = smpl.skinned_vertices_rest(model, jnp.zeros(3))
    np.testing.assert_allclose(v[0], sk.rest_positions()[0] + DELTA[[2, 0, 1]], atol=1e-6)
    with pytest.raises(ValueError, match="betas"):
        smpl.smpl_joints(model, jnp.zeros(4))


class _Evil:
    def __init__(self, cmd):
        self.cmd = cmd

    def __reduce__(self):
        return (os.system, (self.cmd,))


class _EvalEvil:
    def __reduce__(self):
        return (eval, ("1 + 1",))


@pytest.mark.parametrize("protocol", [0, 2, pickle.HIGHEST_PROTOCOL])
def test_malicious_pickle_is_refused(tmp_path, protocol):
    marker = tmp_path / "pwned"
    p = tmp_path / "evil.pkl"
    p.write_bytes(pickle.dumps({"v_template": _Evil(f"touch {marker}")}, protocol=protocol))
    with pytest.raises(ValueError, match="refusing"):
        smpl.load_smpl_model(p)
    assert not marker.exists()
    p.write_bytes(pickle.dumps([_EvalEvil()], protocol=protocol))
    with pytest.raises(ValueError, match=r"refusing .*\.eval"):
        smpl.load_smpl_model(p)


def test_malformed_files(tmp_path, npz_path):
    a = _arrays()
    bad = tmp_path / "missing.npz"
    np.savez(bad, **{k: v for k, v in a.items() if k != "weights"})
    with pytest.raises(ValueError, match="missing keys"):
        smpl.load_smpl_model(bad)
    smplh = tmp_path / "smplh.npz"
    np.savez(smplh, **{**a, "J_regressor": np.zeros((52, V))})
    with pytest.raises(ValueError, match="24"):
        smpl.load_smpl_model(smplh)
    nan = tmp_path / "nan.npz"
    np.savez(nan, **{**a, "v_template": np.full((V, 3), np.nan)})
    with pytest.raises(ValueError, match="non-finite"):
        smpl.load_smpl_model(nan)
    order = tmp_path / "order.npz"
    kt = a["kintree_table"].copy()
    kt[0, 4] = 2  # l_knee hanging from r_hip
    np.savez(order, **{**a, "kintree_table": kt})
    with pytest.raises(ValueError, match="parents"):
        smpl.load_smpl_model(order)
    trunc = tmp_path / "trunc.pkl"
    trunc.write_bytes(pickle.dumps(a, protocol=2)[:100])
    with pytest.raises(ValueError, match="pickle"):
        smpl.load_smpl_model(trunc)
    with pytest.raises(ValueError, match="format"):
        smpl.load_smpl_model(npz_path.rename(tmp_path / "model.json"))
    with pytest.raises(ValueError, match="no such"):
        smpl.load_smpl_model(tmp_path / "absent.npz")
