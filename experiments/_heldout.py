"""Shared by the experiments: held-out lifting windows in batches, capture sweeps, the result file.

``heldout_windows(stride, batch)`` loads the shipped VAE and denoiser and
the held-out windows (not mirrored) with their synthetic-detection batch
function; ``batches(ctx, seed)`` yields (batch, key) with the same draws for
every variant, the last batch padded with repeats of the last window (keep
the first ``ctx.n`` rows). ``capture_sweep`` runs ``mjxmocap.evaluate``'s
bank table for every (seed, mode, value of one capture config field).
``parse_list`` reads a comma-separated option. ``write_result`` adds the
command, machine, weights and wall time, writes the JSON and a plot beside
it (.png).
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np

from mjxmocap.capture import pipeline as P
from mjxmocap.jsonio import dump_json
from mjxmocap.models import evaluate as lifteval
from mjxmocap.models import train_denoiser as td
from mjxmocap.models import train_vae as tv
from mjxmocap.vision import features as feat


def heldout_windows(stride: int, batch: int = 64) -> SimpleNamespace:
    """cfg, dn_params, vae_params, off (joint offsets), variants, batch_fn, data, starts (padded), n, batch."""
    paths = P.default_model_paths()
    cfg, dn_params, _ = td.load_denoiser(paths["denoiser"])
    vae_cfg, vae_params = td.load_vae(paths["vae"])
    data, shape = tv.load_windows(cfg, "heldout", mirror=False, stride=stride)
    off, lm = feat.default_offsets(np.asarray(shape))
    starts = np.asarray(data.starts)
    n = starts.size
    return SimpleNamespace(
        cfg=cfg, dn_params=dn_params, vae_params=vae_params, off=off, data=data, n=int(n), batch=batch,
        variants=lifteval.make_variants(cfg, vae_cfg, off, lm),
        batch_fn=jax.jit(td.make_batch_fn(cfg, off, lm, batch)),
        starts=np.concatenate([starts, np.repeat(starts[-1:], (-n) % batch)]),
    )  # fmt: skip


def batches(ctx: SimpleNamespace, seed: int = 7):
    """Yield (batch dict, key for the variants) over all held-out windows."""
    key = jax.random.PRNGKey(seed)
    for i in range(0, ctx.starts.size, ctx.batch):
        kb = jax.random.fold_in(key, i)
        b = ctx.batch_fn(ctx.data, kb, jnp.asarray(ctx.starts[i : i + ctx.batch]))
        yield b, jax.random.fold_in(kb, 1)  # the same draws for every variant


def parse_list(text: str, conv=str) -> list:
    """``"0,1.5"`` -> [conv("0"), conv("1.5")]; empty items are dropped (ValueError from conv)."""
    return [conv(t) for t in text.split(",") if t]


def modes_and_seeds(modes: str, seeds: str) -> tuple[list[str], list[int]]:
    """``--modes`` / ``--seeds`` of an experiment, checked (ValueError with the message to print)."""
    m, s = parse_list(modes), parse_list(seeds, int)
    if not m or any(x not in P.MODES for x in m) or not s:
        raise ValueError(f"modes among {P.MODES}, and at least one seed")
    return m, s


def capture_sweep(field: str, label: str, values, modes, seeds, max_frames: int = 300, batch: int = 16,
                  conv=float, per_frame: bool = False, argument: bool = False) -> dict:  # fmt: skip
    """``mjxmocap.evaluate``'s bank table for every (seed, mode, value of ``config.<field>``).

    A seed draws the observations and the capture's key. Returns {"runs":
    {"seed=S/MODE/LABEL=V": {seed, mode, LABEL: V, overall, clips, wall_s}},
    "clips", "frames"}. ``conv`` turns a value into the field's type;
    ``per_frame``: each clip row also holds its stitched per-frame arrays
    (``evaluate_mode``), for the caller to reduce and drop. ``argument``:
    ``field`` is a keyword argument of ``evaluate_mode``, not a config field. A tuple
    ``field`` sets several config fields: each value is then a tuple of their values
    (``conv`` unused).
    """
    from mjxmocap import evaluate as capeval

    models, params = P.load_models(**P.default_model_paths())
    out = {"runs": {}}
    for seed in seeds:
        clips = capeval.bank_clips(models, max_frames, seed)
        out.update(clips=[c["name"] for c in clips], frames=int(sum(len(c["kp2d"]) for c in clips)))
        for mode in modes:
            for v in values:
                cfg = P.default_config().copy_and_resolve_references()
                cfg.mode = mode
                kw = {field: conv(v)} if argument else {}
                if not argument and isinstance(field, tuple):  # several fields: v holds one value each
                    for f, x in zip(field, v, strict=True):
                        cfg[f] = x
                elif not argument:
                    cfg[field] = conv(v)
                t = time.time()
                r = capeval.evaluate_mode(models, params, clips, cfg, batch, seed, per_frame=per_frame, **kw)
                out["runs"][f"seed={seed}/{mode}/{label}={v}"] = {
                    "seed": seed, "mode": mode, label: v if isinstance(field, tuple) else conv(v),
                    "overall": r["overall"], "clips": r["clips"], "wall_s": time.time() - t}  # fmt: skip
    return out


def demo_part(res: dict, key: str, runs, module: str, argv, t0: float) -> None:
    """``res[key] = runs(folder)`` in a temporary folder, with the command and the wall time since ``t0``."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        res[key] = runs(d)
    res[key]["command"] = f"python -m {module} " + " ".join(sys.argv[1:] if argv is None else argv)
    res[key]["wall_s"] = time.time() - t0


def read_result(path: str) -> dict:
    """A result JSON written earlier (``--demo-only`` adds to it)."""
    with open(path) as f:
        return json.load(f)


def write_updated(res: dict, out: str) -> None:
    """Write back a result that ``--demo-only`` added to (its command and machine stay the first run's)."""
    dump_json(out, res, indent=1)
    print("wrote", out)


def write_result(res: dict, out: str, module: str, argv, t0: float, plot) -> None:
    """Add command / machine / weights / wall time to ``res``; write it to ``out`` and ``plot(res, png)``."""
    args = sys.argv[1:] if argv is None else argv
    res.update(command=f"python -m {module} " + " ".join(args),
               machine={"platform": platform.platform(), "cpu_count": os.cpu_count(), "jax": jax.__version__,
                        "devices": [str(d) for d in jax.devices()]},
               weights=json.load(open(os.path.join(P.REPO, "assets", "weights.json"))),
               wall_s=time.time() - t0)  # fmt: skip
    dump_json(out, res, indent=1)
    plot(res, os.path.splitext(out)[0] + ".png")
    print("wrote", out)


def add_sweep_args(ap, out: str, each: str) -> None:
    """The flags every ``sweep_main`` experiment takes: --modes, --seeds, --max-frames, --demo,
    --demo-only, --out (default ``out``); ``each`` names what every seed is run with ("setting")."""
    ap.add_argument("--modes", default="full", help="capture modes to evaluate")
    ap.add_argument("--seeds", default="0,1", help=f"seeds (observations and key), each with every {each}")
    ap.add_argument("--max-frames", type=int, default=300)
    ap.add_argument("--demo", action="store_true", help=f"also capture the demo clip with every {each}")
    ap.add_argument("--demo-only", action="store_true", help="only the demo runs, added to an existing --out JSON")
    ap.add_argument("--out", default=out)


def sweep_main(a, module: str, argv, sweep, demo, plot) -> int:
    """The rest of a capture sweep's ``main`` once its arguments are checked.

    ``a``: parsed arguments with ``out``, ``demo`` and ``demo_only``; ``sweep()`` returns the
    result (with "mean_over_seeds"), written to ``a.out`` with ``plot``; ``demo(folder)`` the
    demo runs ({"runs": {name: figures}, ...}), added under "demo" with --demo or
    --demo-only (which adds them to an existing ``a.out``).
    """
    if a.demo_only and not os.path.exists(a.out):
        print("error: --demo-only needs an existing --out JSON", file=sys.stderr)
        return 2
    t0 = time.time()
    if a.demo_only:
        res = read_result(a.out)
    else:
        res = sweep()
        for key, o in res["mean_over_seeds"].items():
            print(f"mean {key}: " + ", ".join(f"{f} {v:.4g}" for f, v in o.items()))
        write_result(res, a.out, module, argv, t0, plot)  # kept if the demo part fails
    if a.demo or a.demo_only:
        demo_part(res, "demo", demo, module, argv, t0)
        for key, o in res["demo"]["runs"].items():
            print(f"demo {key}: " + ", ".join(f"{f} {v:.4g}" if isinstance(v, float) else f"{f} {v}"
                                              for f, v in o.items()))  # fmt: skip
        write_updated(res, a.out)
    return 0

