"""The figures of a HIL run: loss on the stamp grid, latency, jitter, real-time factor."""

from dataclasses import dataclass

import numpy as np

from vt_dynamics.analysis.measure import count_loss, LatencyStats


@dataclass
class HilReport:
    """
    Measurements of one HIL run (times in seconds unless named otherwise).

    Attributes
    ----------
    expected : int
        Output steps the reference engine produced (per axle).
    received : list of int
        Messages received per axle, shape (4,).
    lost : int
        Grid points missing, summed over the four axles (stamps t0 + k dt of each segment).
    duplicates, unexpected : int
        Stamps received more than once; stamps the reference never produced (all axles).
    latency : LatencyStats
        Reception of the last of the four messages of a step minus the send time of the input
        sample it depends on [s].
    jitter : JitterStats
        Receive intervals of axle 1 against the nominal period dt / pace [s].
    rtf : float
        Simulated time span of the outputs / wall time span of their reception.
    max_force_error_n : float
        Largest |received - reference| force over the matched steps [N].
    force_scale_n : float
        Largest |reference force| [N].
    usage : dict
        Process name -> :class:`ProcessUsage` over the feeding window.
    wall_s : float
        Wall time from the first send to the last reception [s].

    """

    expected: int
    received: list
    lost: int
    duplicates: int
    unexpected: int
    latency: LatencyStats
    jitter: object
    rtf: float
    max_force_error_n: float
    force_scale_n: float
    usage: dict
    wall_s: float
    pace: float = None

    def table_rows(self):
        """Return (label, value) rows of the timing table."""
        lat = self.latency
        rows = [
            ('outputs expected per axle', f'{self.expected}'),
            ('lost (stamp grid, 4 axles)', f'{self.lost}'),
            ('latency p50 / p99 / max [ms]',
             f'{lat.p50_s * 1e3:.2f} / {lat.p99_s * 1e3:.2f} / {lat.max_s * 1e3:.2f}'),
        ]
        if self.jitter is not None:
            rows.append(('output period mean / std / max dev [ms]',
                         f'{self.jitter.mean_period_s * 1e3:.3f} / '
                         f'{self.jitter.std_s * 1e3:.3f} / '
                         f'{self.jitter.max_deviation_s * 1e3:.3f}'))
        rows.append(('real-time factor', f'{self.rtf:.5f}'))
        for name, usage in self.usage.items():
            rows.append((f'{name} CPU [%] / RSS [MiB]',
                         f'{usage.cpu_percent:.1f} / {usage.rss_bytes / 2**20:.1f}'))
        return rows

    def format_table(self):
        """Return the timing table as aligned text."""
        rows = self.table_rows()
        width = max(len(label) for label, _ in rows)
        return '\n'.join(f'{label:<{width}}  {value}' for label, value in rows)


def grid_loss(stamps_ns, expected_ns, period_ns):
    """
    Missing grid points of ``stamps_ns`` over the segments of ``expected_ns``.

    Each run of consecutive expected stamps (step ``period_ns``) is a grid t0 + k dt checked
    with :func:`count_loss`.

    Parameters
    ----------
    stamps_ns : array_like of int
        Received stamps [ns], shape (n,).
    expected_ns : array_like of int
        Stamps the reference produced [ns], increasing, shape (m,).
    period_ns : int
        Grid step [ns].

    Returns
    -------
    int

    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    expected_ns = np.asarray(expected_ns, dtype=np.int64)
    if expected_ns.size == 0:
        return 0
    breaks = np.flatnonzero(np.diff(expected_ns) != period_ns) + 1
    missing = 0
    for segment in np.split(expected_ns, breaks):
        first, last = int(segment[0]), int(segment[-1])
        inside = stamps_ns[(stamps_ns >= first) & (stamps_ns <= last)]
        missing += count_loss(inside, first, period_ns, segment.size).missing
    return missing
