"""Run one sequence of FMI calls against an FMU (for test_fuzz.py, in a process of its own).

  python fuzz_driver.py FMU.fmu CALLS.json

Every call's status is caught (FMPy raises on error); after every call that returned
fmi2OK or fmi2Warning, once initialized, all Real outputs are read, and a non-finite
value read with fmi2OK is reported as a line starting "NONFINITE".  The process ends
with "done" when nothing crashed it.
"""

import json
import math
import sys

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave


def main() -> int:
    path, calls = sys.argv[1], json.load(open(sys.argv[2]))
    md = read_model_description(path)
    unzip = extract(path)
    vr = {v.name: v for v in md.modelVariables}
    outs = [v.valueReference for v in md.modelVariables
            if v.causality == "output" and v.type == "Real"]
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fuzz")
    slave.instantiate()
    initialized, states = False, []
    for call in calls:
        op, args = call[0], call[1:]
        try:
            if op == "set":
                v = vr[args[0]]
                if v.type == "Real":
                    slave.setReal([v.valueReference], [args[1]])
                else:
                    slave.setInteger([v.valueReference], [int(args[1])])
            elif op == "setup":
                slave.setupExperiment(startTime=args[0])
            elif op == "enter":
                slave.enterInitializationMode()
            elif op == "exit":
                slave.exitInitializationMode()
                initialized = True
            elif op == "step":
                slave.doStep(args[0], args[1])
            elif op == "reset":
                slave.reset()
                initialized = False
            elif op == "get_state":
                states.append(slave.getFMUstate())
            elif op == "set_state" and states:
                slave.setFMUstate(states[-1])
            elif op == "serialize" and states:
                states.append(slave.deSerializeFMUstate(slave.serializeFMUstate(states[-1])))
            elif op == "terminate":
                slave.terminate()
            ok = True
        except FMICallException:
            ok = False
        if ok and initialized and outs:
            try:
                values = slave.getReal(outs)
            except FMICallException:
                continue
            bad = [x for x in values if not math.isfinite(x)]
            if bad:
                print("NONFINITE", call, bad)
    slave.fmi2FreeInstance(slave.component)
    print("done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
