"""
The unit tier's boundary, enforced: no rclpy context, no node process, no sleep.

For every test under ``test/unit/``:

* in this process, ``rclpy.init`` / ``rclpy.context.Context.init`` raise;
* starting a node (a console script of the package's nodes, ``ros2``, ``-m vt_dynamics.nodes``
  or a :class:`~vt_dynamics.ros.processes.NodeProcess`) raises;
* every child process gets ``guard/`` on its ``PYTHONPATH``, whose ``sitecustomize`` makes an
  rclpy context in the child raise too (a CLI command that would start ROS);
* ``time.sleep`` called from the tests or the package raises (a unit test waits for nothing;
  the standard library's own polling, e.g. ``subprocess.run(timeout=...)``, may sleep).

Each violation is also recorded, and the test fails at teardown even when the code under test
caught the error. A test that needs any of these belongs in ``test/ros/`` or ``test/system/``.
"""

import importlib.util
import os
from pathlib import Path
import subprocess
import sys
import time

import pytest

GUARD_DIR = Path(__file__).resolve().parent / 'guard'
#: Sleeps called from files under here (tests, the package) are violations.
REPOSITORY_PREFIX = str(Path(__file__).resolve().parents[2]) + os.sep
#: Executables that are ROS nodes (or start them) whatever their arguments.
NODE_EXECUTABLES = frozenset({'dynamics_node', 'irregularity_source', 'force_monitor', 'ros2'})


class UnitTierViolation(RuntimeError):
    """A unit-tier test did what only the ros/system tiers may do."""


def _node_command(args):
    """Return whether the Popen ``args`` start a node (or ``ros2``)."""
    argv = [args] if isinstance(args, (str, bytes, os.PathLike)) else list(args)
    if not argv:
        return False
    if os.path.basename(os.fsdecode(argv[0])).split()[0] in NODE_EXECUTABLES:
        return True
    argv = [os.fsdecode(arg) for arg in argv]
    return any(flag == '-m' and module.startswith('vt_dynamics.nodes')
               for flag, module in zip(argv, argv[1:]))


class UnitGuard:
    """The violations of one test: ``violations`` (this process), ``child_log`` (children)."""

    #: What a violation raises.
    Violation = UnitTierViolation

    def __init__(self, child_log):
        self.violations = []
        self.child_log = child_log

    def take(self):
        """Return and forget every violation so far (for the guard's own tests)."""
        taken = self.violations[:]
        if self.child_log.exists():
            taken += self.child_log.read_text(encoding='utf-8').splitlines()
            self.child_log.unlink()
        self.violations.clear()
        return taken


@pytest.fixture(autouse=True)
def unit_guard(monkeypatch, tmp_path_factory):
    """Enforce the unit tier's boundary for this test (see the module docstring)."""
    guard = UnitGuard(tmp_path_factory.mktemp('unit_guard') / 'violations.log')
    child_log = guard.child_log

    def violate(what):
        guard.violations.append(what)
        raise UnitTierViolation(f'unit tier: {what} (move the test to test/ros/ or '
                                'test/system/)')

    if importlib.util.find_spec('rclpy') is not None:
        import rclpy.context

        def context_init(self, *args, **kwargs):
            violate('rclpy context created')

        monkeypatch.setattr(rclpy.context.Context, 'init', context_init)

    real_popen_init = subprocess.Popen.__init__

    def popen_init(self, args, *rest, **kwargs):
        if _node_command(args):
            violate(f'node process started: {args!r}')
        env = dict(os.environ if kwargs.get('env') is None else kwargs['env'])
        env['PYTHONPATH'] = os.pathsep.join(
            [str(GUARD_DIR)] + [part for part in [env.get('PYTHONPATH')] if part])
        env['VT_DYNAMICS_UNIT_GUARD_LOG'] = str(child_log)
        kwargs['env'] = env
        real_popen_init(self, args, *rest, **kwargs)

    monkeypatch.setattr(subprocess.Popen, '__init__', popen_init)

    def no_sleep(seconds):
        caller = sys._getframe(1).f_code.co_filename
        if caller.startswith(REPOSITORY_PREFIX):
            violate(f'time.sleep({seconds!r}) in {caller}')
        real_sleep(seconds)  # the standard library's own polling (subprocess.wait)

    real_sleep = time.sleep
    monkeypatch.setattr(time, 'sleep', no_sleep)
    yield guard
    monkeypatch.undo()
    violations = guard.take()
    if violations:
        pytest.fail('unit-tier boundary crossed: ' + '; '.join(violations), pytrace=False)
