"""experiments/gpu/carry_in.py: what a device call sends, float16 carries, hiding and restoring."""

import json
import os
import subprocess

import numpy as np
import pytest
from flax import serialization

from experiments.gpu import carry_in


def _git(root, *args):
    subprocess.run(["git", "-C", str(root), *args], check=True, capture_output=True)


@pytest.fixture
def repo(tmp_path):
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "config", "user.email", "t@t")
    _git(tmp_path, "config", "user.name", "t")
    (tmp_path / ".gitignore").write_text("/.whl/\n/gpu_in/\n/.gpu_hidden/\n")
    for p, n in [("assets/models/vae.msgpack", 3000), ("assets/video/sports2d_demo.mp4", 5000), ("a.py", 100)]:
        (tmp_path / p).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / p).write_bytes(bytes(range(256)) * (n // 256) + b"x" * (n % 256))
    _git(tmp_path, "add", "-A")
    _git(tmp_path, "commit", "-qm", "init")
    (tmp_path / ".whl").mkdir()
    (tmp_path / ".whl" / "w.whl").write_bytes(b"w" * 700)
    (tmp_path / "new.txt").write_bytes(b"n" * 40)
    return tmp_path


def test_tree_bytes_counts_tracked_untracked_and_carried_but_not_other_ignored_files(repo):
    (repo / "gpu_in").mkdir()
    (repo / "gpu_in" / "c.msgpack").write_bytes(b"c" * 900)
    tracked = sum(os.path.getsize(repo / p) for p in [".gitignore", "assets/models/vae.msgpack",
                                                      "assets/video/sports2d_demo.mp4", "a.py"])  # fmt: skip
    size = carry_in.tree_bytes(str(repo), (".whl", "gpu_in"))
    assert size["tracked"] == tracked and size["untracked"] == 40
    assert size["carry"] == {".whl": 700, "gpu_in": 900}
    assert size["total"] == tracked + 40 + 1600 and size["fits"]
    # not carried: an ignored folder is not sent
    assert carry_in.tree_bytes(str(repo), (".whl",))["total"] == tracked + 40 + 700


def test_hide_and_restore_give_back_the_same_files_and_refuse_a_second_hide(repo):
    before = carry_in.tree_bytes(str(repo))["tracked"]
    data = (repo / "assets/video/sports2d_demo.mp4").read_bytes()
    moved = carry_in.hide(str(repo))
    assert moved == ["assets/models/vae.msgpack", "assets/video/sports2d_demo.mp4"]
    assert not (repo / "assets/video/sports2d_demo.mp4").exists()
    assert carry_in.tree_bytes(str(repo))["tracked"] == before - 8000
    with pytest.raises(carry_in.CarryError, match="restore"):
        carry_in.hide(str(repo))
    assert carry_in.restore(str(repo)) == moved
    assert (repo / "assets/video/sports2d_demo.mp4").read_bytes() == data
    assert not (repo / ".gpu_hidden").exists()
    assert carry_in.restore(str(repo)) == []


def test_restore_refuses_when_a_hidden_file_was_recreated_in_the_tree(repo):
    carry_in.hide(str(repo))
    (repo / "assets/models/vae.msgpack").write_bytes(b"other")
    with pytest.raises(carry_in.CarryError, match="both"):
        carry_in.restore(str(repo))


def test_carry_checkpoints_halves_policy_and_critic_and_keeps_the_normaliser(tmp_path):
    call = tmp_path / "call1"
    state = {"0": {"mean": np.arange(4, dtype=np.float32) / 3},
             "1": {"w": np.full((3, 2), 1 / 3, np.float32)}, "2": {"v": np.ones(5, np.float32) / 7}}  # fmt: skip
    (call / "policy_b").mkdir(parents=True)
    (call / "policy_b" / "policy_latest.msgpack").write_bytes(serialization.msgpack_serialize(state))
    (call / "policy_b" / "policy_latest.json").write_text(json.dumps({"total_env_steps": 123}))
    (written,) = carry_in.carry_checkpoints(str(call), str(tmp_path / "gpu_in"))
    assert written == str(tmp_path / "gpu_in" / "policy_b" / "policy_latest.msgpack")
    out = serialization.msgpack_restore((tmp_path / "gpu_in" / "policy_b" / "policy_latest.msgpack").read_bytes())
    assert out["0"]["mean"].dtype == np.float32 and np.array_equal(out["0"]["mean"], state["0"]["mean"])
    assert out["1"]["w"].dtype == np.float16 and out["2"]["v"].dtype == np.float16
    np.testing.assert_allclose(out["2"]["v"], 1 / 7, rtol=1e-3)
    meta = json.loads((tmp_path / "gpu_in" / "policy_b" / "policy_latest.json").read_text())
    assert meta["total_env_steps"] == 123 and meta["value_network"] == "float16"


def test_cli_says_what_is_wrong_without_a_traceback(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert carry_in.main([str(tmp_path / "empty")]) == 2
    assert "no policy/ or policy_b/" in capsys.readouterr().err
