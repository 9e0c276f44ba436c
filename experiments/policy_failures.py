"""How a tracking policy loses a clip: the state at the moment it first fails.

    python -m experiments.policy_failures [--policy assets/policy/tracking_policy.msgpack]
        [--splits train,heldout] [--max-frames 300] [--physics mujoco_c|mjx] [--out JSON]

Every clip of each split (no mirrors, grounded references as the policy was
trained) is tracked from its first frame with the deterministic policy on
clean references, as ``mjxmocap.physics.evaluate`` does. At two moments:

- ``term``: the first frame where any body is further than the policy's
  training termination distance from the reference (its
  ``env.termination_distance``: 0.25 m up to the 48.8 M policy, 0.5 m
  since; where a training episode would have ended);
- ``fail``: the first frame of the evaluation's failure (mean body distance
  > 0.5 m),

it records what was wrong: the root's horizontal error, split into the part
along the reference's direction of travel (negative = behind it) and the part
across it; the pelvis height error (negative = lower); the pose error once
the root is aligned (mean and max over bodies, root-relative positions); and
which body was furthest. Medians and means over clips go to the JSON, so the
question "does it lose the pose, its balance, or its place?" has a measured
answer. MuJoCo C is the default engine: the same model, about 12x faster
than MJX on a CPU (the shipped policy scores alike on both; README).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import numpy as np  # noqa: E402

from mjxmocap.body import humanoid as hu  # noqa: E402
from mjxmocap.body import skeleton as sk  # noqa: E402
from mjxmocap.jsonio import dump_json  # noqa: E402
from mjxmocap.physics import cphysics  # noqa: E402
from mjxmocap.physics import env as envlib  # noqa: E402
from mjxmocap.physics import evaluate as ev  # noqa: E402
from mjxmocap.physics import train as trainlib  # noqa: E402

OUT = os.path.join(ev.REPO, "experiments", "results", "policy_failures.json")


def failure_state(pos: np.ndarray, ref_pos: np.ndarray, ref_root_vel: np.ndarray, t: int) -> dict:
    """What was wrong at frame ``t``: pos, ref_pos [T, 24, 3] world; ref_root_vel [T, 3]."""
    err = pos[t] - ref_pos[t]
    xy = err[0, :2]
    v = ref_root_vel[t, :2]
    speed = float(np.linalg.norm(v))
    if speed > 0.2:  # m/s: a direction of travel exists
        u = v / speed
        along, across = float(xy @ u), float(abs(u[0] * xy[1] - u[1] * xy[0]))
    else:
        along, across = float("nan"), float("nan")
    local = np.linalg.norm((pos[t] - pos[t, :1]) - (ref_pos[t] - ref_pos[t, :1]), axis=-1)
    dist = np.linalg.norm(err, axis=-1)
    return {
        "frame": int(t),
        "root_xy_m": float(np.linalg.norm(xy)),
        "root_along_travel_m": along,
        "root_across_travel_m": across,
        "ref_root_speed_m_s": speed,
        "pelvis_height_error_m": float(err[0, 2]),
        "pose_error_mean_m": float(local.mean()),
        "pose_error_max_m": float(local.max()),
        "furthest_body": sk.JOINT_NAMES[int(dist.argmax())],
    }


def _summary(rows: list[dict], key: str) -> dict:
    got = [r[key] for r in rows if r.get(key)]
    out = {"clips": len(got)}
    if not got:
        return out
    for k in ("frame", "root_xy_m", "root_along_travel_m", "root_across_travel_m", "pelvis_height_error_m",
              "pose_error_mean_m", "pose_error_max_m"):  # fmt: skip
        v = np.array([g[k] for g in got], float)
        v = v[np.isfinite(v)]
        out[k] = {"median": float(np.median(v)), "mean": float(v.mean())} if v.size else None
    along = np.array([g["root_along_travel_m"] for g in got], float)
    along = along[np.isfinite(along)]
    out["share_behind_reference"] = float((along < 0).mean()) if along.size else None
    bodies: dict[str, int] = {}
    for g in got:
        bodies[g["furthest_body"]] = bodies.get(g["furthest_body"], 0) + 1
    out["furthest_body_counts"] = dict(sorted(bodies.items(), key=lambda kv: -kv[1]))
    return out


def analyse(policy_path: str, splits=("train", "heldout"), max_frames: int = 300, physics: str = "mujoco_c",
            log=print) -> dict:  # fmt: skip
    cfg, params, obs_size, act_size, meta = ev.load_policy(policy_path)
    policy = trainlib.make_policy_fn(cfg, params, obs_size, act_size, deterministic=True)
    spec = hu.build(cfg.env.humanoid)
    term = float(cfg.env.termination_distance)
    res = {"policy": os.path.relpath(policy_path, ev.REPO), "policy_env_steps": meta.get("total_env_steps"),
           "physics": physics, "termination_distance_m": term, "success_distance_m": ev.SUCCESS_DISTANCE,
           "reference": "clean, grounded feet" if cfg.data.ground_feet else "clean", "splits": {}}  # fmt: skip
    for split in splits:
        # the clips as the evaluation judges them: as recorded (1x), whatever tempos the policy trained on
        ref, names = ev.judged_reference(cfg, spec, split, 1.0, max_frames)
        e = cfg.env.copy_and_resolve_references()
        e.noise.enabled, e.init_hinge_noise, e.physics = True, 0.0, physics
        env = envlib.TrackingEnv(ref, e, spec)
        t0 = time.time()
        run = ev.make_rollout(env, policy, int(np.max(np.asarray(ref.clip_len))) - 1)
        with cphysics.collect_warnings() as warned:  # a diverging clip: counted, not a line per step
            pos, _, frame = (np.asarray(x) for x in jax.block_until_ready(run(0.0, 0)))
        if warned:
            log(f"{split}: " + cphysics.warnings_line(warned))
        R, V = np.asarray(ref.body_pos), np.asarray(ref.body_vel)
        rows = []
        for c, name in enumerate(names):
            n = int(ref.clip_len[c]) - 1
            p, fr = pos[c, :n], frame[c, :n]
            r, rv = R[fr], V[fr][:, 0]
            dist = np.linalg.norm(p - r, axis=-1)
            row = {"clip": name, "steps": n}
            for key, over in (("term", dist.max(-1) > term), ("fail", dist.mean(-1) > ev.SUCCESS_DISTANCE)):
                idx = np.nonzero(over)[0]
                row[key] = failure_state(p, r, rv, int(idx[0])) if len(idx) else None
            rows.append(row)
        res["splits"][split] = {"clips": rows, "at_term": _summary(rows, "term"), "at_fail": _summary(rows, "fail"),
                                "wall_s": time.time() - t0, "mujoco_warnings": dict(warned)}  # fmt: skip
        s = res["splits"][split]["at_term"]
        if s["clips"]:
            log(f"{split}: {len(rows)} clips; past {term} m at frame {s['frame']['median']:.0f} (median): "
                f"root {1000 * s['root_xy_m']['median']:.0f} mm off in xy "
                f"({100 * (s['share_behind_reference'] or 0):.0f} % behind), pelvis "
                f"{1000 * s['pelvis_height_error_m']['median']:+.0f} mm, pose (root aligned) "
                f"{1000 * s['pose_error_mean_m']['median']:.0f} mm mean / {1000 * s['pose_error_max_m']['median']:.0f} "
                f"mm max")  # fmt: skip
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--policy", default=ev.DEFAULT_POLICY)
    ap.add_argument("--splits", default="train,heldout")
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--physics", default="mujoco_c", choices=("mjx", "mujoco_c"))
    ap.add_argument("--out", default=OUT)
    a = ap.parse_args(argv)
    try:
        res = analyse(a.policy, tuple(a.splits.split(",")), a.max_frames, a.physics)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    args = argv if argv is not None else sys.argv[1:]
    res.update(command=" ".join(["python -m experiments.policy_failures", *args]),
               host=platform.node(), cpus=os.cpu_count(), device=str(jax.devices()[0]))  # fmt: skip
    dump_json(a.out, res)  # a statistic over no frames is null, not NaN
    print("wrote", a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
