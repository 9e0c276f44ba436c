"""Carry a GPU round's checkpoints to a fresh (cold) device machine.

A warm machine resumes from the checkpoints it keeps (``train_round.sh``'s
``/tmp/mjx_round``); a fresh one resumes only from what the call carries in
``gpu_in/``. The device tool sends the working tree (tracked files and
untracked, not ignored ones) plus the ``carry`` paths, 64 MiB in all. With
the tracked files (44 MB on 2026-12-24) and ``.whl`` (21 MB) that leaves
about 2 MB, less than one arm's checkpoint (7.7 MB in float32 with its critic,
3.8 MB in float16). So for a cold call of an A/B:

    python -m experiments.gpu.carry_in runs/gpu_s48/call1   # float16 copies -> gpu_in/, size check
    python -m experiments.gpu.carry_in --hide               # if over: set aside what a policy round never reads
    # ... the device call, carry [".whl", "gpu_in"] ...
    python -m experiments.gpu.carry_in --restore            # put them back (do this before any commit)

The float16 copy is what ``assets/policy/training_state.msgpack`` is, and
rounds 17-19 resumed from such files. ``--hide`` moves ``HIDEABLE`` (the
lifting models and the demo video: a ``LIFT=0`` round trains the policy
only) to ``.gpu_hidden/`` (git-ignored); ``--restore`` moves them back and
checks that git sees them unchanged. Exit codes: 0 fits, 1 does not fit,
2 a usage error (with a message, no traceback).
"""

import argparse
import os
import shutil
import subprocess
import sys

LIMIT = 64 * 2**20
ARMS = ("policy", "policy_b")
HIDEABLE = ("assets/models/vae.msgpack", "assets/models/denoiser.msgpack", "assets/video/sports2d_demo.mp4")
HIDDEN = ".gpu_hidden"


class CarryError(ValueError):
    pass


def _git_files(root: str, *args: str) -> list[str]:
    out = subprocess.run(["git", "-C", root, "ls-files", "-z", *args], check=True, capture_output=True).stdout
    return [p for p in out.decode().split("\0") if p]


def _bytes_under(path: str) -> int:
    if os.path.isfile(path):
        return os.path.getsize(path)
    return sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(path) for f in fs)


def tree_bytes(root: str, carry=(".whl", "gpu_in")) -> dict:
    """What a device call would send: tracked files present, untracked-not-ignored ones, the carry paths."""
    tracked = sum(
        os.path.getsize(os.path.join(root, p)) for p in _git_files(root) if os.path.isfile(os.path.join(root, p))
    )
    others = _git_files(root, "--others", "--exclude-standard")
    untracked = sum(os.path.getsize(os.path.join(root, p)) for p in others)

    # a carry path that is not ignored is already counted among the untracked files
    def sent_already(c):
        return any(p == c or p.startswith(c.rstrip("/") + "/") for p in others)

    carried = {c: _bytes_under(os.path.join(root, c)) for c in carry
               if os.path.exists(os.path.join(root, c)) and not sent_already(c)}  # fmt: skip
    total = tracked + untracked + sum(carried.values())
    return {"tracked": tracked, "untracked": untracked, "carry": carried, "total": total, "limit": LIMIT,
            "fits": total <= LIMIT}  # fmt: skip


def carry_checkpoints(call_dir: str, dst: str = "gpu_in") -> list[str]:
    """Float16 copies (policy + critic + normaliser) of each arm's policy_latest in call_dir, into dst/ARM/."""
    from mjxmocap.physics.train import export_policy

    found = [a for a in ARMS if os.path.isfile(os.path.join(call_dir, a, "policy_latest.msgpack"))]
    if not found:
        raise CarryError(f"{call_dir}: no {'/ or '.join(ARMS)}/ with a policy_latest.msgpack")
    for a in found:
        if not os.path.isfile(os.path.join(call_dir, a, "policy_latest.json")):
            raise CarryError(f"{call_dir}/{a}: policy_latest.msgpack without its policy_latest.json")
    written = []
    for a in found:
        out = os.path.join(dst, a, "policy_latest.msgpack")
        export_policy(os.path.join(call_dir, a, "policy_latest.msgpack"), out,
                      {"note": f"float16 carry of {call_dir}/{a} for a cold device call"}, with_value=True)  # fmt: skip
        written.append(out)
    return written


def hide(root: str) -> list[str]:
    """Move HIDEABLE files to root/.gpu_hidden/ (keeping their paths); refuses if something is hidden already."""
    hidden = os.path.join(root, HIDDEN)
    if os.path.isdir(hidden) and any(fs for _, _, fs in os.walk(hidden)):
        raise CarryError(f"{hidden} is not empty: run --restore first")
    moved = []
    for p in HIDEABLE:
        src = os.path.join(root, p)
        if os.path.isfile(src):
            os.makedirs(os.path.dirname(os.path.join(hidden, p)), exist_ok=True)
            shutil.move(src, os.path.join(hidden, p))
            moved.append(p)
    return moved


def restore(root: str) -> list[str]:
    """Move hidden files back; raises if git then sees any of them changed or missing."""
    hidden = os.path.join(root, HIDDEN)
    back = []
    for p in HIDEABLE:
        src = os.path.join(hidden, p)
        if os.path.isfile(src):
            if os.path.exists(os.path.join(root, p)):
                raise CarryError(f"{p} exists both in the tree and in {HIDDEN}/: resolve it by hand")
            shutil.move(src, os.path.join(root, p))
            back.append(p)
    shutil.rmtree(hidden, ignore_errors=True)
    changed = subprocess.run(["git", "-C", root, "status", "--porcelain", "--", *HIDEABLE],
                             check=True, capture_output=True).stdout.decode().strip()  # fmt: skip
    if changed:
        raise CarryError(f"after restoring, git sees:\n{changed}")
    return back


def _mb(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("call_dir", nargs="?", help="a device call's folder holding policy/ (and policy_b/)")
    ap.add_argument("--dst", default="gpu_in")
    ap.add_argument("--carry", default=".whl,gpu_in", help="the carry paths of the call, comma-separated")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--hide", action="store_true", help=f"set aside {', '.join(HIDEABLE)}")
    g.add_argument("--restore", action="store_true", help="put the hidden files back")
    args = ap.parse_args(argv)
    root = "."
    try:
        if args.restore:
            print("restored:", ", ".join(restore(root)) or "nothing was hidden")
            return 0
        if args.call_dir:
            for p in carry_checkpoints(args.call_dir, args.dst):
                print(f"wrote {p} ({_mb(os.path.getsize(p))})")
        if args.hide:
            print("set aside (restore with --restore before committing):", ", ".join(hide(root)) or "nothing")
        size = tree_bytes(root, tuple(c for c in args.carry.split(",") if c))
    except (CarryError, subprocess.CalledProcessError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    parts = ", ".join(f"{k} {_mb(v)}" for k, v in size["carry"].items())
    print(f"a device call sends {_mb(size['total'])} of {_mb(LIMIT)}: tracked {_mb(size['tracked'])}, "
          f"untracked {_mb(size['untracked'])}, carry: {parts or 'none'}")  # fmt: skip
    if not size["fits"]:
        print(
            f"over by {_mb(size['total'] - LIMIT)}: --hide sets aside what a policy round never reads", file=sys.stderr
        )
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
