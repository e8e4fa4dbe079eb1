"""CPU time and memory of the processes of a HIL run, sampled in a background thread."""

from collections import namedtuple
import threading
import time

import numpy as np
import psutil


class ProcessMeter:
    """
    Sample CPU time and RSS of named processes every ``period_s`` in a background thread.

    ``series[name]`` is a list of (monotonic time [s], pid, cpu time user+system [s],
    rss [bytes]); a restarted process shows as a new pid.
    """

    def __init__(self, period_s=1.0):
        self.period_s = float(period_s)
        self.targets = {}
        self.series = {}
        self._stop = threading.Event()
        self._thread = None

    def watch(self, name, pid):
        """Measure process ``pid`` under ``name`` (replaces an earlier pid of that name)."""
        self.targets[name] = psutil.Process(pid)
        self.series.setdefault(name, [])
        self.sample_once()

    def sample_once(self):
        """Take one sample of every watched process."""
        now_s = time.monotonic()
        for name, process in list(self.targets.items()):
            try:
                with process.oneshot():
                    times = process.cpu_times()
                    rss = process.memory_info().rss
            except psutil.Error:
                continue
            self.series[name].append((now_s, process.pid, times.user + times.system, rss))

    def start(self):
        """Start sampling; returns self."""
        self._thread = threading.Thread(target=self._loop, name='process_meter', daemon=True)
        self._thread.start()
        return self

    def _loop(self):
        while not self._stop.wait(self.period_s):
            self.sample_once()

    def stop(self):
        """Take a last sample and stop."""
        self.sample_once()
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def usage(self, name, since_s=None, until_s=None):
        """
        CPU and memory of ``name`` over a window (samples of its last pid only).

        Returns
        -------
        ProcessUsage

        """
        rows = [row for row in self.series.get(name, ())
                if (since_s is None or row[0] >= since_s)
                and (until_s is None or row[0] <= until_s)]
        if rows:
            rows = [row for row in rows if row[1] == rows[-1][1]]
        if len(rows) < 2:
            nan = float('nan')
            return ProcessUsage(nan, nan, nan, nan, len(rows))
        times = np.array([row[0] for row in rows])
        cpu = np.array([row[2] for row in rows])
        rss = np.array([row[3] for row in rows], dtype=float)
        cpu_percent = 100.0 * (cpu[-1] - cpu[0]) / (times[-1] - times[0])
        return ProcessUsage(cpu_percent=float(cpu_percent), rss_bytes=float(rss[-1]),
                            rss_max_bytes=float(rss.max()),
                            rss_slope_bytes_per_s=rss_slope(times, rss), samples=len(rows))


ProcessUsage = namedtuple('ProcessUsage',
                          'cpu_percent rss_bytes rss_max_bytes rss_slope_bytes_per_s samples')
ProcessUsage.__doc__ = """
CPU use over a window [%] (100 = one core), last and largest RSS [bytes], the least-squares
slope of RSS over time [bytes/s] and the number of samples."""


def rss_slope(times_s, rss_bytes, warm_up_s=0.0):
    """
    Least-squares slope of RSS over time [bytes/s], ignoring the first ``warm_up_s`` seconds.

    Parameters
    ----------
    times_s : array_like
        Sample times [s], shape (n,).
    rss_bytes : array_like
        Resident set sizes [bytes], shape (n,).
    warm_up_s : float
        Samples earlier than ``times_s[0] + warm_up_s`` are left out [s].

    Returns
    -------
    float
        NaN with fewer than 3 samples after the warm-up.

    """
    times_s = np.asarray(times_s, dtype=float)
    rss_bytes = np.asarray(rss_bytes, dtype=float)
    if times_s.size == 0:
        return float('nan')
    keep = times_s >= times_s[0] + warm_up_s
    if np.count_nonzero(keep) < 3:
        return float('nan')
    return float(np.polyfit(times_s[keep] - times_s[keep][0], rss_bytes[keep], 1)[0])
