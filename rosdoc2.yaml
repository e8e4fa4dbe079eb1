## rosdoc2 settings (rosdoc2 build --package-path .): the Sphinx project is doc/, its
## conf.py and index.rst; the Python API pages are doc/api/ (autosummary), so the
## sphinx-apidoc pages rosdoc2 adds are left out of the build by doc/conf.py.
type: 'rosdoc2 config'
version: 1

---

settings:
    generate_package_index: true
    python_source: 'vt_dynamics'
    always_run_doxygen: false
    always_run_sphinx_apidoc: false

builders:
    - sphinx: {
        name: 'vt_dynamics',
        sphinx_sourcedir: 'doc',
        output_dir: ''
    }
