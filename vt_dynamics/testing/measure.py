"""Stream measurements (kept for kit users; lives in :mod:`vt_dynamics.analysis.measure`)."""

from vt_dynamics.analysis.measure import (count_loss, JitterStats, latency_stats,  # noqa: F401
                                          LatencyStats, latest_status_values, LossReport,
                                          period_jitter, real_time_factor)
