"""
The architecture's rules, checked on the source: the import graph by folder and the one contract.

- Each folder of the package imports only the folders below it (:data:`MAY_IMPORT`, the table
  of ``doc/architecture.md``): the physics (``model``) knows nothing of the engine, the engine
  nothing of bags or ROS, the nodes use the runtime (``ros``), and only ``cli`` and the test
  kit (``testing``) sit on top; nothing in the product imports the test kit.
- ``model``, ``engine``, ``estimation``, ``analysis``, ``studies``, ``io``, ``fleet`` and
  ``contract`` import
  nothing of ROS, checked on the source and by importing them in a fresh interpreter.
- Topic names and the nanosecond constant are written only in ``vt_dynamics/contract.py``.
- Module names are distinct across folders (no two ``sweep.py``).
"""

import ast
from collections import Counter
from pathlib import Path
import re
import subprocess
import sys
import tokenize

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / 'vt_dynamics'
CONTRACT = PACKAGE / 'contract.py'
#: The folders (and top-level modules) of the package, and what each may import of the package.
_BASE = {'contract', 'files', 'checks', '__version__'}
MAY_IMPORT = {
    'contract': set(),
    'files': set(),
    'checks': set(),
    'model': _BASE,
    'engine': _BASE | {'model'},
    'analysis': _BASE | {'model'},
    'estimation': _BASE | {'model', 'engine', 'analysis'},
    'studies': _BASE | {'model', 'engine', 'analysis'},
    'io': _BASE | {'model', 'engine', 'analysis', 'estimation'},
    'fleet': _BASE | {'model', 'engine', 'analysis', 'estimation', 'studies', 'io'},
    'ros': _BASE | {'model', 'engine', 'analysis', 'estimation', 'io'},
    'nodes': _BASE | {'model', 'engine', 'analysis', 'estimation', 'io', 'ros'},
    'cli': _BASE | {'model', 'engine', 'analysis', 'estimation', 'studies', 'io', 'fleet', 'ros',
                    'nodes'},
    'testing': _BASE | {'model', 'engine', 'analysis', 'estimation', 'studies', 'io', 'ros',
                        'nodes'},
}
ROS_FREE_LAYERS = ('model', 'engine', 'estimation', 'analysis', 'studies', 'io', 'fleet')
#: Top-level modules that are ROS (or need it), and the package's own ROS layers.
ROS_MODULES = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'geometry_msgs',
               'diagnostic_msgs', 'trajectory_msgs', 'std_srvs', 'rosgraph_msgs', 'rosidl',
               'lifecycle_msgs', 'launch', 'launch_ros', 'ament_index_python',
               'vt_dynamics.nodes', 'vt_dynamics.ros', 'vt_dynamics.cli', 'vt_dynamics.testing')
#: A string that names one of the contract's topics.
TOPIC_LITERAL = re.compile(r'track/irregularity|wheel_force/|/wheel_force|(^|[\s(`])/diagnostics'
                           r'\b|(^|[\s(`])/clock\b')


def modules():
    """Return every module of the package as (dotted name, path)."""
    found = []
    for path in sorted(PACKAGE.rglob('*.py')):
        parts = path.relative_to(PACKAGE.parent).with_suffix('').parts
        if parts[-1] == '__init__':
            parts = parts[:-1]
        found.append(('.'.join(parts), path))
    return found


def imports_of(name, path):
    """Return the dotted names a module imports (anywhere in it, also inside functions)."""
    tree = ast.parse(path.read_text(encoding='utf-8'))
    package = name if path.name == '__init__.py' else name.rpartition('.')[0]
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')[:len(package.split('.')) - node.level + 1]
                module = '.'.join(base + ([node.module] if node.module else []))
            else:
                module = node.module
            names.append(module)
            names.extend(f'{module}.{alias.name}' for alias in node.names)
    return names


def _is_under(module, prefix):
    return module == prefix or module.startswith(prefix + '.')


def _layer(name):
    """Return the folder (or top-level module) of a dotted module name of the package."""
    parts = name.split('.')
    return parts[1] if len(parts) > 1 else ''


def test_module_discovery_sees_the_layers():
    names = {name for name, _ in modules()}
    for layer in MAY_IMPORT:
        assert f'vt_dynamics.{layer}' in names
    # Every folder of the package has its rule.
    assert {_layer(name) for name in names} - {''} == set(MAY_IMPORT)
    # The import parser resolves relative imports and `from package import module`.
    modes = dict(modules())['vt_dynamics.model.modes']
    assert 'vt_dynamics.model.assembly' in imports_of('vt_dynamics.model.modes', modes)


@pytest.mark.parametrize('name,path', modules(), ids=[name for name, _ in modules()])
def test_import_graph(name, path):
    layer = _layer(name)
    if not layer:
        return
    allowed = MAY_IMPORT[layer] | {layer}
    offending = sorted({m for m in imports_of(name, path)
                        if m.startswith('vt_dynamics.') and _layer(m) not in allowed})
    assert not offending, (f'{name} ({layer}/) may import only {sorted(allowed)}; '
                           f'it imports {offending}')
    if layer in ROS_FREE_LAYERS or name == 'vt_dynamics.contract':
        offending = [m for m in imports_of(name, path)
                     if any(_is_under(m, ros) for ros in ROS_MODULES)]
        assert not offending, f'{name} imports ROS: {offending}'


def test_the_rule_table_catches_an_upward_import():
    engine = dict(modules())['vt_dynamics.engine.streaming']
    assert all(_layer(m) in MAY_IMPORT['engine'] | {'engine'}
               for m in imports_of('vt_dynamics.engine.streaming', engine)
               if m.startswith('vt_dynamics.'))
    # An import of the nodes from the engine would be outside its rule.
    assert 'nodes' not in MAY_IMPORT['engine'] and 'testing' not in MAY_IMPORT['cli']


def test_module_names_are_distinct():
    stems = Counter(path.stem for _, path in modules() if path.stem != '__init__')
    repeated = sorted(stem for stem, count in stems.items() if count > 1)
    assert not repeated, f'module names used in more than one folder: {repeated}'


def test_ros_free_layers_import_without_rclpy():
    ros_free = [name for name, _ in modules()
                if name == 'vt_dynamics.contract'
                or name.split('.')[1:2] and name.split('.')[1] in ROS_FREE_LAYERS]
    code = ('import importlib, sys\n'
            f'for name in {ros_free!r}:\n'
            '    importlib.import_module(name)\n'
            "loaded = sorted(m for m in sys.modules if m.split('.')[0] in "
            f'{[m for m in ROS_MODULES if "." not in m]!r})\n'
            'print(loaded)\n')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            check=True)
    assert result.stdout.strip() == '[]', result.stdout


def _string_constants(tree):
    """Yield (line, text) of every string constant that is not a docstring."""
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(
                    body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                docstrings.add(id(body[0].value))
    for node in ast.walk(tree):
        if (isinstance(node, ast.Constant) and isinstance(node.value, str)
                and id(node) not in docstrings):
            yield node.lineno, node.value


def test_topic_names_only_in_the_contract():
    found = []
    for name, path in modules():
        if path == CONTRACT:
            continue
        tree = ast.parse(path.read_text(encoding='utf-8'))
        found += [f'{name}:{line}: {text!r}' for line, text in _string_constants(tree)
                  if TOPIC_LITERAL.search(text)]
    assert not found, 'topic names outside contract.py:\n' + '\n'.join(found)
    # The pattern does catch them where they belong.
    contract_strings = [text for _, text in _string_constants(ast.parse(CONTRACT.read_text()))]
    assert sum(bool(TOPIC_LITERAL.search(text)) for text in contract_strings) >= 4


def test_nanosecond_constant_only_in_the_contract():
    found = []
    for name, path in modules():
        if path == CONTRACT:
            continue
        with tokenize.open(path) as stream:
            for token in tokenize.generate_tokens(stream.readline):
                if token.type == tokenize.NUMBER and (
                        ast.literal_eval(token.string) in (10**9, 1e9)):
                    found.append(f'{name}:{token.start[0]}: {token.string}')
        text = path.read_text(encoding='utf-8')
        if re.search(r'^\s*NANOSECONDS_PER_SECOND\s*=', text, re.MULTILINE):
            found.append(f'{name}: defines NANOSECONDS_PER_SECOND')
    assert not found, 'the nanosecond constant outside contract.py:\n' + '\n'.join(found)
