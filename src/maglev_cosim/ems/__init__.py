"""The application: the EMS vehicle as a co-simulation system, and what users run.

May import everything: ``maglev_cosim.model``, ``.fmi``, ``.cosim``, numpy, scipy,
matplotlib, dask.distributed (sweeps), python-control (checks only).

- ``system``: the system's blocks, FMU sources, wiring, rates, parameter sets and
  the plant facts a block keeps its own model of;
- ``ssp_writer``: ``ssp/`` and the packed ``.ssp`` from the declarations;
- ``build``: the three FMUs from ``fmus/<block>/``;
- ``closed_loop``: the plain blocks in a loop without FMI (the reference);
- ``reference``: the per-block reference results (``fmus/<block>/<Block>_ref.csv``);
- ``analysis``: margins and disturbance responses of the design, with scipy;
- ``scenario``: scenario files (``scenarios/*.toml``): loading, checking, running;
- ``metrics``: what a run measured, from its recorded columns, and limit checks;
- ``lift``: the columns every run records and the summary of a lift;
- ``plots``: Figure 6 and plots of any column;
- ``design_report``: ``maglev-cosim design``, exact sampled-data margins and gains.ssv;
- ``swap``: ``check``, ``swap`` and ``plot``, MAT files;
- ``sweep``: ``maglev-cosim sweep`` on Dask;
- ``cli``: ``maglev-cosim``.
"""
