"""
Functions to one idea (issue 20.5), checked on the source of every module of the package.

A function's body, its docstring not counted, is at most :data:`MAX_LINES` lines, and it takes
at most :data:`MAX_PARAMETERS` parameters (``self`` and ``cls`` not counted; positional,
keyword-only, ``*args`` and ``**kwargs`` counted). Parameters that belong together go in a
dataclass. This replaces the withdrawn 500-line module rule: split by concept, not by count.
"""

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[2] / 'vt_dynamics'
MAX_LINES = 60
MAX_PARAMETERS = 7


def _is_docstring(statement):
    return (isinstance(statement, ast.Expr) and isinstance(statement.value, ast.Constant)
            and isinstance(statement.value.value, str))


def body_lines(function):
    """Return the lines a function's body spans, its docstring not counted."""
    body = function.body
    if len(body) > 1 and _is_docstring(body[0]):
        body = body[1:]
    elif _is_docstring(body[0]):
        return 0
    return body[-1].end_lineno - body[0].lineno + 1


def parameter_count(function):
    """Return the parameters a function takes, ``self`` and ``cls`` not counted."""
    arguments = function.args
    names = [a.arg for a in arguments.posonlyargs + arguments.args + arguments.kwonlyargs]
    names += [a.arg for a in (arguments.vararg, arguments.kwarg) if a is not None]
    return len([name for name in names if name not in ('self', 'cls')])


def functions(path):
    """Yield (qualified name, function node) of every function of a module, nested ones too."""
    def walk(node, prefix):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield prefix + child.name, child
                yield from walk(child, f'{prefix}{child.name}.')
            elif isinstance(child, ast.ClassDef):
                yield from walk(child, f'{prefix}{child.name}.')
            else:
                yield from walk(child, prefix)
    yield from walk(ast.parse(path.read_text(encoding='utf-8')), '')


def offenders(package=PACKAGE):
    """Return ``path:function lines params`` of every function over either limit."""
    found = []
    for path in sorted(package.rglob('*.py')):
        for name, function in functions(path):
            lines, params = body_lines(function), parameter_count(function)
            if lines > MAX_LINES or params > MAX_PARAMETERS:
                found.append(f'{path.relative_to(package)}:{name} {lines} {params}')
    return found


def test_every_function_is_short_and_takes_few_parameters():
    found = offenders()
    assert not found, (f'functions over {MAX_LINES} body lines or {MAX_PARAMETERS} parameters '
                       '(path:function lines params):\n' + '\n'.join(found))


def test_the_measures_count_what_they_say(tmp_path):
    source = ('def short(a, b, *args, c, **kwargs):\n'
              '    """Docstring\n\n    on three lines."""\n'
              '    x = 1\n'
              '    return x\n'
              'class C:\n'
              '    def method(self, a, b, c, d, e, f, g, h):\n'
              '        """One line."""\n'
              + ''.join(f'        y{i} = {i}\n' for i in range(61)))
    (tmp_path / 'sample.py').write_text(source)
    tree = dict(functions(tmp_path / 'sample.py'))
    assert body_lines(tree['short']) == 2 and parameter_count(tree['short']) == 5
    assert body_lines(tree['C.method']) == 61 and parameter_count(tree['C.method']) == 8
    assert offenders(tmp_path) == ['sample.py:C.method 61 8']
