"""The background thread of a simulated bus (VirtualStage, BootStage): start, stop, context manager.

A subclass calls ``BackgroundLoop.__init__(self, name)`` and implements ``_run()`` (the paced event
loop, which returns once ``self._stop`` is set) and ``close()`` (which calls ``stop()`` and releases
what it holds). Simulated time is the subclass's own; this class owns only the thread.
"""

from __future__ import annotations

import threading

#: Most simulated time a paced loop may run ahead of, or fall behind, the wall clock (µs).
MAX_LAG_US = 200_000


class BackgroundLoop:
    def __init__(self, name: str) -> None:
        self._thread_name = name
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _run(self) -> None:  # pragma: no cover - every subclass has its own
        raise NotImplementedError

    def close(self) -> None:  # pragma: no cover - every subclass has its own
        self.stop()

    def start(self):
        """Run the simulation in a background thread; returns self."""
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=self._thread_name, daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread (waits up to 5 s for it)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
