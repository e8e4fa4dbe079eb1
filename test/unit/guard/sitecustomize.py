"""
Unit-tier guard for child Python processes (on their PYTHONPATH, see test/unit/conftest.py).

Creating an rclpy context (``rclpy.init``, ``Context.init``) raises, and the violation is
appended to the file in ``$VT_DYNAMICS_UNIT_GUARD_LOG``, so the parent test fails even when
the child's error is caught or its exit status expected.
"""

import importlib.abc
import importlib.machinery
import os
import sys

MESSAGE = 'unit tier: a child process created an rclpy context (move the test to test/ros/)'


def _violation():
    log = os.environ.get('VT_DYNAMICS_UNIT_GUARD_LOG')
    if log:
        with open(log, 'a', encoding='utf-8') as stream:
            stream.write(f'{MESSAGE}: {sys.argv!r}\n')
    raise RuntimeError(MESSAGE)


class _GuardedContextLoader(importlib.abc.Loader):
    def __init__(self, loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        self._loader.exec_module(module)

        def init(self, *args, **kwargs):
            _violation()

        module.Context.init = init


class _GuardFinder(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name != 'rclpy.context':
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is not None and spec.loader is not None:
            spec.loader = _GuardedContextLoader(spec.loader)
        return spec


sys.meta_path.insert(0, _GuardFinder())
