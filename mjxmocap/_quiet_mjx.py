"""Import ``mujoco.mjx`` without its notices about the optional Warp backend.

mujoco-mjx prints "Failed to import warp: ..." and "Failed to import
mujoco_warp: ..." to stdout on its first import wherever NVIDIA Warp is not
installed. mjxmocap runs MJX's JAX implementation and never uses Warp, so on
every machine without it the two lines were noise that read like a failure at
the start of each command. The packages that reach MJX (``mjxmocap.physics``,
``mjxmocap.capture``; brax imports it too) import this module first. Any
other output of the import is passed on unchanged.
"""

from __future__ import annotations

import contextlib
import io
import sys

NOTICES = ("Failed to import warp:", "Failed to import mujoco_warp:")


def drop_notices(text: str) -> str:
    """``text`` without the lines that start with one of ``NOTICES``."""
    return "".join(line for line in text.splitlines(keepends=True) if not line.startswith(NOTICES))


def import_mjx():
    """``mujoco.mjx``, imported (once per process) with the Warp notices dropped."""
    if "mujoco.mjx" not in sys.modules:
        buf = io.StringIO()
        try:
            with contextlib.redirect_stdout(buf):
                import mujoco.mjx  # noqa: F401
        finally:
            sys.stdout.write(drop_notices(buf.getvalue()))
    return sys.modules["mujoco.mjx"]


import_mjx()
