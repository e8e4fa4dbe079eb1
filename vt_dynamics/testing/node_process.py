"""Node processes (kept for kit users; lives in :mod:`vt_dynamics.ros.processes`)."""

from vt_dynamics.ros.processes import (console_script, format_param_value,  # noqa: F401
                                       kill_all, NodeProcess, ros_args, running_processes)
