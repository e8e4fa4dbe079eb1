"""
Sphinx configuration of the vt_dynamics documentation.

Built two ways, the same pages: ``make docs`` (Sphinx, warnings as errors) and
``rosdoc2 build --package-path .`` (the ROS 2 documentation tool, which finds this file as
``doc/conf.py``, executes it from its own wrapping ``conf.py`` and adds its settings on top).
"""

import os
import re

project = 'vt_dynamics'
author = 'vt_dynamics developers'
copyright = '2026, vt_dynamics developers'  # noqa: A001 (the name Sphinx reads)
release = '0.1.0'
version = '0.1'

extensions = [
    'myst_parser',
    'numpydoc',
    'sphinx.ext.autodoc',
    'sphinx.ext.autosummary',
]
source_suffix = {'.rst': 'restructuredtext', '.md': 'markdown'}
root_doc = 'index'
myst_heading_anchors = 4
myst_enable_extensions = ['colon_fence']
# Reference fragments that doc/generate.py writes: included by the pages, not pages.
exclude_patterns = ['_build', 'generated', 'Thumbs.db', '.DS_Store']
# rosdoc2 copies this folder into its own project and adds pages of its own beside ours:
# the sphinx-apidoc modules (doc/api/ documents the same modules), a second copy of doc/
# (user_docs) and the package's standard documents. They are left out of the build.
if os.path.exists(os.path.join(os.path.dirname(os.path.abspath(__file__)), 'modules.rst')):
    exclude_patterns += ['modules.rst', 'vt_dynamics.rst', 'vt_dynamics.*.rst', 'user_docs',
                         'user_docs*.rst', 'standard_docs', 'standards.rst',
                         '__readme_include.rst']

autosummary_generate = True
autodoc_default_options = {'members': True, 'show-inheritance': False}
autodoc_member_order = 'bysource'
numpydoc_show_class_members = False
numpydoc_validation_checks = set()
numpydoc_xref_param_type = False

html_theme = 'sphinx_rtd_theme'
html_title = 'vt_dynamics'

_ABSOLUTE_VALUE = re.compile(r'(?<![`\\|\w])\|(\S(?:[^|`\n]*?\S)?)\|(?![`|_\w])')


def _plain_absolute_values(app, what, name, obj, options, lines):
    """Show ``|x|`` of a docstring as written: an absolute value, not a substitution."""
    lines[:] = [_ABSOLUTE_VALUE.sub(r'\\|\1\\|', line) for line in lines]


def setup(app):
    """Connect the docstring filter."""
    app.connect('autodoc-process-docstring', _plain_absolute_values)
