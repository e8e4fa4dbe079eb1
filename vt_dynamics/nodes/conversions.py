"""Conversions between ROS messages and plain numbers (shared by the nodes)."""

NANOSECONDS_PER_SECOND = 1_000_000_000


def stamp_to_ns(stamp):
    """Return a builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * NANOSECONDS_PER_SECOND + stamp.nanosec
