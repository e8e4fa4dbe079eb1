"""Isolated ROS 2 environments for tests (kept for kit users; lives in :mod:`vt_dynamics.ros.domain`)."""

from vt_dynamics.ros.domain import (allocate_domain_id, DEFAULT_DOMAIN_RANGE,  # noqa: F401
                                    DOMAIN_RANGE_VARIABLE, domain_range, isolated_ros_env,
                                    MATCH_SETTLE_S, use_localhost_discovery, VALID_DOMAIN_IDS)
