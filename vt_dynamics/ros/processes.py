"""
Run one of the project's executables as a separate process, and never leave it behind.

Every :class:`NodeProcess` started is registered; :func:`kill_all` (run at interpreter exit and
by the pytest fixtures at session end) kills the process groups of those still running.
"""

import atexit
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time

import psutil

_registry_lock = threading.Lock()
_running = []


def format_param_value(value):
    """Format a Python value for ``-p name:=value`` (floats keep a decimal point)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_param_value(item) for item in value) + ']'
    return str(value)


def ros_args(params=None, params_file=None, remaps=None):
    """Build ``['--ros-args', '-p', 'a:=1.0', '--params-file', F, '-r', 'from:=to']``."""
    arguments = []
    for name, value in (params or {}).items():
        arguments += ['-p', f'{name}:={format_param_value(value)}']
    if params_file is not None:
        arguments += ['--params-file', str(params_file)]
    for source, target in (remaps or {}).items():
        arguments += ['-r', f'{source}:={target}']
    return ['--ros-args', *arguments] if arguments else []


def console_script(name):
    """Path of console script ``name`` installed next to ``sys.executable``."""
    path = Path(sys.executable).parent / name
    if not path.exists():
        raise FileNotFoundError(f'console script {name!r} not found in {path.parent}')
    return str(path)


def _die_with_parent():
    """
    In the child, before exec: ask Linux to SIGKILL it when the test process dies.

    The atexit clean-up does not run when pytest itself is killed (SIGTERM, SIGKILL, a CI
    timeout), and nodes in their own session would outlive it and disturb later runs on the
    same domain. Elsewhere this is a no-op.
    """
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        pass


class NodeProcess:
    """
    A child process (usually an rclpy node) in its own process group, logging to a file.

    Parameters
    ----------
    executable : str, optional
        Console-script name found next to ``sys.executable`` (e.g. ``'dynamics_node'`` or
        ``'vt-dynamics'``), or a path.
    args : sequence of str
        Arguments after the executable (e.g. ``['replay', 'bag']``).
    code : str, optional
        Run ``python -c code`` instead of ``executable`` (handy for small rclpy publishers in
        tests; ``python -m module`` is ``executable=sys.executable, args=['-m', module]``).
    params : dict, optional
        ROS parameters, passed as ``--ros-args -p name:=value``.
    params_file : path, optional
        ``--params-file``. Remappings (``-r from:=to``, :func:`ros_args`) go in ``args``.
    env : dict, optional
        Environment (use :func:`vt_dynamics.ros.domain.isolated_ros_env`); default ``os.environ``.
    log_path : path, optional
        File receiving stdout and stderr; default a new file in the temp folder.

    Examples
    --------
    >>> with NodeProcess('vt-dynamics', ['replay', 'bag'], env=env) as node:  # doctest: +SKIP
    ...     node.wait_for_log('published', timeout_s=10)
    >>> node.returncode                                                        # doctest: +SKIP
    0

    """

    def __init__(self, executable=None, args=(), *, code=None, params=None, params_file=None,
                 env=None, log_path=None):
        if (executable is None) == (code is None):
            raise ValueError('give exactly one of executable, code')
        if code is not None:
            command = [sys.executable, '-c', code]
        elif os.sep in executable:
            command = [executable]
        else:
            command = [console_script(executable)]
        self.command = command + [str(arg) for arg in args] + ros_args(params, params_file)
        self.env = dict(os.environ if env is None else env)
        if log_path is None:
            handle, log_path = tempfile.mkstemp(prefix='vt_node_', suffix='.log')
            os.close(handle)
        self.log_path = Path(log_path)
        self.process = None
        self.returncode = None

    @property
    def pid(self):
        """Process id (None before start)."""
        return None if self.process is None else self.process.pid

    def start(self):
        """Start the process (own session/process group); returns self."""
        if self.process is not None:
            raise RuntimeError('process already started')
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        with open(self.log_path, 'ab') as log:
            self.process = subprocess.Popen(
                self.command, env=self.env, stdin=subprocess.DEVNULL, stdout=log,
                stderr=subprocess.STDOUT, start_new_session=True,
                preexec_fn=_die_with_parent)
        with _registry_lock:
            _running.append(self)
        return self

    def is_running(self):
        """Return whether the process is alive."""
        return self.process is not None and self.process.poll() is None

    def _signal_group(self, signum):
        try:
            os.killpg(self.process.pid, signum)
        except (ProcessLookupError, PermissionError):
            pass

    def send_signal(self, signum):
        """Send ``signum`` to the whole process group."""
        self._signal_group(signum)

    def wait(self, timeout_s=None):
        """Wait for exit; return the exit code (negative: killed by that signal)."""
        self.returncode = self.process.wait(timeout=timeout_s)
        self._forget()
        return self.returncode

    def stop(self, timeout_s=5.0):
        """
        Stop: SIGINT, wait ``timeout_s``; then SIGTERM, wait; then SIGKILL.

        Returns
        -------
        int
            Exit code (``-signal`` when killed by a signal); also in :attr:`returncode`.

        """
        if self.process is None:
            return None
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.process.poll() is not None:
                break
            self._signal_group(signum)
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                continue
        self.returncode = self.process.wait()
        # Grandchildren in the group must not outlive the process.
        self._signal_group(signal.SIGKILL)
        self._forget()
        return self.returncode

    def _forget(self):
        with _registry_lock:
            if self in _running:
                _running.remove(self)

    def log_text(self):
        """Return the log written so far."""
        try:
            return self.log_path.read_text(errors='replace')
        except FileNotFoundError:
            return ''

    def wait_for_log(self, pattern, timeout_s=10.0):
        """
        Wait until the log matches regular expression ``pattern``; return the match.

        Raises
        ------
        TimeoutError
            Not seen in time, or the process exited first (the log tail is in the message).

        """
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        while True:
            match = regex.search(self.log_text())
            if match:
                return match
            exited = self.process is not None and self.process.poll() is not None
            if exited or time.monotonic() > deadline:
                tail = ' | '.join(self.log_text().strip().splitlines()[-5:])
                reason = f'exited with {self.process.returncode}' if exited else 'timed out'
                raise TimeoutError(f'{pattern!r} not in log of {self.command[0]} ({reason}); '
                                   f'log tail: {tail}')
            time.sleep(0.05)

    def cpu_percent(self, period_s=1.0):
        """CPU use of the process over ``period_s`` [%] (100 = one core)."""
        return psutil.Process(self.process.pid).cpu_percent(interval=period_s)

    def rss_bytes(self):
        """Resident set size [bytes]."""
        return psutil.Process(self.process.pid).memory_info().rss

    def __enter__(self):
        if self.process is None:
            self.start()
        return self

    def __exit__(self, exc_type, exc, traceback):
        self.stop()
        return False


def kill_all():
    """Kill (SIGKILL, whole process group) every registered process still running."""
    with _registry_lock:
        processes = list(_running)
        _running.clear()
    for node in processes:
        if node.process is not None:
            node._signal_group(signal.SIGKILL)
            try:
                node.returncode = node.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass


def running_processes():
    """Return the registered processes not yet stopped."""
    with _registry_lock:
        return list(_running)


atexit.register(kill_all)
