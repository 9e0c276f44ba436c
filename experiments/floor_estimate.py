"""How well the capture's floor estimate finds the floor, on held-out clips with a known camera.

    python -m experiments.floor_estimate [--seeds 0,1,2] [--lengths 45,90,300]
        [--variants default,before,...] [--capture default,before] [--out experiments/results/floor_estimate.json]

Without a calibration, ``mjxmocap.infer`` fits the floor plane to the feet
of the VAE mean's camera-frame estimate (``capture.world.estimate_floor``),
and the physics runs in the world that plane defines. The batch evaluation
(``mjxmocap.evaluate``) gives the capture the true camera, so it does not
measure this step. Here, for every flat-floor held-out clip of the bank
(not mirrored), synthetic detections from the evaluation's random static
camera (the seed draws the camera and the detector noise), the first
``length`` frames, the same kinematic estimate and floor fit as ``infer``:

- ``tilt_deg``: angle between the estimated and the true floor normal
  (gravity's direction in the physics); split into the part about the
  camera's x axis (``pitch_err_deg``, signed: + = the estimate looks more
  downward) and about its viewing axis (``roll_err_deg``);
- ``height_err_m``: estimated minus true camera height above the floor;
- ``floor_at_person_mm``: mean |height of the estimated floor - the true
  floor| under the person's true soles over the clip: the floor the
  simulated humanoid stands on, against the one the person stood on;
- ``stance_frames``: frames the fit used.

With ``--capture``, it also runs ``mjxmocap.evaluate``'s bank table (full
mode, the capture defaults) per seed with the true camera and with the
floor of each listed variant (``evaluate.with_estimated_world``), metrics
in the true world: what a user without a calibration gets.

Per (variant, length): means and medians over clips and seeds, and the
share of fits tilted more than 5 degrees. Variants (``VARIANTS``): the
default estimator, the one before 2026-12-18 (the single lowest sole point
per frame of the unfiltered estimate, no level-camera prior, every frame
for the up prior, one plain fit), and the default with each of its parts
taken out (``no_prior_boost``: the default of 2026-12-18, night, whose prior
did not weigh more when few stance points are found). Writes the JSON and a plot
beside it (.png).
"""

from __future__ import annotations

import os

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_enable_concurrency_optimized_scheduler=false")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from experiments import _heldout as H  # noqa: E402
from mjxmocap import evaluate as capeval  # noqa: E402
from mjxmocap.camera import camera_center  # noqa: E402
from mjxmocap.capture import pipeline as P  # noqa: E402
from mjxmocap.capture import world  # noqa: E402
from mjxmocap.vision import features as feat  # noqa: E402

OUT = os.path.join(P.REPO, "experiments", "results", "floor_estimate.json")
FIGS = ("tilt_deg", "pitch_err_deg", "roll_err_deg", "height_err_m", "floor_at_person_mm", "stance_frames")


def floor_errors(fit: dict, cam, joints_cam: np.ndarray, gt_soles_w: np.ndarray) -> dict:
    """The errors of one floor fit against the true camera ``cam`` (module doc).

    joints_cam [T, 24, 3] the estimate (camera frame; its first pelvis is the world origin of
    ``world_camera``), gt_soles_w [T, 4, 3] the person's true sole landmarks (world, z up)."""
    R, t = np.asarray(cam.R, np.float64), np.asarray(cam.t, np.float64)
    n_true = R[:, 2]  # world z in camera coordinates
    n = np.asarray(fit["normal"], np.float64)
    tilt = float(np.degrees(np.arccos(np.clip(n @ n_true, -1.0, 1.0))))
    # signed tilt about the camera's x axis (pitch) and z axis (roll): the normals' angles in
    # the y-z and x-y planes of the camera
    pitch = float(np.degrees(np.arctan2(-n[2], -n[1]) - np.arctan2(-n_true[2], -n_true[1])))
    roll = float(np.degrees(np.arctan2(n[0], -n[1]) - np.arctan2(n_true[0], -n_true[1])))
    h_true = float(camera_center(cam)[2])
    # the true soles in the camera frame, then their height above the estimated plane
    soles_c = gt_soles_w @ R.T + t
    est_h = soles_c @ n + fit["offset"]  # height above the estimated floor
    true_h = gt_soles_w[..., 2]
    low = np.argmin(true_h, axis=1)  # the lowest true sole per frame: on or near the floor
    idx = np.arange(len(low))
    at_person = 1000 * np.abs(est_h[idx, low] - true_h[idx, low]).mean()
    return {"tilt_deg": tilt, "pitch_err_deg": pitch, "roll_err_deg": roll,
            "height_err_m": float(fit["offset"]) - h_true, "floor_at_person_mm": float(at_person),
            "stance_frames": int(fit["stance_frames"])}  # fmt: skip


# estimate_floor's keywords per variant: the shipped default, the estimator before 2026-12-18,
# and the default with one of its parts taken out
VARIANTS = {
    "default": {},
    "before": {"smooth_sigma": 0.0, "roll_weight": 0.0, "upright_deg": 180.0, "robust_iters": 0, "per_foot": False,
               "prior_points": 0.0},
    "no_filter": {"smooth_sigma": 0.0},
    "lowest_point_only": {"per_foot": False},
    "no_level_prior": {"roll_weight": 0.0},
    "all_frames_for_up": {"upright_deg": 180.0},
    "no_robust_fit": {"robust_iters": 0},
    "no_prior_boost": {"prior_points": 0.0},  # the default of 2026-12-18 (night)
}


def run(seeds, lengths, variants) -> dict:
    from mjxmocap.body import kinematics as kin
    from mjxmocap.body import rotations as rot

    models, params = P.load_models(**P.default_model_paths())
    joints_fn = jax.jit(P.make_kinematic_joints(models))
    W, S = models.window, int(P.default_config().stride)
    off, lm = feat.default_offsets(np.asarray(models.spec.shape))
    rows = []
    selected = capeval.select_bank_clips()
    for seed in seeds:
        clips = capeval.bank_clips(models, max(lengths), seed, selected=selected)
        for (_, m, _), c in zip(selected, clips, strict=True):
            cam = c["camera"]
            T_all = len(c["kp2d"])
            pos, glob = kin.forward_kinematics(rot.rot6d_to_matrix(jnp.asarray(m.rot6d[:T_all])),
                                               jnp.asarray(m.root_trans[:T_all]), jnp.asarray(off))  # fmt: skip
            soles_w = np.asarray(kin.landmarks_from_joints(pos, glob, jnp.asarray(lm)))[:, world.SOLE_LANDMARKS]
            for length in lengths:
                T = min(length, T_all)
                nw = P.padded_windows(T, W, S)
                kw, cw = P.window_batch(c["kp2d"][:T], c["conf"][:T], W, S, nw)
                J, L = (P.stitch(np.asarray(a), T, S) for a in joints_fn(params["vae"], kw, cw, cam))
                for v in variants:
                    fit = world.estimate_floor(J, L, 30.0, **VARIANTS[v])
                    err = floor_errors(fit, cam, J, soles_w[:T])
                    rows.append({"clip": c["name"], "seed": seed, "length": length, "frames": T, "variant": v,
                                 "up_prior_from": fit["up_prior_from"], **err})  # fmt: skip
            last = [r for r in rows[-len(lengths) * len(variants) :] if r["variant"] == variants[0]]
            cells = [f"{r['length']}: {r['tilt_deg']:.1f} deg, {r['floor_at_person_mm']:.0f} mm" for r in last]
            print(f"  seed {seed} {c['name']} ({variants[0]}): " + ", ".join(cells), flush=True)
    summary = {}
    for v in variants:
        for length in lengths:
            rs = [r for r in rows if r["variant"] == v and r["length"] == length]
            s = {f"{f}_mean": float(np.mean([abs(r[f]) if f != "stance_frames" else r[f] for r in rs])) for f in FIGS}
            s.update({f"{f}_median": float(np.median([abs(r[f]) for r in rs])) for f in FIGS if f != "stance_frames"})
            s["tilted_over_5deg"] = float(np.mean([r["tilt_deg"] > 5 for r in rs]))
            s["fits"] = len(rs)
            summary[f"{v}/length={length}"] = s
    return {"rows": rows, "summary": summary, "seeds": list(seeds), "lengths": list(lengths),
            "variants": list(variants), "variant_keywords": {v: VARIANTS[v] for v in variants},
            "note": "errors are absolute in the means and medians"}  # fmt: skip


CAPTURE_FIGS = ("mpjpe_mm", "pa_mpjpe_mm", "w_mpjpe_mm", "e_s_mm", "e_s_tracked_mm", "foot_sliding_mm",
                "penetration_mm", "success_frames")  # fmt: skip


def run_capture(seeds, variants, max_frames: int = 300, batch: int = 16) -> dict:
    """``mjxmocap.evaluate``'s bank table (full mode) with the true camera and with each variant's floor."""
    models, params = P.load_models(**P.default_model_paths())
    cfg = P.default_config().copy_and_resolve_references()
    runs = {}
    for seed in seeds:
        clips = capeval.bank_clips(models, max_frames, seed)
        for v in ("true_camera", *variants):
            cl = clips if v == "true_camera" else capeval.with_estimated_world(models, params, clips, **VARIANTS[v])
            t = time.time()
            r = capeval.evaluate_mode(models, params, cl, cfg, batch, seed)
            runs[f"seed={seed}/{v}"] = {"seed": seed, "world": v, "overall": r["overall"], "wall_s": time.time() - t,
                                        "clips": [{k: c[k] for k in ("clip", "frames", "floor", "sim") if k in c}
                                                  for c in r["clips"]]}  # fmt: skip
            o = r["overall"]["sim"]
            print(f"  capture, seed {seed}, {v}: " + ", ".join(f"{f} {o[f]:.3f}" for f in CAPTURE_FIGS), flush=True)
    mean = {v: {f: float(np.mean([runs[f"seed={s}/{v}"]["overall"]["sim"][f] for s in seeds])) for f in CAPTURE_FIGS}
            for v in ("true_camera", *variants)}  # fmt: skip
    return {"runs": runs, "mean_over_seeds": mean}


def plot(res: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (("tilt_deg", "floor tilt error (deg)"), ("height_err_m", "camera height error (m)"),
              ("floor_at_person_mm", "floor error under the person (mm)"))  # fmt: skip
    fig, ax = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6))
    for a, (f, title) in zip(ax, panels, strict=True):
        for v in res["variants"][:2]:
            data = [[abs(r[f]) for r in res["rows"] if r["variant"] == v and r["length"] == n]
                    for n in res["lengths"]]  # fmt: skip
            line = a.plot(res["lengths"], [np.median(d) for d in data], "o-", label=f"{v}: median")[0]
            a.plot(res["lengths"], [np.percentile(d, 90) for d in data], "x--", color=line.get_color(),
                   label=f"{v}: 90th percentile")  # fmt: skip
        a.set_title(title, fontsize=10)
        a.set_xlabel("clip length (frames at 30 fps)")
        a.set_xscale("log")
    ax[0].legend(fontsize=7)
    fig.suptitle("floor estimate from the VAE mean's feet, held-out clips, synthetic detections")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--lengths", default="45,90,300", help="clip lengths (frames at 30 fps) to fit on")
    ap.add_argument("--variants", default=",".join(VARIANTS), help=f"among {', '.join(VARIANTS)} (default: all)")
    ap.add_argument("--capture", default="", help="also run the bank's capture evaluation (full mode) with the "
                    "true camera and these variants' floors (comma-separated; slow: ~2.5 min each on 2 cores)")
    ap.add_argument("--out", default=OUT)
    a = ap.parse_args(argv)
    t0 = time.time()
    try:
        seeds, lengths = H.parse_list(a.seeds, int), H.parse_list(a.lengths, int)
        variants = H.parse_list(a.variants)
        capture = H.parse_list(a.capture)
        if not seeds or not lengths or min(lengths) < 16 or not variants or set(variants + capture) - set(VARIANTS):
            raise ValueError(f"at least one seed, lengths of 16 frames or more, variants among {', '.join(VARIANTS)}")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    res = run(seeds, lengths, variants)
    for k, s in res["summary"].items():
        print(f"{k}: tilt {s['tilt_deg_mean']:.1f} (median {s['tilt_deg_median']:.1f}) deg, "
              f"pitch {s['pitch_err_deg_mean']:.1f}, roll {s['roll_err_deg_mean']:.1f}, "
              f"height {s['height_err_m_mean']:.2f} m, under the person {s['floor_at_person_mm_mean']:.0f} mm "
              f"(median {s['floor_at_person_mm_median']:.0f}), "
              f"> 5 deg: {100 * s['tilted_over_5deg']:.0f} %")  # fmt: skip
    if capture:
        res["capture"] = run_capture(seeds, capture)
        for v, m in res["capture"]["mean_over_seeds"].items():
            print(f"capture, {v}: " + ", ".join(f"{f} {x:.3f}" for f, x in m.items()))
    H.write_result(res, a.out, "experiments.floor_estimate", argv, t0, plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
