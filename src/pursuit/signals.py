"""A scope in which some signals go to one handler, the previous handlers restored on exit.

Shared by a training run's stop flag (:class:`pursuit.training.train.StopFlag`) and a
sweep's pool (``pursuit.experiments.sweep``). Imports nothing of pursuit.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Sequence
from typing import Any, Self


class SignalScope:
    """``with scope:`` routes ``signals`` to :meth:`_handle` (subclasses define it); outside
    the main thread, where Python allows no handlers, the scope does nothing."""

    signals: Sequence[int] = (signal.SIGINT, signal.SIGTERM)

    def __enter__(self) -> Self:
        self._old: dict[int, Any] = {}
        for sig in self.signals:
            with contextlib.suppress(ValueError):  # not the main thread: no signal handling
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)

    def _handle(self, signum: int, frame: Any) -> None:
        raise NotImplementedError
