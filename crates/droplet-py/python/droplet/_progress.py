"""The progress bar of ``Simulation.run``: tqdm's if tqdm is installed, else a plain
text bar on stderr in terminals and notebooks, else nothing (logs stay clean).

``Simulation.run`` calls ``progress_bar(total, label)`` once, then ``update(done,
status)`` between chunks of steps (``done`` in simulated seconds, at most ``total``) and
``close()`` at the end, also when the run stops on an error or Ctrl-C.
"""

from __future__ import annotations

import sys
import time
from typing import Optional, TextIO


def _interactive(stream: TextIO) -> bool:
    """Whether `stream` shows a bar to a person: a terminal, or a notebook's output."""
    if "ipykernel" in sys.modules:
        return True
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


class _NoBar:
    def update(self, done: float, status: str) -> None:
        pass

    def close(self) -> None:
        pass


class _TqdmBar:
    def __init__(self, total: float, label: str) -> None:
        from tqdm.auto import tqdm

        self._bar = tqdm(
            total=total,
            desc=label,
            unit="s",
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3f}/{total:.3f} s simulated "
            "[{elapsed}<{remaining}{postfix}]",
        )

    def update(self, done: float, status: str) -> None:
        self._bar.n = done
        self._bar.set_postfix_str(status, refresh=False)
        self._bar.refresh()

    def close(self) -> None:
        self._bar.close()


class TextBar:
    """A one-line bar redrawn with a carriage return, at most ten times a second."""

    WIDTH = 30

    def __init__(self, total: float, label: str, stream: Optional[TextIO] = None) -> None:
        self._total = total
        self._label = label
        self._stream = stream if stream is not None else sys.stderr
        self._started = time.monotonic()
        self._drawn = 0.0
        self._done = 0.0
        self._status = ""

    def _draw(self) -> None:
        fraction = min(1.0, self._done / self._total) if self._total > 0 else 1.0
        filled = int(round(fraction * self.WIDTH))
        elapsed = time.monotonic() - self._started
        line = (
            f"\r{self._label}: {100 * fraction:3.0f}% [{'#' * filled}{'.' * (self.WIDTH - filled)}] "
            f"{self._done:.3f}/{self._total:.3f} s simulated, {elapsed:.1f} s {self._status}"
        )
        self._stream.write(line)
        self._stream.flush()

    def update(self, done: float, status: str) -> None:
        self._done, self._status = done, status
        now = time.monotonic()
        if now - self._drawn >= 0.1:
            self._drawn = now
            self._draw()

    def close(self) -> None:
        self._draw()
        self._stream.write("\n")
        self._stream.flush()


def progress_bar(total: float, label: str):
    """The bar for a run of `total` simulated seconds of the scene `label`."""
    try:
        import tqdm.auto  # noqa: F401
    except ImportError:
        return TextBar(total, label) if _interactive(sys.stderr) else _NoBar()
    return _TqdmBar(total, label)
