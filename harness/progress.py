"""Progress of long commands on stderr: a live bar on a terminal, plain lines anywhere else.

A bar redrawn with carriage returns is noise in a CI log or behind ``| tee``, so there tqdm used
to be switched off, and a 20-minute sweep printed nothing until it ended. Off a terminal,
:class:`Progress` prints one line per step of :data:`PLAIN_EVERY_FRACTION` of the work or after
:data:`PLAIN_EVERY_S` without a line, whichever comes first, and one when it ends::

    craneval sweep quick: 9/18 tasks (50 %), failed 0, elapsed 1m04s, ETA 1m04s
"""
from __future__ import annotations

import math
import sys
import time

#: Off a terminal, a line after each tenth of the work ...
PLAIN_EVERY_FRACTION = 0.10
#: ... or at the first step after this long without a line [s].
PLAIN_EVERY_S = 30.0


def _duration(seconds: float) -> str:
    """``42s``, ``3m05s``, ``2h03m``."""
    s = int(round(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{s % 3600 // 60:02d}m"


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # a closed or file-less stream
        return False


class Progress:
    """``total`` steps of ``unit`` named ``desc``: :meth:`update` after each, :meth:`close` at the end.

    ``initial`` steps are done already (a resumed sweep); the ETA counts only this run's steps.
    ``terminal`` None asks the stream; ``clock`` is for tests.
    """

    def __init__(self, total: int, desc: str, *, unit: str = "task", initial: int = 0, file=None,
                 terminal: bool | None = None, clock=time.monotonic):
        self.total, self.desc, self.unit = int(total), desc, unit
        self.file = sys.stderr if file is None else file
        self.done = self._start_done = int(initial)
        self._clock = clock
        self._t0 = self._last_t = clock()
        self._last_done = self.done
        self._postfix: dict = {}
        self._stage = ""
        self._closed = False
        self._bar = None
        if _is_terminal(self.file) if terminal is None else terminal:
            from tqdm import tqdm
            self._bar = tqdm(total=self.total, initial=self.done, desc=desc, unit=unit, file=self.file,
                             smoothing=0.1, dynamic_ncols=True)
        elif self.total > 0:
            self._line()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def update(self, n: int = 1, **postfix) -> None:
        """``n`` more steps done; ``postfix`` (e.g. ``failed=2``) is shown beside the count."""
        self.done += n
        self._postfix.update(postfix)
        if self._bar is not None:
            if postfix:
                self._bar.set_postfix(self._postfix, refresh=False)
            self._bar.update(n)
            return
        step = max(1, math.ceil(PLAIN_EVERY_FRACTION * self.total))
        now = self._clock()
        if self.done >= self.total or self.done - self._last_done >= step or now - self._last_t >= PLAIN_EVERY_S:
            self._line()

    def set_description(self, stage: str) -> None:
        """Name the current stage (``sway frames``); shown beside ``desc`` from the next line on."""
        self._stage = stage
        if self._bar is not None:
            self._bar.set_description(f"{self.desc} {stage}" if stage else self.desc)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        elif self.done != self._last_done:
            self._line()

    def _line(self) -> None:
        now = self._clock()
        elapsed = now - self._t0
        pct = f" ({100 * self.done / self.total:.0f} %)" if self.total else ""
        extra = "".join(f", {k} {v}" for k, v in self._postfix.items())
        ran = self.done - self._start_done
        eta = ""
        if 0 < ran and self.done < self.total:
            eta = f", ETA {_duration(elapsed / ran * (self.total - self.done))}"
        units = self.unit + ("es" if self.unit.endswith("s") else "s")
        stage = f" ({self._stage})" if self._stage else ""
        print(f"{self.desc}{stage}: {self.done}/{self.total} {units}{pct}{extra}, elapsed {_duration(elapsed)}{eta}",
              file=self.file, flush=True)
        self._last_t, self._last_done = now, self.done


__all__ = ["Progress", "PLAIN_EVERY_FRACTION", "PLAIN_EVERY_S"]
