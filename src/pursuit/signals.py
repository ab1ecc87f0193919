"""A scope in which some signals go to one handler, the previous handlers restored on exit.

Shared by a training run's stop flag (:class:`pursuit.training.train.StopFlag`) and a
sweep's pool (``pursuit.experiments.sweep``). Imports nothing of pursuit.
"""

from __future__ import annotations

import contextlib
import os
import signal
from collections.abc import Sequence
from typing import Any, Self


class SignalScope:
    """``with scope:`` routes ``signals`` to :meth:`_handle` (subclasses define it); outside
    the main thread, where Python allows no handlers, the scope does nothing.

    ``count_arrivals``: also count every delivery of a signal, through a wakeup pipe
    (:func:`signal.set_wakeup_fd`). Python runs a handler once for any number of
    deliveries of one signal that arrive while the main thread is inside one C call (a
    ``torch.save`` of a large buffer), so the handler alone cannot tell one Ctrl-C from
    two; :meth:`_arrivals` can. Off when another wakeup fd is already set (it is left alone).
    """

    signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)
    count_arrivals = False

    def __enter__(self) -> Self:
        self._old: dict[int, Any] = {}
        self._pipe: tuple[int, int] | None = None
        for sig in self.signals:
            with contextlib.suppress(ValueError):  # not the main thread: no signal handling
                self._old[sig] = signal.signal(sig, self._handle)
        if self.count_arrivals and self._old:
            self._open_pipe()
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        if self._pipe is not None:
            signal.set_wakeup_fd(-1)
            for fd in self._pipe:
                os.close(fd)
            self._pipe = None

    def _open_pipe(self) -> None:
        r, w = os.pipe()
        for fd in (r, w):
            os.set_blocking(fd, False)
        previous = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        if previous != -1:  # someone else's (an event loop): put it back, count nothing
            signal.set_wakeup_fd(previous)
            os.close(r)
            os.close(w)
            return
        self._pipe = (r, w)

    def _arrivals(self) -> list[int]:
        """The signal numbers delivered since the last call, one per delivery, in order
        (empty without a pipe)."""
        got = bytearray()
        if self._pipe is not None:
            with contextlib.suppress(BlockingIOError, InterruptedError):
                while chunk := os.read(self._pipe[0], 4096):
                    got += chunk
        return list(got)

    def _handle(self, signum: int, frame: Any) -> None:
        raise NotImplementedError
