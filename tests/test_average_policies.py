"""Weight averaging of checkpoints of one run (experiments/gpu/average_policies.py): numpy only, tiny nets."""

import json

import numpy as np
import pytest
from flax import serialization

from experiments.gpu import average_policies as ap


def _state(rng, scale=1.0, hidden=4, value=True):
    norm = {"count": {"hi": np.uint32(0), "lo": np.uint32(7)}, "mean": rng.normal(size=3).astype(np.float32),
            "std": np.abs(rng.normal(size=3)).astype(np.float32) + 0.5, "std_eps": np.float32(0),
            "summed_variance": np.ones(3, np.float32)}  # fmt: skip
    pol = {"params": {"hidden_0": {"kernel": (scale * rng.normal(size=(3, hidden))).astype(np.float32),
                                   "bias": np.zeros(hidden, np.float16)}}}  # fmt: skip
    s = {"0": norm, "1": pol}
    if value:
        s["2"] = {"params": {"hidden_0": {"kernel": rng.normal(size=(3, 2)).astype(np.float16)}}}
    return s


def test_networks_are_averaged_and_the_normaliser_is_the_last_ones():
    rng = np.random.default_rng(0)
    a, b, c = _state(rng), _state(rng), _state(rng)
    avg, rep = ap.average_states([a, b, c])
    k = [s["1"]["params"]["hidden_0"]["kernel"] for s in (a, b, c)]
    np.testing.assert_allclose(avg["1"]["params"]["hidden_0"]["kernel"], (k[0] + k[1] + k[2]) / 3, rtol=1e-6)
    v = [s["2"]["params"]["hidden_0"]["kernel"].astype(np.float32) for s in (a, b, c)]
    np.testing.assert_allclose(avg["2"]["params"]["hidden_0"]["kernel"], np.mean(v, 0), rtol=1e-6)
    assert avg["2"]["params"]["hidden_0"]["kernel"].dtype == np.float32  # averaged in float32 whatever came in
    assert avg["0"] is c["0"] and rep["normaliser_from"] == 2 and rep["networks"] == ["1", "2"]
    assert len(rep["relative_distance_to_mean"]) == 3 and min(rep["relative_distance_to_mean"]) > 0
    # one checkpoint, or the same twice: itself, at distance 0
    same, rep1 = ap.average_states([a, a])
    np.testing.assert_array_equal(same["1"]["params"]["hidden_0"]["kernel"], k[0])
    assert rep1["relative_distance_to_mean"] == [0.0, 0.0] and rep1["normaliser_mean_shift_in_std"] == 0.0
    # a checkpoint without a value network: only the policy is averaged
    avg_p, rep_p = ap.average_states([a, _state(rng, value=False)])
    assert "2" not in avg_p and rep_p["networks"] == ["1"]


def test_other_networks_are_refused():
    rng = np.random.default_rng(1)
    with pytest.raises(ValueError, match="one run"):
        ap.average_states([_state(rng), _state(rng, hidden=5)])
    with pytest.raises(ValueError, match="at least one"):
        ap.average_states([])


def test_cli_writes_a_checkpoint_export_policy_takes(tmp_path, capsys):
    from mjxmocap.physics.train import export_policy

    rng = np.random.default_rng(2)
    paths = []
    for i, steps in enumerate((100, 200)):
        p = tmp_path / f"c{i}.msgpack"
        p.write_bytes(serialization.msgpack_serialize(_state(rng, scale=i + 1.0)))
        (tmp_path / f"c{i}.json").write_text(json.dumps({"total_env_steps": steps, "seed": i}))
        paths.append(str(p))
    out = tmp_path / "avg" / "avg.msgpack"
    assert ap.main([*paths, "--out", str(out)]) == 0
    meta = json.loads(out.with_suffix(".json").read_text())
    assert [m["env_steps"] for m in meta["averaged_from"]] == [100, 200] and meta["seed"] == 1  # the last's JSON
    assert "distance to the mean" in capsys.readouterr().out
    export_policy(str(out), str(tmp_path / "ship" / "tracking_policy.msgpack"))
    shipped = serialization.msgpack_restore((tmp_path / "ship" / "tracking_policy.msgpack").read_bytes())
    assert shipped["1"]["params"]["hidden_0"]["kernel"].dtype == np.float16 and "2" not in shipped
    # user mistakes: an error line and exit code 2, no traceback
    assert ap.main([paths[0], "--out", str(out)]) == 2
    assert ap.main([paths[0], str(tmp_path / "missing.msgpack"), "--out", str(out)]) == 2
    assert ap.main([*paths, "--out", str(tmp_path / "avg.npz")]) == 2
    (tmp_path / "bad.msgpack").write_bytes(serialization.msgpack_serialize({"x": np.zeros(2)}))
    assert ap.main([paths[0], str(tmp_path / "bad.msgpack"), "--out", str(out)]) == 2
    (tmp_path / "text.msgpack").write_text("not msgpack at all")
    assert ap.main([paths[0], str(tmp_path / "text.msgpack"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "text.msgpack: not a msgpack checkpoint" in err
    assert "two or more" in err and "no such checkpoint" in err and "expected a .msgpack" in err
    assert "not a policy checkpoint" in err
