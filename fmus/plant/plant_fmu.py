"""PythonFMU entry point of the Plant FMU: declarations and physics live in the library.

build_fmus.py bundles the library under a name private to this FMU and rewrites
the imports below to it.
"""

from maglev_cosim.fmi_slave import BlockSlave
from maglev_cosim.interface import PLANT
from maglev_cosim.plant import Plant as PlantModel


class Plant(BlockSlave):
    interface = PLANT
    model_class = PlantModel
