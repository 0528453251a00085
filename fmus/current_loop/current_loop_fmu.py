"""PythonFMU entry point of the CurrentLoop FMU: declarations and control law live in the
library.

build_fmus.py bundles what this imports under a name private to this FMU and
rewrites the imports below to it.
"""

from maglev_cosim.fmi.slave import BlockSlave
from maglev_cosim.model.current_loop import CurrentLoop as CurrentLoopModel
from maglev_cosim.model.current_loop_interface import CURRENT_LOOP


class CurrentLoop(BlockSlave):
    interface = CURRENT_LOOP
    model_class = CurrentLoopModel
