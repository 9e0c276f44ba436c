"""Silence what native libraries write straight to file descriptor 2, for one block."""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def quiet_native_stderr() -> Iterator[None]:
    """Send file descriptor 2 to /dev/null for the block (C/C++ libraries' messages too), then restore it.

    For start-up banners and probe errors that bypass Python's ``sys.stderr``
    and the libraries' own log levels: TFLite / absl (MediaPipe), FFmpeg's
    encoder probe (OpenCV's video writer).
    """
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
