"""A picture of the tracking policy's progress: training episodes and held-out scores against env steps.

    python -m experiments.plot_policy_progress [--policy assets/policy/tracking_policy.json]
        [--out docs/policy_progress.png]

Left: the training history stored in the shipped policy's JSON (2 M-step
windows of the GPU rounds it went through): mean episode length (frames
before the 0.5 m termination) and mean body error in those episodes.
Right: every held-out evaluation in ``experiments/results/policy_eval*.json``
that names its env steps (MJX, grounded clean and noisy references, 300
frames): mean body error before failure, with issue 3's 50 mm target drawn
in (the frames held are printed).
Third: the MuJoCo C evaluations that score both splits
(``policy_eval_mujoco_c*.json`` with ``train_clean`` and frame counts):
frames held on the training clips against the held-out clips, the picture
of what the policy learns for the clips it trains on and what carries over.
Candidates judged and not shipped (``policy_*M_eval_mujoco_c_speed1.json``,
e.g. the speeds recipe's) are markers beside the shipped policies' lines.
Nothing is measured here; the figures are read from files.
"""

from __future__ import annotations

import argparse
import glob
import json
import os

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def training_history(meta: dict) -> dict[str, list[float]]:
    """Env steps (M), episode length (frames) and body error (mm) of each history row."""
    rows = [r for r in meta.get("history", []) if "episode/length" in r and "episode/mean_err" in r]
    rows.sort(key=lambda r: r["step"])
    return {
        "steps_m": [r["step"] / 1e6 for r in rows],
        "length": [r["episode/length"] for r in rows],
        # episode/mean_err is summed over an episode's steps; per step in mm as physics.train's progress
        # line prints it (not imported from there: that would load jax and brax for a picture)
        "err_mm": [1000 * r["episode/mean_err"] / max(r["episode/length"], 1) for r in rows],
    }


def _first_per_step(rows: list[dict]) -> list[dict]:
    """Rows sorted by env steps; a checkpoint evaluated twice (a re-run) keeps its first file in name order."""
    seen, uniq = set(), []
    for r in sorted(rows, key=lambda r: r["steps_m"]):
        if r["steps_m"] not in seen:
            seen.add(r["steps_m"])
            uniq.append(r)
    return uniq


def heldout_evaluations(results_dir: str) -> list[dict]:
    """One row per MJX held-out evaluation with a step count (the PD-only baseline has none)."""
    out = []
    for path in sorted(glob.glob(os.path.join(results_dir, "policy_eval*.json"))):
        with open(path) as f:
            d = json.load(f)
        steps = d.get("policy_env_steps")
        splits = d.get("splits", {})
        if not steps or d.get("physics", "mjx") != "mjx" or "heldout_clean" not in splits:
            continue
        if d.get("speed", 1.0) != 1.0:  # clips played faster or slower (evaluate --speed): another test
            continue
        if not d.get("reference_ground_feet", False):  # the early ungrounded runs are judged otherwise
            continue
        # CPU runs 5 and 6 were branches that were not continued: drawn apart from the line
        name = os.path.basename(path)
        row = {"file": name, "steps_m": steps / 1e6, "branch": "cpu_run" in name or "cpu_c" in name}
        for kind in ("clean", "noisy"):
            o = splits.get(f"heldout_{kind}", {}).get("overall")
            if o:  # older files lack the frame count
                row[kind] = (o.get("mean_frames_before_failure"), o["mean_body_error_mm"])
        out.append(row)
    return _first_per_step(out)


# candidates judged and not shipped (experiments/gpu/judge_candidate.sh's tracking files, copied as
# policy_<recipe>_<steps>M_eval_mujoco_c_speed1.json): drawn beside the shipped line, not on it
BRANCH_GLOB = "policy_*M_eval_mujoco_c_speed1.json"


def train_vs_heldout(results_dir: str, pattern: str = "policy_eval*.json", per_step: bool = True) -> list[dict]:
    """One row per MuJoCo C evaluation of both splits: frames held, clean and noisy, train and held-out.

    ``pattern``: the files to read (default the shipped policies' evaluations; ``BRANCH_GLOB`` the
    judged candidates'). ``per_step``: one row per step count (a re-run keeps its first file);
    False keeps every file, for candidates of different recipes at the same steps (an A/B)."""
    out = []
    for path in sorted(glob.glob(os.path.join(results_dir, pattern))):
        with open(path) as f:
            d = json.load(f)
        splits = d.get("splits", {})
        steps = d.get("policy_env_steps")
        if not steps or d.get("physics") != "mujoco_c" or not d.get("reference_ground_feet", False):
            continue
        if d.get("speed", 1.0) != 1.0:
            continue
        names = [f"{s}_{k}" for s in ("train", "heldout") for k in ("clean", "noisy")]
        if not all("mean_frames_before_failure" in splits.get(n, {}).get("overall", {}) for n in names):
            continue  # older files score one split, or lack the frame count
        row = {"file": os.path.basename(path), "steps_m": steps / 1e6}
        row.update({n: splits[n]["overall"]["mean_frames_before_failure"] for n in names})
        out.append(row)
    return _first_per_step(out) if per_step else sorted(out, key=lambda r: (r["steps_m"], r["file"]))


def promote_shipped(meta: dict, splits: list[dict], branches: list[dict]) -> tuple[list[dict], list[dict]]:
    """Candidates that were shipped later go on the shipped line: (splits, branches) with them moved.

    A candidate's tracking file keeps its judge's name (a training config may read it), so which
    one was shipped is what the shipped policy's JSON says: the files it lists under
    ``scores.mujoco_c_300_frames``. Other steps already on the line keep their own file."""
    named = {os.path.basename(p) for p in (meta.get("scores") or {}).get("mujoco_c_300_frames", [])}
    on_line = {r["steps_m"] for r in splits}
    moved = [r for r in branches if r["file"] in named and r["steps_m"] not in on_line]
    rest = [r for r in branches if r not in moved]
    return sorted(splits + moved, key=lambda r: r["steps_m"]), rest


def _finish(ax, ylabel: str, title: str) -> None:
    """Env steps along x, the y axis from 0, a grid and the legend: the right-hand panels' frame."""
    ax.set_xlabel("env steps (M)")
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, None)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)


def plot(meta: dict, evals: list[dict], out: str, splits: list[dict] | None = None,
         branches: list[dict] | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = training_history(meta)
    splits = splits or []
    fig, axes = plt.subplots(1, 3 if splits else 2, figsize=(18 if splits else 12, 4.5))
    a, b = axes[0], axes[1]
    a.plot(h["steps_m"], h["length"], "o-", color="tab:blue", ms=3, label="episode length (frames)")
    a.set_xlabel("env steps (M)")
    a.set_ylabel("training episode length (frames)", color="tab:blue")
    a2 = a.twinx()
    a2.plot(h["steps_m"], h["err_mm"], "s-", color="tab:red", ms=3, label="body error (mm)")
    a2.set_ylabel("training body error (mm)", color="tab:red")
    a.set_title(f"training, {len(h['steps_m'])} windows of 2 M steps (shipped policy's JSON)")
    a.grid(alpha=0.3)
    for kind, style in (("clean", "o-"), ("noisy", "s--")):
        pts = [(r["steps_m"], r[kind]) for r in evals if kind in r and not r["branch"]]
        line = b.plot([p[0] for p in pts], [p[1][1] for p in pts], style, label=f"held-out body error, {kind}")
        side = [(r["steps_m"], r[kind]) for r in evals if kind in r and r["branch"]]
        b.plot([p[0] for p in side], [p[1][1] for p in side], "x", color=line[0].get_color(), ms=8,
               label=f"{kind}, CPU branches not continued")
    b.axhline(50, color="k", lw=1, ls=":", label="issue 3 target: 50 mm")
    _finish(b, "mean body error before failure (mm)", "held-out clips, MJX, 300 frames (results/policy_eval*.json)")
    if splits:
        c = axes[2]
        xs = [r["steps_m"] for r in splits]
        for name, style, color in (("train_clean", "o-", "tab:green"), ("train_noisy", "s--", "tab:green"),
                                   ("heldout_clean", "o-", "tab:purple"), ("heldout_noisy", "s--", "tab:purple")):
            c.plot(xs, [r[name] for r in splits], style, color=color, label=name.replace("_", ", "))
            if branches:  # judged candidates, not shipped: markers off the line
                c.plot([r["steps_m"] for r in branches], [r[name] for r in branches], "x" if "clean" in name else "+",
                       color=color, ms=9, label=name.replace("_", ", ") + ", candidates not shipped")  # fmt: skip
        _finish(c, "mean frames held before failure (of 300)",
                "training vs held-out clips, MuJoCo C (policy_eval_mujoco_c*)")
    fig.tight_layout()
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default=os.path.join(REPO, "assets", "policy", "tracking_policy.json"))
    ap.add_argument("--results", default=os.path.join(REPO, "experiments", "results"))
    ap.add_argument("--out", default=os.path.join(REPO, "docs", "policy_progress.png"))
    a = ap.parse_args(argv)
    if not os.path.isfile(a.policy):
        ap.error(f"--policy: {a.policy} not found (the policy's JSON, beside its .msgpack)")
    with open(a.policy) as f:
        meta = json.load(f)
    evals = heldout_evaluations(a.results)
    splits = train_vs_heldout(a.results)
    branches = train_vs_heldout(a.results, BRANCH_GLOB, per_step=False)
    splits, branches = promote_shipped(meta, splits, branches)
    plot(meta, evals, a.out, splits, branches)
    for r in evals:
        cells = [f"{k} {r[k][1]:6.1f} mm" + (f" / {r[k][0]:5.1f} frames" if r[k][0] is not None else "")
                 for k in ("clean", "noisy") if k in r]
        print(f"{r['steps_m']:7.1f} M  " + "  ".join(cells) + f"  ({r['file']}{', branch' if r['branch'] else ''})")
    for r in splits:
        print(f"{r['steps_m']:7.1f} M  MuJoCo C frames held: train {r['train_clean']:5.1f} clean, "
              f"{r['train_noisy']:5.1f} noisy; held-out {r['heldout_clean']:5.1f} clean, "
              f"{r['heldout_noisy']:5.1f} noisy  ({r['file']})")
    for r in branches:
        print(f"{r['steps_m']:7.1f} M  candidate, not shipped: train {r['train_clean']:5.1f} clean, "
              f"{r['train_noisy']:5.1f} noisy; held-out {r['heldout_clean']:5.1f} clean, "
              f"{r['heldout_noisy']:5.1f} noisy  ({r['file']})")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
