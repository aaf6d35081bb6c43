# rosdoc2 (the tool docs.ros.org uses): `rosdoc2 build --package-path .` builds the guides of
# docs/ and the Python API reference from the docstrings (package.xml exports this file).
type: 'rosdoc2 config'
version: 1

---

settings:
    generate_package_index: true
    # The Python package is the standard layout (./omni_base): sphinx-apidoc finds it.
    always_run_doxygen: false
    always_run_sphinx_apidoc: false

builders:
    # No doxygen builder: the only C is the motor-board firmware, documented in docs/firmware.md.
    - sphinx: {
        name: 'omni_base',
        # docs/ is the Sphinx project: conf.py, index.rst and the Markdown guides.
        sphinx_sourcedir: 'docs/',
        output_dir: ''
    }
