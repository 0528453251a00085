"""The EMS vehicle's physics and control as plain models.

May import: the standard library and ``maglev_cosim.errors`` only.  Everything here
is bundled into the FMUs (each FMU bundles what its entry module imports), so
it must run in any Python host without third-party packages.

- ``declaration``: variables and block interfaces (the one source of names, units,
  causality, ranges, start values, dependencies);
- ``plant_interface``, ``controller_interface``, ``current_loop_interface``: the
  three blocks' declarations;
- ``params``: the reference parameter set and its sample rates;
- ``magnet``: force law, inductance, equilibrium currents;
- ``contact``: the skids and the catcher (rigid one-sided stops);
- ``plant``: the vehicle (rigid body, coils, RK4);
- ``sampling``, ``controller``, ``current_loop``: the sampled blocks;
- ``design``: the loop-shaping rule that gives the controller's default gains.
"""
