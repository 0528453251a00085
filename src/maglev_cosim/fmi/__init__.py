"""Packaging plain models as FMI 2.0 co-simulation FMUs with PythonFMU.

May import: the standard library, ``maglev_cosim.errors`` and ``maglev_cosim.model``
(its declaration machinery), pythonfmu, and at build time fmpy (for FMI headers).
Knows no block by name: the application hands it entry modules.

- ``slave``: the generic PythonFMU wrapper (bundled into every FMU);
- ``model_description``: modelDescription.xml from a declaration (bundled);
- ``build``: the builder (bundling by import graph, native shim, PythonFMU fixes);
- ``native/fmu_shim.c``: the FMU's binary in front of PythonFMU's library.
"""
