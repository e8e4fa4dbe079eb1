"""
Write the generated parts of the documentation from the code, so that they cannot drift.

- ``doc/generated/<node>.md`` for each of the three nodes: its topics and services as the
  ROS graph shows them once the node is created with its defaults (names, types, QoS
  reliability and durability; an entity that only a boolean option turns on or off is
  marked with it), its parameters with their descriptors (default, unit, range, read-only,
  description; grouped by the ``Option`` table that declares them, whatever that table is
  called in the node's module), and the diagnostics keys of :mod:`vt_dynamics.contract` the
  node's modules use. Each topic's meaning is its ``#:`` comment in ``contract.py``.
- ``doc/generated/cli.md``: every ``vt-dynamics`` subcommand from its argparse parser.
- The README blocks ``cli_commands`` (one line per subcommand) and ``validation_summary``
  (the headline rows of ``doc/validation.md``, which ``make validation`` writes).

``python doc/generate.py`` writes them; ``python doc/generate.py --check`` writes nothing and
exits 1 naming every stale file (``test/system/test_docs.py`` runs it).
"""

import argparse
import ast
import importlib
import inspect
import os
from pathlib import Path
import re
import sys

DOC = Path(__file__).resolve().parent
REPOSITORY = DOC.parent
GENERATED = DOC / 'generated'
README = REPOSITORY / 'README.md'
VALIDATION = DOC / 'validation.md'
#: Node module -> its node class; each gets ``doc/generated/<module's last name>.md``.
NODES = {
    'vt_dynamics.nodes.dynamics_node': 'DynamicsNode',
    'vt_dynamics.nodes.irregularity_source': 'IrregularitySource',
    'vt_dynamics.nodes.force_monitor': 'ForceMonitor',
    'vt_dynamics.nodes.track_estimator': 'TrackEstimatorNode',
}
#: Services every rclpy node has; the pages name them once instead of listing them.
STANDARD_SERVICE_TYPES = ('rcl_interfaces/srv/', 'type_description_interfaces/srv/')
#: Topics every rclpy node has.
STANDARD_TOPICS = ('/rosout', '/parameter_events')
#: The argparse width the pages are written at (the terminal's would make them vary).
USAGE_WIDTH = 96


def _cell(text):
    """Return ``text`` fit for one Markdown table cell."""
    return ' '.join(str(text).split()).replace('|', '\\|')


# ----------------------------------------------------------------------------------------
# contract.py: the constants and their comments
# ----------------------------------------------------------------------------------------


def contract_comments():
    """Return ``{constant name: its '#:' comment}`` of ``vt_dynamics/contract.py``."""
    from vt_dynamics import contract
    source = Path(contract.__file__).read_text(encoding='utf-8').splitlines()
    comments, pending = {}, []
    for line in source:
        stripped = line.strip()
        if stripped.startswith('#:'):
            pending.append(stripped[2:].strip())
            continue
        match = re.match(r'^([A-Z][A-Z0-9_]*)(?:\s*,\s*[A-Z][A-Z0-9_]*)*\s*=', line)
        if match and pending:
            for name in re.findall(r'[A-Z][A-Z0-9_]*', line.split('=')[0]):
                comments[name] = ' '.join(pending)
        pending = [] if not stripped.startswith('#') or stripped.startswith('# ---') else pending
    return comments


def contract_section(title):
    """Return the constant names of the ``# --- title`` section of ``contract.py``, in order."""
    from vt_dynamics import contract
    text = Path(contract.__file__).read_text(encoding='utf-8')
    start = text.index(f'# --- {title}')
    end = text.find('# ---', start + 5)
    section = text[start:end if end >= 0 else len(text)]
    names = []
    for node in ast.parse(section).body:
        if isinstance(node, ast.Assign):
            for target in node.targets:
                elements = target.elts if isinstance(target, ast.Tuple) else [target]
                names += [element.id for element in elements if isinstance(element, ast.Name)]
    return names


def topic_constants():
    """Return ``[(constant name, (absolute topic, ...))]`` for every topic of the contract."""
    from vt_dynamics import contract
    found = []
    for name in contract_section('Topics'):
        value = getattr(contract, name)
        if not name.endswith(('_TOPIC', '_TOPICS')):
            continue
        topics = value if isinstance(value, tuple) else (value,)
        if value == contract.STATE_TOPIC:  # private (~/): one topic per node name
            topics = tuple(contract.state_topic(node) for node in (
                contract.DYNAMICS_NODE_NAME, contract.MONITOR_NODE_NAME))
        found.append((name, tuple(contract.absolute(topic) for topic in topics)))
    return found


# ----------------------------------------------------------------------------------------
# the nodes: created with their defaults, read back through the ROS graph
# ----------------------------------------------------------------------------------------


def option_tables(module):
    """
    Return ``[(table name, defining module, {name: Option})]`` of a node module.

    Every module-level dict whose values are all :class:`~vt_dynamics.nodes.options.Option`
    counts, whatever it is called (the node's own ``OPTIONS``, an imported ``RATE_OPTIONS``), in
    the order :func:`declare_options` is called on them.
    """
    from vt_dynamics.nodes.options import Option
    tables = {}
    for name, value in vars(module).items():
        if (isinstance(value, dict) and value
                and all(isinstance(item, Option) for item in value.values())):
            tables[name] = value
    order = re.findall(r'declare_options\(\s*self\s*,\s*(\w+)\s*\)', inspect.getsource(module))
    ordered = [name for name in order if name in tables]
    ordered += [name for name in tables if name not in ordered]

    def home(name):
        for candidate in sys.modules.values():
            if getattr(candidate, '__name__', '').startswith('vt_dynamics.nodes.') and \
                    vars(candidate).get(name) is tables[name] and \
                    re.search(rf'^{name}\s*=', inspect.getsource(candidate), re.M):
                return candidate.__name__
        return module.__name__
    return [(name, home(name), tables[name]) for name in ordered]


def node_modules(module_name):
    """Return the node's module and the ``vt_dynamics.nodes`` modules it imports, in turn."""
    seen, todo = [], [module_name]
    while todo:
        name = todo.pop(0)
        if name in seen:
            continue
        seen.append(name)
        tree = ast.parse(inspect.getsource(importlib.import_module(name)))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and \
                    node.module.startswith('vt_dynamics.nodes.') and node.module != name:
                todo.append(node.module)
    return seen


def contract_names_used(module_names):
    """Return the ``contract`` constant names the modules read (``contract.X`` or imported)."""
    used = set()
    for name in module_names:
        tree = ast.parse(inspect.getsource(importlib.import_module(name)))
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and \
                    node.value.id == 'contract':
                used.add(node.attr)
            elif isinstance(node, ast.ImportFrom) and node.module == 'vt_dynamics.contract':
                used.update(alias.name for alias in node.names)
    return used


def _qos_text(info):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    reliability = {ReliabilityPolicy.RELIABLE: 'reliable',
                   ReliabilityPolicy.BEST_EFFORT: 'best effort'}.get(
                       info.qos_profile.reliability, str(info.qos_profile.reliability))
    durability = {DurabilityPolicy.VOLATILE: 'volatile',
                  DurabilityPolicy.TRANSIENT_LOCAL: 'transient local'}.get(
                      info.qos_profile.durability, str(info.qos_profile.durability))
    return f'{reliability}, {durability}'


def graph_of(node):
    """
    Return the node's own entities as the ROS graph lists them.

    Returns
    -------
    dict
        ``(kind, name) -> (type, QoS text)``, kind one of ``pub``, ``sub``, ``srv``, ``cli``.

    """
    name, namespace = node.get_name(), node.get_namespace()
    entities = {}
    for kind, listing, info_of in (
            ('pub', node.get_publisher_names_and_types_by_node,
             node.get_publishers_info_by_topic),
            ('sub', node.get_subscriber_names_and_types_by_node,
             node.get_subscriptions_info_by_topic)):
        for topic, types in listing(name, namespace):
            if topic in STANDARD_TOPICS and kind == 'pub':
                continue
            infos = [info for info in info_of(topic)
                     if info.node_name == name and info.node_namespace == namespace]
            entities[(kind, topic)] = (types[0], _qos_text(infos[0]) if infos else '')
    for kind, listing in (('srv', node.get_service_names_and_types_by_node),
                          ('cli', node.get_client_names_and_types_by_node)):
        for service, types in listing(name, namespace):
            if kind == 'srv' and types[0].startswith(STANDARD_SERVICE_TYPES):
                continue
            entities[(kind, service)] = (types[0], '')
    return entities


def _declared_value(node, name, descriptor):
    """Return a parameter's value, or ``unset (TYPE)`` for one declared without a default."""
    from rclpy.parameter import Parameter
    parameter = node.get_parameter_or(name, None)
    if parameter is None or parameter.type_ == Parameter.Type.NOT_SET:
        return f'unset ({Parameter.Type(descriptor.type).name.lower()})'
    return parameter.value


def inspect_node(module_name, class_name, context):
    """
    Create the node with its defaults, and once per flipped boolean option; read it back.

    Returns
    -------
    tuple
        ``(node name, entities, toggles, parameters)``: entities as :func:`graph_of`;
        toggles ``{(kind, name): 'only with `x:=true`' | 'off with `x:=false`'}``;
        parameters ``[(name, value, ParameterDescriptor)]`` in declaration order.

    """
    from rclpy.parameter import Parameter
    module = importlib.import_module(module_name)
    cls = getattr(module, class_name)

    def create(overrides=()):
        return cls(context=context, parameter_overrides=list(overrides))

    node = create()
    try:
        name = node.get_name()
        entities = graph_of(node)
        names = list(node._parameters)
        descriptors = node.describe_parameters(names)
        parameters = [(item, _declared_value(node, item, descriptor), descriptor)
                      for item, descriptor in zip(names, descriptors)]
    finally:
        node.destroy_node()
    toggles = {}
    for option_name, value, _ in parameters:
        if not isinstance(value, bool) or option_name == 'use_sim_time':
            continue
        flipped = create([Parameter(option_name, value=not value)])
        try:
            other = graph_of(flipped)
        finally:
            flipped.destroy_node()
        for key in other.keys() - entities.keys():
            entities[key] = other[key]
            toggles[key] = f'only with `{option_name}:={str(not value).lower()}`'
        for key in entities.keys() - other.keys():
            toggles.setdefault(key, f'off with `{option_name}:={str(not value).lower()}`')
    return name, entities, toggles, parameters


def _topic_rows(entities, toggles):
    """Group the entities by contract constant: one row per constant (a family on one row)."""
    comments = contract_comments()
    by_topic = {}
    for constant, topics in topic_constants():
        for topic in topics:
            by_topic.setdefault(topic, constant)
    rows, done = [], set()
    order = {'sub': 0, 'pub': 1, 'srv': 2, 'cli': 3}
    for (kind, topic) in sorted(entities, key=lambda key: (order[key[0]], key[1])):
        if (kind, topic) in done:
            continue
        constant = by_topic.get(topic) if kind in ('pub', 'sub') else None
        members = [topic]
        if constant is not None:
            family = dict(topic_constants())[constant]
            members = [member for member in family if (kind, member) in entities]
        done.update((kind, member) for member in members)
        type_name, qos = entities[(kind, topic)]
        if len(members) > 1:
            shown = f'`{members[0]}` .. `{members[-1]}` ({len(members)})'
        else:
            shown = f'`{topic}`'
        meaning = comments.get(constant, '') if constant else ''
        note = toggles.get((kind, topic), '')
        if note:
            meaning = f'{meaning} ({note})' if meaning else note
        rows.append((kind, shown, f'`{type_name}`', qos, meaning))
    return rows


def _range_text(descriptor):
    if descriptor.floating_point_range:
        bounds = descriptor.floating_point_range[0]
        return f'[{bounds.from_value:g}, {bounds.to_value:g}]'
    if descriptor.integer_range:
        bounds = descriptor.integer_range[0]
        return f'[{bounds.from_value}, {bounds.to_value}]'
    return ''


def _value_text(value):
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f'{value:.10g}'
    if isinstance(value, str):
        return f"'{value}'" if value == '' else value
    if isinstance(value, (list, tuple)) or type(value).__name__ == 'array':
        return '[' + ', '.join(_value_text(item) for item in value) + ']'
    return str(value)


def _unit(descriptor):
    constraint = descriptor.additional_constraints or ''
    if constraint.startswith('unit: '):
        return constraint[len('unit: '):]
    # Table 1 parameters: 'symbol [unit]: what it is'.
    match = re.match(r'\S+ \[([^\]]+)\]:', descriptor.description or '')
    return match.group(1) if match else ''


def node_page(module_name, class_name, context):
    """Return the generated Markdown reference of one node."""
    from vt_dynamics import contract
    from vt_dynamics.nodes.ros_parameters import vehicle_parameter_names
    module = importlib.import_module(module_name)
    name, entities, toggles, parameters = inspect_node(module_name, class_name, context)
    lines = [f'<!-- Generated by doc/generate.py from {module_name} and '
             'vt_dynamics/contract.py: do not edit. -->', '',
             '### Topics and services', '',
             f'As the ROS graph lists them for `{name}` started with its defaults in the root '
             'namespace (every name but `/diagnostics` and `/parameter_events` is relative and '
             'follows the namespace). QoS: what the endpoint offers or requests; depth and '
             'history follow the QoS parameters below. The standard parameter services and '
             '`/rosout` are left out.', '',
             '| | name | type | QoS | meaning |', '|---|---|---|---|---|']
    labels = {'pub': 'pub', 'sub': 'sub', 'srv': 'service', 'cli': 'client'}
    for kind, shown, type_name, qos, meaning in _topic_rows(entities, toggles):
        lines.append(f'| {labels[kind]} | {shown} | {type_name} | {qos} | {_cell(meaning)} |')

    tables = option_tables(module)
    vehicle = set(vehicle_parameter_names())
    vehicle_group = ('The vehicle-track parameters of Table 1, declared by '
                     '`vt_dynamics.nodes.ros_parameters`')
    other_group = 'Declared by the node itself or by rclpy'
    grouped = {f'The `{table}` table of `{home}`': [] for table, home, _ in tables}
    grouped.update({vehicle_group: [], other_group: []})
    for parameter, value, descriptor in parameters:
        group = next((f'The `{table}` table of `{home}`' for table, home, options in tables
                      if parameter in options), None)
        if group is None:
            group = vehicle_group if parameter in vehicle else other_group
        grouped[group].append((parameter, value, descriptor))
    lines += ['', '### Parameters', '',
              'Read from the node as declared: its defaults and descriptors (what `ros2 param '
              'describe` shows). *dynamic*: can be set on the running node.', '']
    for group, items in grouped.items():
        if not items:
            continue
        lines += [f'{group}:', '',
                  '| parameter | default | unit | range | | description |',
                  '|---|---|---|---|---|---|']
        for parameter, value, descriptor in items:
            mode = 'read-only' if descriptor.read_only else '*dynamic*'
            lines.append(f'| `{parameter}` | {_cell(_value_text(value))} | '
                         f'{_cell(_unit(descriptor))} | {_range_text(descriptor)} | {mode} | '
                         f'{_cell(descriptor.description)} |')
        lines.append('')

    used = contract_names_used(node_modules(module_name))
    comments = contract_comments()
    keys = [constant for constant in contract_section('Diagnostics')
            if constant in used and isinstance(getattr(contract, constant), str)]
    lines += ['### Diagnostics keys of the contract', '',
              "Keys and status names of `vt_dynamics.contract` that the node's modules "
              f'publish on `{contract.DIAGNOSTICS_TOPIC}` (other programs read these):', '',
              '| key | constant | meaning |', '|---|---|---|']
    for constant in keys:
        lines.append(f'| `{getattr(contract, constant)}` | `contract.{constant}` | '
                     f'{_cell(comments.get(constant, ""))} |')
    return '\n'.join(lines).rstrip() + '\n'


def node_pages():
    """Return ``{path: text}`` of the three node pages (one rclpy context, then shut down)."""
    import rclpy
    from rclpy.context import Context
    from vt_dynamics.ros.domain import allocate_domain_id
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    context = Context()
    rclpy.init(args=['--ros-args', '--log-level', 'warn'], context=context,
               domain_id=allocate_domain_id())
    try:
        return {GENERATED / f'{module.rsplit(".", 1)[1]}.md':
                node_page(module, class_name, context)
                for module, class_name in NODES.items()}
    finally:
        rclpy.shutdown(context=context)


# ----------------------------------------------------------------------------------------
# the command line
# ----------------------------------------------------------------------------------------


def subcommands():
    """Return ``[(name, help, parser)]`` of ``vt-dynamics`` in ``--help`` order."""
    os.environ['COLUMNS'] = str(USAGE_WIDTH)
    from vt_dynamics.cli.main import build_parser
    parser = build_parser()
    action = next(item for item in parser._actions
                  if isinstance(item, argparse._SubParsersAction))
    helps = {choice.dest: choice.help for choice in action._choices_actions}
    return [(name, helps.get(name, ''), sub) for name, sub in action.choices.items()]


def _option_row(parser, action):
    formatter = parser._get_formatter()
    names = ', '.join(action.option_strings) or action.dest
    if action.option_strings and action.nargs != 0:
        names += ' ' + formatter._format_args(action, formatter._get_default_metavar_for_optional(
            action))
    elif not action.option_strings:
        names = formatter._format_args(action, action.dest)
    helped = formatter._expand_help(action) if action.help else ''
    return f'| `{names}` | {_cell(helped)} |'


def cli_page():
    """Return the generated Markdown reference of every ``vt-dynamics`` subcommand."""
    lines = ['<!-- Generated by doc/generate.py from the argparse parsers of vt_dynamics/cli/: '
             'do not edit. -->', '']
    for name, helped, parser in subcommands():
        usage = parser.format_usage().strip()
        usage = re.sub(r'^usage: ', '', usage)
        lines += [f'### `{name}`', '', f'{helped[:1].upper()}{helped[1:]}.', '',
                  '```text', usage, '```', '']
        if parser.description:
            lines += [' '.join(parser.description.split()), '']
        lines += ['| argument | meaning |', '|---|---|']
        for action in parser._actions:
            if isinstance(action, argparse._HelpAction) or action.help == argparse.SUPPRESS:
                continue
            lines.append(_option_row(parser, action))
        lines.append('')
    return '\n'.join(lines).rstrip() + '\n'


def cli_block():
    """Return the README table of the subcommands, one line each."""
    lines = ['| command | what it does |', '|---|---|']
    for name, helped, _ in subcommands():
        lines.append(f'| [`{name}`](doc/cli.md#{name}) | {_cell(helped)} |')
    return '\n'.join(lines)


# ----------------------------------------------------------------------------------------
# the README's validation figures, from doc/validation.md
# ----------------------------------------------------------------------------------------


def validation_block():
    """Return the README's validation figures: the headline rows of doc/validation.md."""
    text = VALIDATION.read_text(encoding='utf-8')
    rows = [line for line in text.splitlines() if line.startswith('| ')]
    wanted = [row for row in rows
              if re.match(r'\| (Delta Q_[1-4] at 250 km/h|best zeta_b, axle 4, (250|300) km/h)',
                          row)]
    table = ['| quantity | paper | this model | difference |', '|---|---|---|---|']
    for row in wanted:
        cells = [cell.strip() for cell in row.strip('|').split('|')]
        table.append('| ' + ' | '.join(cells[:4]) + ' |')
    trends = text.split('## Trends the paper states', 1)[1].strip().split('\n\n', 1)[0]
    verdicts = [line.rstrip(' |').rsplit('|', 1)[1].strip() for line in trends.splitlines()
                if line.startswith('| ') and not line.startswith('| Paper')]
    command = re.search(r'Written by `([^`]+)`', text).group(1)
    table += ['', f'Of the {len(verdicts)} trends the paper states, this model reproduces '
              f'{verdicts.count("yes")}; each with its figures, and every number of Section 4 '
              'with the reason for its difference: [validation](doc/validation.md), which '
              f'`{command}` (`make validation`) writes.']
    return '\n'.join(table)


# ----------------------------------------------------------------------------------------
# writing and checking
# ----------------------------------------------------------------------------------------


def replace_block(text, name, block):
    """Return ``text`` with the block between ``<!-- name -->`` markers replaced."""
    pattern = re.compile(rf'<!-- {re.escape(name)} -->.*?<!-- /{re.escape(name)} -->', re.S)
    if not pattern.search(text):
        raise ValueError(f'no <!-- {name} --> block in the README')
    return pattern.sub(lambda _: f'<!-- {name} -->\n{block.strip()}\n<!-- /{name} -->', text)


def outputs():
    """Return ``{path: text}`` of everything this script writes."""
    files = node_pages()
    files[GENERATED / 'cli.md'] = cli_page()
    readme = README.read_text(encoding='utf-8')
    readme = replace_block(readme, 'cli_commands', cli_block())
    readme = replace_block(readme, 'validation_summary', validation_block())
    files[README] = readme
    return files


def main(argv=None):
    """Write (or with ``--check`` compare) the generated pages; returns the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='write nothing; exit 1 naming each file that is stale')
    args = parser.parse_args(argv)
    stale = []
    for path, text in outputs().items():
        current = path.read_text(encoding='utf-8') if path.exists() else None
        if current == text:
            continue
        stale.append(str(path.relative_to(REPOSITORY)))
        if not args.check:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding='utf-8')
    if args.check and stale:
        print('stale (run `make docs`): ' + ', '.join(stale), file=sys.stderr)
        return 1
    for name in stale:
        print(f'wrote {name}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
