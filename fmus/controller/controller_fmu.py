"""PythonFMU entry point of the Controller FMU: declarations and control law live in the
library.

build_fmus.py bundles what this imports under a name private to this FMU and
rewrites the imports below to it.
"""

from maglev_cosim.fmi.slave import BlockSlave
from maglev_cosim.model.controller import Controller as ControllerModel
from maglev_cosim.model.controller_interface import CONTROLLER


class Controller(BlockSlave):
    interface = CONTROLLER
    model_class = ControllerModel
