"""Stream measurements (kept for kit users; lives in :mod:`vt_dynamics.analysis.measure`)."""

from vt_dynamics.analysis.measure import (count_loss, JitterStats, LatencyStats,  # noqa: F401
                                          latency_stats, latest_status_values, LossReport,
                                          period_jitter, real_time_factor)
