"""Video files of the rig, written atomically, and the options of a rendering.

:class:`VideoWriter` writes MP4 (H.264, yuv420p) or GIF to a temporary file beside the output
and renames it when complete, so a failed or killed render leaves no file there; Ctrl-C and
SIGTERM wait for the frame being written. :data:`LIMITS` and :func:`check_option` are the valid
sizes, cycles, rates and speeds of every rendering (video, stills, an environment's frames).
"""

from __future__ import annotations

import contextlib
import math
import os
import secrets
import signal
import threading
from pathlib import Path

import numpy as np

from softventricle.models.datafiles import check_output_path

LIMITS: dict[str, tuple[float, float, str]] = {
    "width": (64, 1920, "pixels"),
    "height": (128, 1080, "pixels"),
    "cycles": (1, 20, "cycles"),
    "fps": (1.0, 120.0, "frames per second"),
    "speed": (0.1, 600.0, "simulated seconds per video second"),
}
"""Valid ranges of the video options (inclusive). Width and height are those of the 3-D
view (the model's offscreen buffer is 1920x1080); the P-V panel adds ``height`` pixels of
width and needs at least 128 to hold its labels. ``cycles`` is capped so that a typing
slip cannot start an hour-long render."""

SUFFIXES: tuple[str, ...] = (".mp4", ".gif")


def check_option(name: str, value) -> None:
    """Raise ``ValueError`` naming ``name``, ``value`` and the range of :data:`LIMITS` unless it fits.

    ``width``, ``height`` and ``cycles`` must be whole numbers; MP4 frames need an even
    total size (yuv420p), so ``width`` and ``height`` must be even.
    """
    lo, hi, unit = LIMITS[name]
    whole = name in ("width", "height", "cycles")
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    if whole:
        ok = ok and float(value).is_integer()
    if not (ok and lo <= value <= hi):
        kind = "a whole number" if whole else "a number"
        raise ValueError(f"{name}={value!r} is out of range: must be {kind} in [{lo:g}, {hi:g}] ({unit})")
    if name in ("width", "height") and int(value) % 2:
        raise ValueError(f"{name}={value!r} is not valid: must be even (H.264 video with yuv420p)")


def check_output(out: str | Path, mkdir: bool = False) -> Path:
    """The output path, checked: a .mp4 or .gif file in an existing, writable directory.

    With ``mkdir`` a missing directory is allowed (:func:`render_video` creates it just
    before writing); nothing is created here.

    Raises:
        ValueError: for another suffix, a directory as output, or a missing or read-only directory.
    """
    return check_output_path(out, SUFFIXES, mkdir, "out")


# --------------------------------------------------------------------------- video


_HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def _signals_held():
    """Hold Ctrl-C and SIGTERM until the block is done, then act on the first one as before.

    Only the main thread has signal handlers; elsewhere the block runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[tuple[int, object]] = []
    previous = {}
    for signum in _HELD_SIGNALS:
        handler = signal.getsignal(signum)
        if handler is not None:  # None: installed outside Python, left alone
            previous[signum] = signal.signal(signum, lambda n, f: caught.append((n, f)))
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        if caught:
            signum, frame = caught[0]
            handler = previous[signum]
            if callable(handler):
                handler(signum, frame)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


class VideoWriter:
    """MP4 (H.264, yuv420p) or GIF writer chosen by the file suffix, written atomically.

    Frames go to a hidden temporary file in the output's directory; :meth:`close` renames
    it to ``path`` once the file is complete. Leaving a ``with`` block by an exception
    (KeyboardInterrupt included) deletes the temporary file instead, so ``path`` is either
    the complete video or untouched.

    Raises:
        ValueError: for a suffix other than .mp4 or .gif, fps ≤ 0 or a missing directory.
    """

    def __init__(self, path: str | Path, fps: float = 30.0) -> None:
        import imageio.v2 as imageio

        self.path = check_output(path)
        if not (isinstance(fps, int | float) and math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps={fps} is out of range: must be > 0")
        suffix = self.path.suffix.lower()
        # a hidden name beside the output (same file system: the final rename is atomic); the
        # writer creates it, so it gets the usual permissions
        self.partial = self.path.with_name(f".{self.path.name}.{os.getpid()}-{secrets.token_hex(4)}.part{suffix}")
        try:
            if suffix == ".mp4":
                self._w = imageio.get_writer(
                    self.partial, fps=fps, codec="libx264", pixelformat="yuv420p", quality=7, macro_block_size=2
                )
            else:
                self._w = imageio.get_writer(self.partial, mode="I", duration=1000.0 / fps, loop=0)
        except BaseException:
            self.partial.unlink(missing_ok=True)
            raise
        self.frames = 0
        self._done = False

    def write(self, frame: np.ndarray) -> None:
        """Append one RGB frame.

        A frame goes to the encoder whole: Ctrl-C or SIGTERM arriving during the write is
        held until it is done (else the encoder gets a truncated frame, prints its own errors
        and imageio turns the interrupt into an ``OSError``), then raised at the frame boundary.
        """
        with _signals_held():
            self._w.append_data(frame)
        self.frames += 1

    def close(self) -> None:
        """Finish the file and move it to ``path``."""
        if self._done:
            return
        self._done = True
        try:
            self._w.close()
            os.replace(self.partial, self.path)
        except BaseException:
            self.partial.unlink(missing_ok=True)
            raise

    def abort(self) -> None:
        """Stop writing and delete the temporary file; ``path`` is not touched."""
        if self._done:
            return
        self._done = True
        try:
            self._w.close()
        except Exception:  # noqa: BLE001 - the partial file is discarded either way
            pass
        finally:
            self.partial.unlink(missing_ok=True)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
