"""
Where the benchmarks write what they measured: ``benchmarks/RESULTS.md``, one section each.

Every section is written whole by its benchmark (date, machine, load before the run, the
command that reproduces it, the figures), between ``<!-- name -->`` markers, so a rerun of
one benchmark replaces its own section and leaves the others. A benchmark may also write a
short block of the README or of a documentation page the same way (:func:`write_block`), so
no figure there is typed by hand.
"""

import datetime
import os
from pathlib import Path
import platform
import re

from vt_dynamics.files import atomic_write

REPOSITORY = Path(__file__).resolve().parents[1]
RESULTS = REPOSITORY / 'benchmarks' / 'RESULTS.md'
README = REPOSITORY / 'README.md'
#: The documentation pages that hold benchmark blocks (doc/, built by ``make docs``).
PERFORMANCE_PAGE = REPOSITORY / 'doc' / 'performance.md'
FLEET_PAGE = REPOSITORY / 'doc' / 'fleet.md'
BAGS_PAGE = REPOSITORY / 'doc' / 'bags.md'
HEADER = ('# Benchmark results\n\n'
          'Each section below is written by the benchmark it names (`make bench` runs them '
          'all); ratios are against a baseline measured in the same run. Do not edit by '
          'hand.\n')


def utc_stamp():
    """Return the present time as ``YYYY-MM-DD HH:MM UTC``."""
    return f'{datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC'


def machine_line(load_before):
    """Return the dated machine description of a run that began at load ``load_before``."""
    return (f'{utc_stamp()}; {os.cpu_count()} cores, {platform.machine()}, '
            f'Python {platform.python_version()}; load average before the run '
            f'{load_before:.2f}')


def write_block(path, name, text):
    """Replace (or append) the block between ``<!-- name -->`` and ``<!-- /name -->``."""
    path = Path(path)
    current = path.read_text(encoding='utf-8') if path.exists() else HEADER
    block = f'<!-- {name} -->\n{text.strip()}\n<!-- /{name} -->'
    pattern = re.compile(rf'<!-- {re.escape(name)} -->.*?<!-- /{re.escape(name)} -->', re.S)
    if pattern.search(current):
        updated = pattern.sub(lambda _: block, current)
    else:
        updated = current.rstrip() + '\n\n' + block + '\n'
    atomic_write(path, updated)


def record(name, title, command, load_before, body):
    """Write the benchmark ``name``'s section of RESULTS.md; return its text."""
    text = (f'## {title}\n\n- run: {machine_line(load_before)}\n- reproduce: `{command}`\n\n'
            f'{body.strip()}\n')
    write_block(RESULTS, name, text)
    return text


def text_block(lines):
    """Return printed output as a Markdown code block."""
    return '```text\n' + '\n'.join(lines).rstrip() + '\n```'


class _Tee:
    """A stdout that also keeps what was written."""

    def __init__(self, stream):
        self.stream, self.parts = stream, []

    def write(self, text):
        self.parts.append(text)
        return self.stream.write(text)

    def flush(self):
        self.stream.flush()

    @property
    def lines(self):
        return ''.join(self.parts).splitlines()


def run_and_record(name, title, main, body=None):
    """
    Run a benchmark's ``main()``, echoing its output; on success record it in RESULTS.md.

    ``body(lines)`` turns the printed lines into the section's Markdown (default: the lines as
    a code block). Returns the exit code of ``main``.
    """
    import sys
    load_before = os.getloadavg()[0]
    tee = _Tee(sys.stdout)
    sys.stdout = tee
    try:
        code = main() or 0
    finally:
        sys.stdout = tee.stream
    if code == 0:
        command = ' '.join(['python', f'benchmarks/{name}.py'] + sys.argv[1:])
        record(name, title, command, load_before,
               (body or text_block)(tee.lines))
        print(f'recorded in {RESULTS.relative_to(REPOSITORY)}')
    return code
