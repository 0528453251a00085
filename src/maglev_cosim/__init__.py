"""maglev-cosim: FMI co-simulation of the EMS maglev vehicle.

The package has four wings; each says in its docstring what it may import:

``model``
    The physics and control as plain modules (declarations, parameters, plant,
    contact, sampling, controller, current loop, design rule).  Standard library
    only: this is what the FMUs bundle.
``fmi``
    Packaging the models as FMUs: the generic PythonFMU wrapper, model
    descriptions, the native shim, the builder.  Imports ``model``.
``cosim``
    A generic co-simulation master for SSP systems of FMI 2.0 FMUs (FMU
    instances, SSP reading and checking, the stepping rules, recording, the
    libcosim and ecos engines).  Imports nothing of ``model``, ``fmi`` or ``ems``.
``ems``
    The application: the EMS vehicle as a system (its blocks, wiring, rates and
    SSP writer), the plain closed loop, scenarios and metrics, the command line.
    Imports all of the above.

``errors`` (standard library only) is the one exception hierarchy of the package.
This file imports nothing, so importing one wing never loads another.
"""
