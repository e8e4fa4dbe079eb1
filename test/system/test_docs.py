"""
The documentation stays true: generated pages current, every runnable example run, README short.

- ``doc/generate.py --check``: the node pages (topics, parameters, diagnostics keys, read from
  the nodes and ``contract.py``), the CLI page (argparse) and the README's generated blocks
  equal what the code gives now.
- Every fenced block that follows a ``<!-- runnable -->`` line in the README or a page of
  ``doc/`` runs here: ``sh`` blocks with bash in an empty folder, the package's commands on the
  ``PATH`` (a ``#>`` line is output that must appear), ``python`` blocks with this interpreter;
  ``<!-- runnable: chain -->`` blocks beside a live irregularity source and dynamics node;
  ``<!-- runnable: pytest -->`` blocks as a test file of their own, under pytest with the kit's
  fixtures loaded, as the HIL tutorial tells its reader to.
- The ``docs`` extra of ``setup.py`` and the ``doc_depend`` keys of ``package.xml`` agree.
"""

import os
from pathlib import Path
import re
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest

#: The repository root: the folder of package.xml above this file (wherever test/ puts it).
REPOSITORY = next(path for path in Path(__file__).resolve().parents
                  if (path / 'package.xml').exists())
DOC = REPOSITORY / 'doc'
README = REPOSITORY / 'README.md'
#: ``docs`` extra distribution -> its rosdep key (``doc_depend`` of package.xml).
DOC_ROSDEP_KEYS = {'sphinx': 'python3-sphinx', 'myst-parser': 'python3-myst-parser',
                   'numpydoc': 'python3-numpydoc', 'sphinx-rtd-theme': 'python3-sphinx-rtd-theme'}
#: A runnable mark, then the fenced block right after it.
RUNNABLE = re.compile(r'^<!-- runnable(?:: (?P<needs>\w+))? -->\n```(?P<language>\w+)\n'
                      r'(?P<code>.*?)^```$', re.M | re.S)
MAX_README_LINES = 250


def _sources():
    return [README] + sorted(path for path in DOC.rglob('*.md')
                             if '_build' not in path.parts and not path.is_symlink())


def runnable_blocks():
    """Return ``[(id, language, needs, code)]`` of every marked block of the sources."""
    blocks = []
    for path in _sources():
        text = path.read_text(encoding='utf-8')
        found = list(RUNNABLE.finditer(text))
        assert len(found) == len(re.findall(r'^<!-- runnable', text, re.M)), (
            f'{path}: a mark without a fenced block right after it')
        for index, match in enumerate(found):
            name = f'{path.relative_to(REPOSITORY)}#{index + 1}'
            blocks.append((name, match['language'], match['needs'], match['code']))
    return blocks


BLOCKS = runnable_blocks()


def _environment(extra=None):
    env = dict(os.environ if extra is None else extra)
    env['PATH'] = os.path.dirname(sys.executable) + os.pathsep + env.get('PATH', '')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('MPLBACKEND', 'Agg')
    return env


def test_generated_pages_and_readme_blocks_are_current():
    result = subprocess.run([sys.executable, str(DOC / 'generate.py'), '--check'],
                            cwd=REPOSITORY, env=_environment(), capture_output=True, text=True,
                            timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]


def test_node_pages_come_from_each_node_s_own_option_table():
    """Every node's one OPTIONS table is read; the contract's topics are all named."""
    for node in ('dynamics_node', 'irregularity_source', 'force_monitor', 'track_estimator'):
        text = (DOC / 'generated' / f'{node}.md').read_text(encoding='utf-8')
        assert f'The `OPTIONS` table of `vt_dynamics.nodes.{node}`:' in text, node
        assert (DOC / 'nodes' / f'{node}.md').read_text(encoding='utf-8').count(
            f'generated/{node}.md') == 1
    monitor = (DOC / 'generated' / 'force_monitor.md').read_text(encoding='utf-8')
    assert 'The `RATE_OPTIONS` table of `vt_dynamics.nodes.rate_diagnostics`:' in monitor
    assert 'only with `track_quality:=true`' in monitor
    node = (DOC / 'generated' / 'dynamics_node.md').read_text(encoding='utf-8')
    assert '`/wheel_force/axle_1` .. `/wheel_force/axle_4` (4)' in node
    assert '`std_srvs/srv/Trigger`' in node


def test_readme_is_an_overview():
    text = README.read_text(encoding='utf-8')
    assert len(text.splitlines()) <= MAX_README_LINES
    for command in ('make demo', 'make test'):
        assert re.search(rf'^{command} ', text, re.M), command
    for marker in ('cli_commands', 'validation_summary', 'bench_lossless',
                   'bench_live_capacity'):
        assert f'<!-- {marker} -->' in text and f'<!-- /{marker} -->' in text, marker
    assert 'nan' not in re.findall(r'\b\w+\b', text.lower())
    # Every page it links to exists.
    for link in re.findall(r'\]\((doc/[^)#]+)', text):
        assert (REPOSITORY / link).exists(), link
    assert any(needs == 'chain' and name.startswith('README.md')
               for name, _, needs, _ in BLOCKS), 'the subscriber example is not runnable'


def test_docs_extra_agrees_with_package_xml():
    import ast
    tree = ast.parse((REPOSITORY / 'setup.py').read_text(encoding='utf-8'))
    call = next(node for node in ast.walk(tree) if isinstance(node, ast.Call)
                and getattr(node.func, 'id', '') == 'setup')
    extras = next(ast.literal_eval(keyword.value) for keyword in call.keywords
                  if keyword.arg == 'extras_require')
    names = {re.split(r'[<>=!~\[; ]', item, maxsplit=1)[0].lower() for item in extras['docs']}
    root = ElementTree.parse(REPOSITORY / 'package.xml').getroot()
    doc_depends = {element.text.strip() for element in root.iter('doc_depend')}
    assert {DOC_ROSDEP_KEYS[name] for name in names} == doc_depends
    exported = [element.text for element in root.iter('rosdoc2')]
    assert exported == ['rosdoc2.yaml'] and (REPOSITORY / 'rosdoc2.yaml').exists()


def test_the_examples_are_found():
    languages = {(language, needs) for _, language, needs, _ in BLOCKS}
    assert {('sh', None), ('python', 'chain'), ('python', 'pytest')} <= languages, languages


def _expected_lines(code):
    return [line[2:].strip() for line in code.splitlines() if line.startswith('#> ')]


def _normalised(text):
    return ' '.join(text.split())


@pytest.mark.parametrize('name,language,needs,code',
                         [block for block in BLOCKS if block[2] is None],
                         ids=[block[0] for block in BLOCKS if block[2] is None])
def test_runnable_example(tmp_path, name, language, needs, code):
    command = (['bash', '-e', '-o', 'pipefail', '-c', code] if language == 'sh'
               else [sys.executable, '-c', code])
    result = subprocess.run(command, cwd=tmp_path, env=_environment(), capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, f'{name}: {result.stderr[-3000:]}'
    output = _normalised(result.stdout)
    for line in _expected_lines(code):
        assert _normalised(line) in output, f'{name}: {line!r} not printed'


@pytest.mark.parametrize('name,language,needs,code',
                         [block for block in BLOCKS if block[2] == 'chain'],
                         ids=[block[0] for block in BLOCKS if block[2] == 'chain'])
def test_runnable_example_beside_a_live_chain(tmp_path, start_node, ros_env, name, language,
                                              needs, code):
    assert language == 'python'
    start_node('dynamics_node').wait_for_log('ready', timeout_s=30)
    start_node('irregularity_source', params={'length_m': 3000.0, 'time_scale': 1.0})
    result = subprocess.run([sys.executable, '-c', code], cwd=tmp_path,
                            env=_environment(ros_env), capture_output=True, text=True,
                            timeout=90)
    assert result.returncode == 0, f'{name}: {result.stderr[-3000:]}'
    # One peak per axle, in newtons.
    assert re.fullmatch(r"\{1: '\d+ N', 2: '\d+ N', 3: '\d+ N', 4: '\d+ N'\}\n",
                        result.stdout), result.stdout


@pytest.mark.parametrize('name,language,needs,code',
                         [block for block in BLOCKS if block[2] == 'pytest'],
                         ids=[block[0] for block in BLOCKS if block[2] == 'pytest'])
def test_runnable_test_file(tmp_path, name, language, needs, code):
    assert language == 'python'
    (tmp_path / 'conftest.py').write_text("pytest_plugins = ['vt_dynamics.testing.fixtures']\n",
                                          encoding='utf-8')
    (tmp_path / 'test_example.py').write_text(code, encoding='utf-8')
    result = subprocess.run([sys.executable, '-m', 'pytest', '-q', '-s', '-p', 'no:cacheprovider',
                             'test_example.py'], cwd=tmp_path, env=_environment(),
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f'{name}: {result.stdout[-3000:]}{result.stderr[-2000:]}'
    assert re.search(r'^\d+ passed', result.stdout.splitlines()[-1]), result.stdout[-500:]
