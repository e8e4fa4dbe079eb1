"""The demo without running it: the launch file and the argument checks of ``vt-dynamics demo``."""

import ast
from pathlib import Path
import py_compile
import subprocess


from vt_dynamics.ros.processes import console_script

ROOT = Path(__file__).resolve().parents[2]


def test_launch_file_compiles_and_starts_the_three_nodes():
    path = ROOT / 'launch' / 'vt_dynamics.launch.py'
    py_compile.compile(str(path), doraise=True)
    tree = ast.parse(path.read_text())
    names = {node.name for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)}
    assert 'generate_launch_description' in names
    # The nodes come from the chain plan (test_namespaces checks the plan and the arguments).
    from vt_dynamics.ros.launch_plan import EXECUTABLES
    assert EXECUTABLES == ('irregularity_source', 'dynamics_node', 'force_monitor')
    assert 'chain_plan' in {node.func.id for node in ast.walk(tree)
                            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)}


def test_demo_rejects_bad_arguments(tmp_path):
    completed = subprocess.run(
        [console_script('vt-dynamics'), 'demo', '--speed-kmh', '-5',
         '--out', str(tmp_path)], capture_output=True, text=True, timeout=30)
    assert completed.returncode == 1
    assert completed.stderr.startswith('error: --speed-kmh')


def test_demo_secure_needs_a_secure_folder(tmp_path):
    for extra, message in (([], 'is not a secure folder'), (['--estimate'], 'does not go with')):
        completed = subprocess.run(
            [console_script('vt-dynamics'), 'demo', '--secure', str(tmp_path / 'none'), *extra,
             '--out', str(tmp_path / 'out')], capture_output=True, text=True, timeout=30)
        assert completed.returncode == 1, completed.stdout
        assert completed.stderr.count('\n') == 1 and message in completed.stderr, \
            completed.stderr
        # Nothing started: no node log was written.
        assert not list((tmp_path / 'out').glob('logs/*.log'))
