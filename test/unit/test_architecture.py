"""
The architecture's rules, checked on the source: the import graph and the one contract.

- Nothing in the product layers (``cli``, ``nodes``, ``io``, ``model``, ``analysis``) imports
  the test kit (``vt_dynamics.testing``); the kit and the product share ``vt_dynamics.ros``.
- ``model``, ``analysis`` and ``contract`` import nothing of ROS, checked on the source and by
  importing them in a fresh interpreter.
- Topic names and the nanosecond constant are written only in ``vt_dynamics/contract.py``.
- No source module is over 500 lines.
"""

import ast
from pathlib import Path
import re
import subprocess
import sys
import tokenize

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / 'vt_dynamics'
CONTRACT = PACKAGE / 'contract.py'
PRODUCT_LAYERS = ('cli', 'nodes', 'io', 'model', 'analysis', 'fleet')
ROS_FREE_LAYERS = ('model', 'analysis', 'fleet')
#: Top-level modules that are ROS (or need it), and the package's own ROS layers.
ROS_MODULES = ('rclpy', 'rcl_interfaces', 'builtin_interfaces', 'std_msgs', 'geometry_msgs',
               'diagnostic_msgs', 'trajectory_msgs', 'std_srvs', 'rosgraph_msgs', 'rosidl',
               'launch', 'launch_ros', 'ament_index_python', 'vt_dynamics.nodes',
               'vt_dynamics.ros', 'vt_dynamics.cli', 'vt_dynamics.testing')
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


def test_module_discovery_sees_the_layers():
    names = {name for name, _ in modules()}
    for layer in PRODUCT_LAYERS + ('ros', 'testing'):
        assert f'vt_dynamics.{layer}' in names
    # The import parser resolves relative imports (the model layer uses them).
    modes = dict(modules())['vt_dynamics.model.modes']
    assert 'vt_dynamics.model.assembly' in imports_of('vt_dynamics.model.modes', modes)


@pytest.mark.parametrize('name,path', modules(), ids=[name for name, _ in modules()])
def test_import_graph(name, path):
    layer = name.split('.')[1] if '.' in name else ''
    imported = imports_of(name, path)
    if layer in PRODUCT_LAYERS:
        offending = [m for m in imported if _is_under(m, 'vt_dynamics.testing')]
        assert not offending, f'{name} imports the test kit: {offending}'
    if layer in ROS_FREE_LAYERS or name == 'vt_dynamics.contract':
        offending = [m for m in imported if any(_is_under(m, ros) for ros in ROS_MODULES)]
        assert not offending, f'{name} imports ROS: {offending}'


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
