"""Progress bars that read well on a terminal and in a log file.

On a terminal `progress_bar` is a plain tqdm bar. Written to a pipe or a file (CI, ``tars demo >
demo.log``) tqdm would emit a carriage-return line for every refresh; there the bar prints
plain lines instead, at most five: when it starts, when it passes each quarter of its total,
and when it closes (a bar without a total: when it starts and when it closes).
"""

from __future__ import annotations

import sys

from tqdm import tqdm


class LogProgress(tqdm):
    """A tqdm bar for non-terminal output: a few whole lines instead of a redrawn one."""

    def __init__(self, *args, **kwargs):
        self._quarter_shown = -1
        self._line_at = None  # the count of the last line written
        kwargs.setdefault("mininterval", 0.0)
        super().__init__(*args, **kwargs)

    def display(self, msg=None, pos=None):
        quarter = min(int(4 * self.n / self.total), 4) if self.total else 0
        if quarter > self._quarter_shown:
            self._quarter_shown = quarter
            self._write_line()
        return True

    def _write_line(self) -> None:
        self._line_at = self.n
        self.fp.write(self.format_meter(**self.format_dict) + "\n")
        self.fp.flush()

    def close(self):
        if not self.disable and self._line_at != self.n:
            self._write_line()
        self.sp = None  # tqdm's close then skips redrawing the bar with a carriage return
        super().close()


def progress_bar(iterable=None, file=None, disable: bool = False, **options):
    """A tqdm bar over ``iterable`` (or a manual one with ``total=``): tqdm's own bar on a terminal,
    a `LogProgress` elsewhere. ``options`` are tqdm's (``desc``, ``total``, ``unit``, ...)."""
    stream = sys.stderr if file is None else file
    terminal = hasattr(stream, "isatty") and stream.isatty()
    return (tqdm if terminal else LogProgress)(iterable, file=stream, disable=disable, **options)
