"""The project's node classes must not overwrite the attributes rclpy.Node keeps for itself."""

import ast
from pathlib import Path

import rclpy


NODES_DIR = Path(__file__).resolve().parents[2] / 'vt_dynamics' / 'nodes'


def _node_attribute_names(domain_id):
    """Return the instance attributes a bare rclpy.Node sets (its bookkeeping)."""
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = rclpy.create_node('vt_bare', context=context)
        # Name-mangled attributes (__handle -> _Node__handle) cannot clash by accident.
        names = {name for name in vars(node) if not name.startswith('_Node__')}
        node.destroy_node()
    finally:
        context.try_shutdown()
    return names


def _self_assignments(class_node):
    for node in ast.walk(class_node):
        targets = node.targets if isinstance(node, ast.Assign) else (
            [node.target] if isinstance(node, (ast.AnnAssign, ast.AugAssign)) else [])
        for target in targets:
            for element in ast.walk(target):
                if (isinstance(element, ast.Attribute) and isinstance(element.value, ast.Name)
                        and element.value.id == 'self'):
                    yield element.attr, element.lineno


def test_node_subclasses_keep_rclpy_bookkeeping(ros_env):
    # Overwriting e.g. Node._publishers once hid the parameter-events and diagnostics
    # publishers from rclpy (and made a matched-count report read the wrong publisher).
    reserved = _node_attribute_names(int(ros_env['ROS_DOMAIN_ID']))
    assert {'_publishers', '_subscriptions', '_timers', '_clients', '_services'} <= reserved
    classes = 0
    clashes = []
    for path in sorted(NODES_DIR.glob('*.py')):
        tree = ast.parse(path.read_text(), filename=str(path))
        for class_node in (n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)):
            if not any(isinstance(base, ast.Name) and base.id == 'Node'
                       for base in class_node.bases):
                continue
            classes += 1
            clashes += [f'{path.name}:{line} {class_node.name}.{name}'
                        for name, line in _self_assignments(class_node) if name in reserved]
    assert classes == 4  # dynamics node, monitor, source, track estimator
    assert not clashes, clashes
