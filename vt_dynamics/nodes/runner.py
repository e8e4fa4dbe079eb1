"""
Run a node until SIGINT/SIGTERM with the EventsExecutor, the way every executable here does.

The EventsExecutor takes kHz message streams that the default executor cannot (its per-message
wait-set rebuild costs about as much as our whole sample processing). Its ``spin()`` in the
rclpy 7.1 wheels busy-waits (about half a core when idle) and ignores SIGINT, and a
KeyboardInterrupt raised inside a callback called from C++ surfaces as a pybind11 error: so
``spin_once`` with a timeout, and a stop flag set by our own signal handlers.
"""

import signal
import sys
import threading
import time

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.qos_overriding_options import InvalidQosOverridesError

from vt_dynamics.model.parameters import ParameterError

#: How long one spin waits for work [s]; bounds the reaction time to a stop signal.
SPIN_TIMEOUT_S = 0.1
#: A node with a high-rate stream (``node.pump``) services its executor (timers, services,
#: low-rate subscriptions) this often [s]: one ``spin_once(0)`` costs about 90-100 us here, so
#: per wake-up it would cost more than the samples it interrupts. At 0.02 s (150 calls/s) the
#: service slots were half of the force monitor's CPU at real time (py-spy); 0.05 s keeps a
#: parameter change or service call answered within a twentieth of a second.
SERVICE_PERIOD_S = 0.05
#: ``spin_once(0)`` calls per service slot: each runs at most one ready callback.
SERVICE_CALLS = 3


def run_node(node_factory, args=None,
             user_errors=(ValueError, ParameterError, ParameterException,
                          InvalidQosOverridesError)):
    """
    Create a node with ``node_factory()`` and spin it until SIGINT or SIGTERM.

    Returns
    -------
    int
        0 on a clean stop, 1 (after one ``error: ...`` line) for bad parameters.

    """
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    stop = threading.Event()
    previous = {signum: signal.signal(signum, lambda *_: stop.set())
                for signum in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = node_factory()
        executor = EventsExecutor()
        executor.add_node(node)
        pump = getattr(node, 'pump', None)
        if pump is None:
            # ``finished``: a node that ends by itself (the source with exit_when_done).
            while not stop.is_set() and rclpy.ok() and not getattr(node, 'finished', False):
                executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        else:
            _pump_and_service(pump, executor, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except user_errors as exc:
        print(f'error: {exc}'.replace('\n', ' '), file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return 0


def _pump_and_service(pump, executor, stop):
    """Alternate the node's stream pump (waits up to a slot) with executor service."""
    next_service_s = [0.0]

    def service():
        now_s = time.monotonic()
        if now_s >= next_service_s[0]:
            next_service_s[0] = now_s + SERVICE_PERIOD_S
            for _ in range(SERVICE_CALLS):
                executor.spin_once(timeout_sec=0)

    while not stop.is_set() and rclpy.ok():
        pump(SERVICE_PERIOD_S, service)
        service()
