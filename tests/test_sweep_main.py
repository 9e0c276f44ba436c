"""The shared flow of the capture-sweep experiments' mains (experiments/_heldout.sweep_main), without a capture."""

import argparse
import json

import pytest

from experiments import _heldout as H
from experiments import foot_lock as FLX


def test_sweep_main_writes_the_sweep_then_adds_the_demo(tmp_path, capsys):
    out = tmp_path / "r.json"
    calls = []

    def sweep():
        calls.append("sweep")
        return {"mean_over_seeds": {"full/x=1": {"foot_sliding_mm": 10.5}}, "runs": {}}

    def demo(folder):
        calls.append("demo")
        return {"runs": {"x=1": {"foot_sliding_mm": 16.8, "setting": "3"}}}

    def plot(res, png):
        open(png, "w").write("png")

    args = argparse.Namespace(out=str(out), demo=False, demo_only=True)
    assert H.sweep_main(args, "experiments.t", [], sweep, demo, plot) == 2  # nothing to add the demo to
    assert "needs an existing --out" in capsys.readouterr().err and not calls
    args.demo_only = False
    assert H.sweep_main(args, "experiments.t", ["--x"], sweep, demo, plot) == 0
    res = json.loads(out.read_text())
    assert calls == ["sweep"] and "demo" not in res and res["command"] == "python -m experiments.t --x"
    assert (tmp_path / "r.png").read_text() == "png" and res["machine"]["cpu_count"] > 0
    args.demo_only = True  # the demo added to the result written before; the sweep not run again
    assert H.sweep_main(args, "experiments.t", ["--demo-only"], sweep, demo, plot) == 0
    res = json.loads(out.read_text())
    assert calls == ["sweep", "demo"] and res["demo"]["runs"]["x=1"]["foot_sliding_mm"] == 16.8
    assert res["mean_over_seeds"]["full/x=1"]["foot_sliding_mm"] == 10.5
    assert "demo x=1: foot_sliding_mm 16.8, setting 3" in capsys.readouterr().out


def test_foot_lock_experiment_settings():
    assert FLX.parse_settings("off,3,6") == ["off", "3", "6"]
    assert FLX.config_of("off", 4)[0] is False and FLX.config_of("6", 0) == (True, 6, 0)
    for bad in ("on", "-1", ""):
        with pytest.raises(ValueError, match="--settings"):
            FLX.parse_settings(bad)
    assert FLX.main(["--settings", "sometimes"]) == 2
