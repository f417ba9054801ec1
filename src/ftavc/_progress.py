"""Progress reporting that suits where the output goes.

:func:`progress_bar` returns a ``tqdm`` bar when standard error is a terminal, and a
:class:`PlainProgress` (one plain line now and then, no carriage returns) when it is a
log file or a pipe, so that logs do not fill with ``\\r`` spam. Both have the subset of
the ``tqdm`` interface ftavc uses: ``update``, ``set_description``,
``set_postfix_str``, ``refresh``, ``close`` and use as a context manager.
"""

from __future__ import annotations

import sys
import time
from typing import IO, Any

__all__ = ["PlainProgress", "progress_bar"]


class PlainProgress:
    """Periodic plain-text progress lines (``desc: k/total (p %) note``).

    A line is printed at the start, at most every ``interval`` seconds while running,
    and once at :meth:`close`.
    """

    def __init__(self, total: int | None, desc: str = "", interval: float = 10.0,
                 stream: IO[str] | None = None, disable: bool = False):
        self.total = total
        self.desc = desc
        self.n = 0
        self.postfix = ""
        self.interval = interval
        self.stream = stream if stream is not None else sys.stderr
        self.disable = disable
        self._last = -float("inf")
        self._closed = False

    def _line(self) -> str:
        done = f"{self.n}/{self.total}" if self.total else f"{self.n}"
        pct = f" ({100 * self.n / self.total:.0f} %)" if self.total else ""
        note = f" {self.postfix}" if self.postfix else ""
        return f"{self.desc}: {done}{pct}{note}"

    def _emit(self, force: bool = False) -> None:
        now = time.monotonic()
        if self.disable or (not force and now - self._last < self.interval):
            return
        self._last = now
        print(self._line(), file=self.stream, flush=True)

    def update(self, n: int = 1) -> None:
        self.n += n
        self._emit()

    def set_description(self, desc: str, refresh: bool = True) -> None:
        self.desc = desc

    def set_postfix_str(self, s: str = "", refresh: bool = True) -> None:
        self.postfix = s

    def refresh(self) -> None:
        self._emit()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._emit(force=True)

    def __enter__(self) -> PlainProgress:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def progress_bar(total: int | None, desc: str = "", enabled: bool = True, unit: str = "step",
                 stream: IO[str] | None = None, **tqdm_kw: Any):
    """A ``tqdm`` bar on a terminal, :class:`PlainProgress` lines otherwise.

    ``enabled=False`` gives a silent bar (``--no-progress``).
    """
    stream = stream if stream is not None else sys.stderr
    isatty = getattr(stream, "isatty", None)
    if enabled and isatty is not None and isatty():
        from tqdm.auto import tqdm

        return tqdm(total=total, desc=desc, unit=unit, leave=True, dynamic_ncols=True,
                    file=stream, **tqdm_kw)
    return PlainProgress(total, desc, stream=stream, disable=not enabled)
