"""The Foxglove view without ROS: the layout names only forwarded fields; no foxglove: one line."""

import json
from pathlib import Path
import re
import subprocess
import sys

from vt_dynamics import contract

ROOT = Path(__file__).resolve().parents[2]


def test_view_without_foxglove_says_which_extra_in_one_line(tmp_path):
    """With foxglove absent, ``view`` prints one line naming the [viewer] extra, exit 1."""
    code = ("import sys; sys.modules['foxglove'] = None\n"  # import foxglove now raises
            'from vt_dynamics.cli.main import main\n'
            "sys.exit(main(['view', '--port', '0']))\n")
    result = subprocess.run([sys.executable, '-c', code], cwd=tmp_path, capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 1, result.stderr
    assert result.stderr.strip().splitlines() == [
        'error: this command needs foxglove, which is not installed: pip install '
        "'vt_dynamics[viewer]'"], result.stderr
    assert list(tmp_path.iterdir()) == []


def test_foxglove_layout_shows_only_what_the_view_forwards():
    from vt_dynamics.ros.foxglove_view import forwarded_topics
    layout = json.loads((ROOT / 'config' / 'foxglove_layout.json').read_text(encoding='utf-8'))
    panels = layout['configById']
    assert sorted(_layout_panels(layout['layout'])) == sorted(panels)
    forwarded = dict(forwarded_topics('/'))
    named = {}
    for panel_id, config in panels.items():
        assert config.get('foxglovePanelTitle'), panel_id
        for path in _message_paths(config):
            # topic.field.field[:].@modifier: topic names have no dots; [..] and @ are FoxQL.
            topic, _, rest = path.partition('.')
            assert topic in forwarded, (panel_id, path)
            fields = [re.sub(r'\[.*?\]', '', part) for part in rest.split('.') if part
                      and not part.startswith('@')]
            leaf = _resolve(forwarded[topic], fields)
            if panel_id.startswith('Plot!'):
                assert leaf in ('double', 'sequence<double>'), (path, leaf)
            named.setdefault(topic, []).append((panel_id, path))
    # Each axle's force plot holds its force and +/- its predicted sigma.
    for index, axle in enumerate(contract.AXLES):
        plot = [path for _, path in named[contract.absolute(contract.FORCE_TOPICS[index])]]
        sigma = contract.absolute(contract.PREDICTED_RMS_TOPICS[index])
        assert {path for panel, path in named[sigma] if panel == f'Plot!force_axle_{axle}'} \
            == {f'{sigma}.wrench.force.z', f'{sigma}.wrench.force.z.@negative'}
        assert plot == [f'{contract.absolute(contract.FORCE_TOPICS[index])}.wrench.force.z']
    # RMS vs prediction, measured vs predicted bands (array index x-axis), diagnostics.
    for topic in contract.RMS_TOPICS + contract.PREDICTED_RMS_TOPICS:
        assert ('Plot!rms', f'{contract.absolute(topic)}.wrench.force.z') in named[
            contract.absolute(topic)]
    assert panels['Plot!bands']['xAxisVal'] == 'index'
    for topic in contract.PSD_BAND_TOPICS + contract.PREDICTED_PSD_BAND_TOPICS:
        assert ('Plot!bands', f'{contract.absolute(topic)}.data[:]') in named[
            contract.absolute(topic)]
    assert {panel for panel, _ in named[contract.DIAGNOSTICS_TOPIC]} == {
        'DiagnosticSummary!diagnostics', 'DiagnosticStatusPanel!diagnostics_detail'}
    # Installed with the package (share/vt_dynamics/config), as the YAML files are.
    assert "glob('config/*.json')" in (ROOT / 'setup.py').read_text(encoding='utf-8')


def _layout_panels(node):
    """Panel ids of a layout tree (a panel id, or a split of two subtrees)."""
    if isinstance(node, str):
        return [node]
    return _layout_panels(node['first']) + _layout_panels(node['second'])


def _message_paths(config):
    """Every message path a panel config names: plot series, x-axis path, topic to render."""
    paths = [series['value'] for series in config.get('paths', [])]
    if config.get('xAxisPath'):
        paths.append(config['xAxisPath']['value'])
    if config.get('topicToRender'):
        paths.append(config['topicToRender'])
    return paths


def _resolve(type_name, fields):
    """Return the ROS type of the last of ``fields`` in ``type_name`` (rclpy's own types)."""
    from vt_dynamics.ros.background import message_class
    for field in fields:
        assert '/' in type_name, (type_name, field)
        types = message_class(type_name).get_fields_and_field_types()
        assert field in types, (type_name, field, sorted(types))
        type_name = types[field]
    return type_name
