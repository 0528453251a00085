"""PythonFMU entry point of the Plant FMU: declarations and physics live in the library.

build_fmus.py bundles what this imports under a name private to this FMU and
rewrites the imports below to it.
"""

from maglev_cosim.fmi.slave import BlockSlave
from maglev_cosim.model.plant import Plant as PlantModel
from maglev_cosim.model.plant_interface import PLANT


class Plant(BlockSlave):
    interface = PLANT
    model_class = PlantModel
