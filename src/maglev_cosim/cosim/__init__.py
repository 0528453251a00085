"""A generic multi-rate co-simulation master for SSP systems of FMI 2.0 FMUs.

May import: the standard library, numpy, FMPy (and, in their child processes,
libcosimpy and ecospy), ``maglev_cosim.errors``, ``maglev_cosim.archive`` and its own
modules.  Never ``maglev_cosim.model``, ``.fmi`` or ``.ems``: it knows no vehicle (a test checks).

- ``fmu``: FMU instances on FMPy, addressed by name, one error path (FmuError);
- ``ssp``: reading and checking SSP 1.0 systems, and the XML helpers to write one;
- ``materialize``: a system with overrides written out for file-only engines;
- ``settings``: the one validator of run settings (steps, stop time, intervals);
- ``checks``: does an FMU fit a component's connectors and bindings;
- ``ports``: the stepping loop's prepared FMI calls and buffers;
- ``master``: `Simulation`, one stepping function per transfer rule (the reference);
- ``compiled``: the same stepping in C (``native/loop.c``, compiled on first use);
- ``result``: recorded data and CSV;
- ``signals``: input signals and time events a run applies;
- ``engines``, ``third_party``: the same run in libcosim or ecos, and the package
  ``maglev-cosim export`` writes;
- ``libcosim_scenario``: events as libcosim's scenario file, and loading one.
"""
