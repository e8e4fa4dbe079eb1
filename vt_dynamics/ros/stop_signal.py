"""
:class:`StopFlag`: SIGINT and SIGTERM end a long-running command cleanly.

The replay, the recorder and the Foxglove view run until interrupted; each loop waits on the
flag's event, so a signal stops it at the next wait and the command still writes its summary
(and the recorder its bag).
"""

import signal
import threading


class StopFlag:
    """Set by SIGINT / SIGTERM so the command can finish cleanly (a context manager)."""

    def __init__(self):
        self.event = threading.Event()
        self.previous = {}

    def __enter__(self):
        for signum in (signal.SIGINT, signal.SIGTERM):
            self.previous[signum] = signal.signal(signum, self._handle)
        return self

    def _handle(self, signum, frame):
        self.event.set()

    def __exit__(self, exc_type, exc, traceback):
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)
        return False
