"""
Every module imports with the declared dependencies only: setup.py and package.xml agree.

The package's imports (module level and inside functions) are read from the source; each
third-party module must come from a distribution that ``setup.py`` declares for that part of
the package, and each must have its rosdep key in ``package.xml``:

- the product (everything but ``vt_dynamics.testing``): ``install_requires``, plus the ``ros``
  extra for the ROS 2 packages (which come from a ROS install under colcon);
- the test kit (``vt_dynamics.testing``): those plus the ``testing`` extra;
- an optional feature's module (:data:`OPTIONAL_MODULES`, e.g. ``foxglove`` for
  ``vt-dynamics view``): its own extra only, imported inside functions only (so everything
  else runs without it), named by the CLI's one-line hint, installed by the Makefile, and,
  being pip-only with no rosdep key, named in a comment of ``package.xml`` instead of an
  ``exec_depend``.
"""

import ast
import importlib.metadata
from pathlib import Path
import re
import sys
import xml.etree.ElementTree as ElementTree

import pytest

REPOSITORY = Path(__file__).resolve().parents[2]
PACKAGE = REPOSITORY / 'vt_dynamics'
#: Distribution (lower case, '-' for '_' and '.') -> its rosdep key in package.xml.
ROSDEP_KEYS = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'pyyaml': 'python3-yaml',
               'matplotlib': 'python3-matplotlib', 'rosbags': 'python3-rosbags-pip',
               'ruamel-yaml': 'python3-ruamel.yaml', 'psutil': 'python3-psutil',
               'pytest': 'python3-pytest', 'setuptools': 'python3-setuptools'}
#: Top-level modules that are ROS 2 packages: declared in package.xml by their own name and,
#: for pip users, through the ``ros`` extra (ros-jazzy-rclpy, ros-jazzy-common-interfaces).
ROS_PACKAGES = {'rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'std_srvs',
                'geometry_msgs', 'diagnostic_msgs', 'trajectory_msgs', 'rosgraph_msgs',
                'ament_index_python'}
#: Top-level modules of optional features -> (the extra that installs them, distribution).
OPTIONAL_MODULES = {'foxglove': ('viewer', 'foxglove-sdk'), 'dask': ('fleet', 'dask'),
                    'pyarrow': ('parquet', 'pyarrow')}


def _normalise(name):
    return re.sub(r'[-_.]+', '-', name).lower()


def _setup_requirements():
    """Return (install_requires, extras_require) as written in setup.py (literals)."""
    tree = ast.parse((REPOSITORY / 'setup.py').read_text(encoding='utf-8'))
    call = next(node for node in ast.walk(tree) if isinstance(node, ast.Call)
                and getattr(node.func, 'id', '') == 'setup')
    keywords = {keyword.arg: ast.literal_eval(keyword.value) for keyword in call.keywords
                if keyword.arg in ('install_requires', 'extras_require')}
    return keywords['install_requires'], keywords['extras_require']


def _distribution_names(requirements):
    return {_normalise(re.split(r'[<>=!~\[; ]', requirement, maxsplit=1)[0])
            for requirement in requirements}


def _package_xml_depends(kind):
    root = ElementTree.parse(REPOSITORY / 'package.xml').getroot()
    return {element.text.strip() for element in root.iter(kind)}


def _third_party_imports(path):
    """Top-level names of the absolute imports of one module that are neither stdlib nor ours."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            names.add(node.module.split('.')[0])
    return {name for name in names
            if name not in sys.stdlib_module_names and name != 'vt_dynamics'}


def _imports(kit):
    found = {}
    for path in sorted(PACKAGE.rglob('*.py')):
        in_kit = path.relative_to(PACKAGE).parts[0] == 'testing'
        if in_kit == kit:
            for name in _third_party_imports(path):
                found.setdefault(name, []).append(str(path.relative_to(REPOSITORY)))
    return found


def _distributions_of(module):
    distributions = importlib.metadata.packages_distributions().get(module)
    assert distributions, f'{module} is imported but installed by no distribution here'
    return {_normalise(name) for name in distributions}


@pytest.mark.parametrize('kit', [False, True], ids=['product', 'testing kit'])
def test_every_import_is_declared_in_setup_py(kit):
    install_requires, extras = _setup_requirements()
    assert 'ros' in extras and 'testing' in extras
    declared = _distribution_names(install_requires)
    if kit:
        declared |= _distribution_names(extras['testing'])
    missing = {}
    for module, where in _imports(kit).items():
        if module in ROS_PACKAGES:
            continue
        if module in OPTIONAL_MODULES:
            extra, distribution = OPTIONAL_MODULES[module]
            assert distribution in _distribution_names(extras.get(extra, [])), (module, extra)
            assert distribution not in declared, f'{distribution} is optional: only [{extra}]'
            continue
        if not _distributions_of(module) & declared:
            missing[module] = where
    assert not missing, f'imported but not declared in setup.py: {missing}'


@pytest.mark.parametrize('kit', [False, True], ids=['product', 'testing kit'])
def test_every_import_has_its_rosdep_key_in_package_xml(kit):
    exec_depends = _package_xml_depends('exec_depend')
    depends = exec_depends | (_package_xml_depends('test_depend') if kit else set())
    missing = {}
    for module, where in _imports(kit).items():
        if module in OPTIONAL_MODULES:
            continue  # pip only: test_optional_modules_stay_optional
        if module in ROS_PACKAGES:
            key = module
        else:
            (distribution,) = _distributions_of(module) & set(ROSDEP_KEYS) or {module}
            key = ROSDEP_KEYS.get(distribution, f'<no rosdep key known for {distribution}>')
        if key not in depends:
            missing[module] = (key, where)
    assert not missing, f'imported but missing from package.xml: {missing}'


def _module_level_imports(path):
    tree = ast.parse(path.read_text(encoding='utf-8'))
    names = set()
    for node in tree.body:
        if isinstance(node, ast.Import):
            names.update(alias.name.split('.')[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            names.add(node.module.split('.')[0])
    return names


@pytest.mark.parametrize('module', sorted(OPTIONAL_MODULES))
def test_optional_modules_stay_optional(module):
    from vt_dynamics.cli.main import OPTIONAL_MODULE_EXTRAS
    extra, distribution = OPTIONAL_MODULES[module]
    users = [path for path in sorted(PACKAGE.rglob('*.py'))
             if module in _third_party_imports(path)]
    assert users, f'{module} is listed as optional but imported nowhere'
    at_module_level = [str(path.relative_to(REPOSITORY)) for path in users
                       if module in _module_level_imports(path)]
    assert not at_module_level, f'{module} imported at module level: {at_module_level}'
    # A missing module is named with its extra in one line (test_viewer runs it).
    assert OPTIONAL_MODULE_EXTRAS.get(module) == extra
    # The Makefile's environment (make test, CI) has the feature, so its tests run.
    install = re.search(r"pip install -e '\.\[([^\]]*)\]'",
                        (REPOSITORY / 'Makefile').read_text(encoding='utf-8'))
    assert install and extra in install.group(1).split(','), 'Makefile: extra not installed'
    # Colcon users learn of it from package.xml, where rosdep has no key to give it.
    text = (REPOSITORY / 'package.xml').read_text(encoding='utf-8')
    comments = ' '.join(' '.join(part.split())
                        for part in re.findall(r'<!--(.*?)-->', text, re.S))
    assert f'[{extra}] extra, {distribution}' in comments, comments
    assert distribution not in _package_xml_depends('exec_depend')


def test_runtime_requirements_all_have_rosdep_keys():
    install_requires, _ = _setup_requirements()
    exec_depends = _package_xml_depends('exec_depend')
    for distribution in _distribution_names(install_requires) - {'setuptools'}:
        assert ROSDEP_KEYS.get(distribution) in exec_depends, distribution


def test_pyproject_declares_the_build_system():
    text = (REPOSITORY / 'pyproject.toml').read_text(encoding='utf-8')
    try:
        import tomllib  # Python >= 3.11
    except ImportError:  # Python 3.10: the two keys, read plainly
        build_system = {
            'build-backend': re.search(r'^build-backend = "([^"]+)"', text, re.M).group(1),
            'requires': re.findall(r'"([^"]+)"', re.search(r'^requires = \[(.*)\]', text,
                                                           re.M).group(1))}
    else:
        build_system = tomllib.loads(text)['build-system']
    assert build_system['build-backend'] == 'setuptools.build_meta'
    assert any(requirement.startswith('setuptools') for requirement in build_system['requires'])


@pytest.mark.parametrize('command', [['record', 'out_bag', '--duration', '1'],
                                     ['demo', '--duration', '1']])
def test_cli_without_ros_says_which_extra_in_one_line(tmp_path, command):
    """With rclpy absent, the command prints one line naming the extra and writes nothing."""
    import subprocess
    code = ("import sys; sys.modules['rclpy'] = None\n"  # import rclpy now raises
            'from vt_dynamics.cli.main import main\n'
            f'sys.exit(main({command!r}))\n')
    result = subprocess.run([sys.executable, '-c', code], cwd=tmp_path, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 1, result.stderr
    assert result.stderr.strip().splitlines() == [
        'error: this command needs rclpy, which is not installed: pip install '
        "'vt_dynamics[ros]' or source a ROS 2 Jazzy install"], result.stderr
    assert list(tmp_path.iterdir()) == []
