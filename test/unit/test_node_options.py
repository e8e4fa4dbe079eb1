"""
The nodes declare their options one way.

One ``OPTIONS`` table of :class:`Option` per node module, read through
:meth:`OptionReader.option`, range checks from the Option (no rclpy context: the tables and
the checks are plain data and functions).
"""

import importlib
import inspect
import math
import re

import pytest

from vt_dynamics.nodes.options import CHECKS, Option, OptionReader

NODE_MODULES = ('dynamics_node', 'force_monitor', 'irregularity_source', 'track_estimator')


@pytest.mark.parametrize('name', NODE_MODULES)
def test_every_node_has_one_options_table_and_reads_it_one_way(name):
    module = importlib.import_module(f'vt_dynamics.nodes.{name}')
    assert module.OPTIONS and all(isinstance(item, Option) for item in module.OPTIONS.values())
    tables = [key for key, value in vars(module).items()
              if isinstance(value, dict) and value
              and all(isinstance(item, Option) for item in value.values())]
    source = inspect.getsource(module)
    # Its own table is OPTIONS (the others are imported: RATE_OPTIONS, GUARD_OPTIONS).
    assert [t for t in tables if re.search(rf'^{t}\s*=', source, re.M)] == ['OPTIONS'], tables
    assert 'declare_options(self, OPTIONS)' in source
    node_class = next(value for value in vars(module).values() if inspect.isclass(value)
                      and value.__module__ == module.__name__ and 'Node' in [
                          base.__name__ for base in value.__mro__])
    assert issubclass(node_class, OptionReader)
    # No accessor of its own beside option() (there were _option, value and _value).
    assert not re.search(r'^\s+def (_option|value|_value)\(self, name\)', source, re.M)
    # Every check an option names exists.
    assert all(item.check is None or item.check in CHECKS for item in module.OPTIONS.values())


@pytest.mark.parametrize('option, value, message', [
    (Option(1.0, 'a period [s]', unit='s', check='positive'), 0.0,
     r'^p = 0\.0 must be a positive finite number \[s\]$'),
    (Option(1.0, 'a pace', check='positive'), math.inf, r'^p = inf must be a positive finite '
     r'number$'),
    (Option(-1.0, 'a stamp [s]', unit='s', check='finite'), math.nan,
     r'^p = nan must be finite \[s\]$'),
    (Option(0, 'a count', check='count'), -1, r'^p = -1 must be an integer >= 0$'),
])
def test_an_option_check_refuses_in_one_line_naming_the_option(option, value, message):
    with pytest.raises(ValueError, match=message):
        option.checked('p', value)
    assert option.checked('p', option.default) == option.default


def test_the_checked_options_are_those_the_nodes_checked_by_hand_before():
    from vt_dynamics.nodes import dynamics_node, force_monitor, irregularity_source
    from vt_dynamics.nodes import track_estimator
    checked = {module.__name__.rpartition('.')[2]: {
        name for name, item in module.OPTIONS.items() if item.check}
        for module in (dynamics_node, force_monitor, irregularity_source, track_estimator)}
    assert checked == {
        'dynamics_node': {'diagnostics_period_s'},
        'force_monitor': {'publish_hz', 'spectrum_period_s', 'speed_band_mps',
                          'diagnostics_period_s'},
        'irregularity_source': {'time_scale', 'wait_for_subscribers', 'stamp_origin_s'},
        'track_estimator': {'diagnostics_period_s'},
    }
