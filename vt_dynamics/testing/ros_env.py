"""Isolated ROS 2 environments for tests (kept for kit users; see vt_dynamics.ros.domain)."""

from vt_dynamics.ros.domain import (allocate_domain_id, DEFAULT_DOMAIN_RANGE,  # noqa: F401
                                    domain_range, DOMAIN_RANGE_VARIABLE, isolated_ros_env,
                                    MATCH_SETTLE_S, use_localhost_discovery, VALID_DOMAIN_IDS,
                                    worker_domain_range)
