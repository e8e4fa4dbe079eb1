"""
The live chain's plan: the three executables, and the ROS arguments each gets in a namespace.

One plan for every way the chain is started: ``launch/vt_dynamics.launch.py`` (``ros2
launch``), the tests that run vehicles side by side, and anyone scripting ``ros2 run``. Each
node gets, in order (later wins): its ``config/<executable>.yaml`` when a config directory is
given and holds one, the user's parameter files (keyed ``/**`` or ``/**/<node name>``, so
they match in any namespace), ``use_sim_time``, and per-node parameters.
"""

from dataclasses import dataclass, field
from pathlib import Path
import sys

from vt_dynamics.ros.processes import format_param_value

#: The chain, upstream first: what each node's name is (also its executable).
EXECUTABLES = ('irregularity_source', 'dynamics_node', 'force_monitor')


@dataclass(frozen=True)
class NodeLaunch:
    """One node of the chain: executable, namespace, parameter files and parameters."""

    executable: str
    namespace: str = '/'
    params_files: tuple = ()
    params: dict = field(default_factory=dict)

    def ros_arguments(self):
        """Return ``['--ros-args', '-r', '__ns:=...', '--params-file', F, '-p', 'a:=1']``."""
        arguments = ['--ros-args']
        if self.namespace != '/':
            arguments += ['-r', f'__ns:={self.namespace}']
        for path in self.params_files:
            arguments += ['--params-file', str(path)]
        for name, value in self.params.items():
            arguments += ['-p', f'{name}:={format_param_value(value)}']
        return arguments


def normalise_namespace(namespace):
    """
    Return ``namespace`` as ROS writes it: '/' or '/a/b' (no trailing '/').

    Raises
    ------
    ValueError
        For a name ROS would refuse (characters other than letters, digits, '_' and '/').

    """
    text = '/' + (namespace or '').strip('/')
    for part in text.strip('/').split('/'):
        if part and not (part.replace('_', 'a').isalnum() and not part[0].isdigit()):
            raise ValueError(f'namespace {namespace!r}: {part!r} is not a valid ROS name '
                             '(letters, digits and _, not starting with a digit)')
    return text


#: The parameters file of the lossless chain (keyed ``/**``: every node, any namespace).
LOSSLESS_PARAMS = 'lossless.yaml'


def config_file(name):
    """
    Return the path of one of the package's ``config`` files.

    Looked up in the package's share directory (a colcon or pip install), then next to the
    source tree (an editable install).

    Raises
    ------
    FileNotFoundError
        Naming every place looked in.

    """
    candidates = [Path(sys.prefix) / 'share' / 'vt_dynamics' / 'config' / name,
                  Path(__file__).resolve().parents[2] / 'config' / name]
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.insert(0, Path(get_package_share_directory('vt_dynamics')) / 'config' / name)
    except (ImportError, LookupError, ValueError):
        pass
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f'config file {name} not found in '
                            + ', '.join(str(path.parent) for path in candidates))


def chain_plan(namespace='/', use_sim_time=False, params_files=(), config_dir=None,
               params=None):
    """
    Plan the three nodes of one vehicle.

    Parameters
    ----------
    namespace : str
        The vehicle's namespace ('/' = root, e.g. '/train_1').
    use_sim_time : bool
        Run every node on ``/clock`` (``replay --clock``).
    params_files : sequence of path
        Parameter files given to every node, after the config files.
    config_dir : path, optional
        Directory with ``<executable>.yaml`` files (the package's ``config``); None: none.
    params : dict, optional
        ``{executable: {name: value}}``, applied last.

    Returns
    -------
    list of NodeLaunch
        Upstream first.

    """
    namespace = normalise_namespace(namespace)
    plan = []
    for executable in EXECUTABLES:
        files = []
        if config_dir is not None and (Path(config_dir) / f'{executable}.yaml').is_file():
            files.append(Path(config_dir) / f'{executable}.yaml')
        files.extend(Path(path) for path in params_files)
        node_params = {'use_sim_time': bool(use_sim_time)}
        node_params.update((params or {}).get(executable, {}))
        plan.append(NodeLaunch(executable, namespace, tuple(files), node_params))
    return plan
