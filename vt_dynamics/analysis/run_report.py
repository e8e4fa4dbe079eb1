"""
PNG report of a live run: per-axle force traces with the predicted sigma, and their PSDs.

Uses matplotlib's Agg canvas directly (no pyplot state), and writes atomically: the figure is
saved under a temporary name in the target folder and renamed at the end.
"""

import io
import math

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
import numpy as np

from vt_dynamics.analysis.spectra import welch_psd
from vt_dynamics.files import atomic_write

#: Longest Welch segment of the report [s]; shorter traces use a quarter of their length.
REPORT_SEGMENT_S = 2.0


def write_force_report(path, traces, predicted_sigma_n, title):
    """
    Draw per-axle force traces (with +/- predicted sigma and measured RMS) and PSDs.

    Parameters
    ----------
    path : str
        PNG file to write (atomically).
    traces : sequence of tuple
        Per axle 1..4: (time_s, force_n), arrays of shape (n,), time from the first stamp.
    predicted_sigma_n : sequence of float
        sigma_Q1..4 [N], shape (4,); NaN when unknown.
    title : str
        Figure title (speed, track, duration).

    """
    figure = Figure(figsize=(13.0, 11.0), dpi=90)
    canvas = FigureCanvasAgg(figure)
    axes = figure.subplots(len(traces), 2, squeeze=False,
                           gridspec_kw={'width_ratios': (2.2, 1.0)})
    for row, ((time_s, force_n), sigma) in enumerate(zip(traces, predicted_sigma_n)):
        time_s = np.asarray(time_s, dtype=float)
        force_n = np.asarray(force_n, dtype=float)
        trace_axes, psd_axes = axes[row]
        axle = row + 1
        trace_axes.plot(time_s, force_n * 1e-3, linewidth=0.5, color='tab:blue',
                        label='Delta Q')
        rms = math.sqrt(float(np.mean(np.square(force_n)))) if force_n.size else math.nan
        if math.isfinite(sigma):
            for sign in (1.0, -1.0):
                trace_axes.axhline(sign * sigma * 1e-3, color='tab:red', linestyle='--',
                                   linewidth=1.0, label='+/- predicted sigma' if sign > 0
                                   else None)
        if math.isfinite(rms):
            for sign in (1.0, -1.0):
                trace_axes.axhline(sign * rms * 1e-3, color='tab:green', linestyle=':',
                                   linewidth=1.2, label='+/- measured RMS' if sign > 0
                                   else None)
        ratio = rms / sigma if math.isfinite(sigma) and sigma > 0.0 else math.nan
        trace_axes.text(0.01, 0.97, f'axle {axle}: RMS {rms:.0f} N, predicted sigma '
                        f'{sigma:.0f} N, ratio {ratio:.3f}', transform=trace_axes.transAxes,
                        va='top', fontsize=9,
                        bbox={'facecolor': 'white', 'alpha': 0.8, 'edgecolor': 'none'})
        trace_axes.set_ylabel(f'Delta Q{axle} [kN]')
        trace_axes.grid(True, alpha=0.3)
        if row == 0:
            trace_axes.legend(loc='lower right', fontsize=8, ncol=3)
        if row == len(traces) - 1:
            trace_axes.set_xlabel('time since the first force sample [s]')
        _draw_psd(psd_axes, time_s, force_n, axle, row == len(traces) - 1)
    figure.suptitle(title, fontsize=12)
    figure.tight_layout(rect=(0.0, 0.0, 1.0, 0.97))
    buffer = _png_bytes(canvas)
    atomic_write(path, bytes(buffer))


def _draw_psd(axes, time_s, force_n, axle, last_row):
    if force_n.size >= 16 and time_s.size >= 2:
        period_s = float(np.median(np.diff(time_s)))
        rate_hz = 1.0 / period_s
        segment = int(min(REPORT_SEGMENT_S * rate_hz, force_n.size // 4))
        frequency_hz, psd = welch_psd(force_n, rate_hz, max(segment, 8))
        axes.loglog(frequency_hz[1:], psd[1:], linewidth=0.8, color='tab:purple')
        axes.set_xlim(frequency_hz[1], frequency_hz[-1])
    else:
        axes.text(0.5, 0.5, 'too few samples', ha='center', transform=axes.transAxes)
    axes.set_ylabel(f'PSD Q{axle} [N^2/Hz]')
    axes.grid(True, which='both', alpha=0.3)
    if last_row:
        axes.set_xlabel('frequency [Hz] (Welch, Hann)')


def _png_bytes(canvas):
    stream = io.BytesIO()
    canvas.print_png(stream)
    return stream.getvalue()
