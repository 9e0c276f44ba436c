"""A/B of the capture's CPU compile time: contacts="sim" against contacts="height".

    python -m experiments.compile_contacts_ab [RULE ...]   (default: height sim height sim)

One process, the rules alternating, no persistent compile cache (unset
JAX_COMPILATION_CACHE_DIR), on tests/capture_case.py's inputs with the
shipped weights. Prints trace+lower and compile seconds per rule.
"""

import os
import sys
import time

import jax

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests"))

from capture_case import batched, capture_case  # noqa: E402

from mjxmocap.capture import pipeline as P  # noqa: E402


def main(rules):
    models, params = P.load_models(**P.default_model_paths())
    args = batched(*capture_case(models))
    for rule in rules:
        c = P.default_config().copy_and_resolve_references()
        c.contacts = rule
        t = time.time()
        low = jax.jit(P.make_capture(models, c)).lower(params, jax.random.PRNGKey(0), *args)
        t1 = time.time()
        low.compile()
        print(f"{rule} trace+lower {t1 - t:.1f} s, compile {time.time() - t1:.1f} s", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:] or ["height", "sim", "height", "sim"])
