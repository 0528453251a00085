#!/usr/bin/env bash
# The paper's controller (Controller.structure = 0) against the two-degree-of-freedom
# one (1) over the payload and the centre of gravity: the lift scenario (11 mm to
# 5 mm) with the levitated mass Plant.M from 200 kg (empty) to 260 kg (60 kg payload)
# and the centre of gravity Plant.x_cg from -50 mm to +50 mm, a 7 x 5 grid for each
# structure (70 runs of 1.5 s).  The controllers keep their design values
# (Controller.M_model = 200 kg): what the sweep shows is how each copes with a vehicle
# heavier and less balanced than it was designed for.
#
# Writes DIR/runs.csv, DIR/pass_map.png (a pass/fail map over mass and centre of
# gravity, one panel per structure) and DIR/summary.txt (pass rate, worst cases and
# the command that reproduces each).  Extra arguments go to the sweep:
#
#   examples/sweep_payload_cg.sh [DIR] [--workers N | --scheduler tcp://HOST:PORT] [--resume]
#
# (A payload put down on the running vehicle is an event of the payload-drop scenario
# instead, on the input Plant.m_load.)
set -euo pipefail
cd "$(dirname "$0")/.."
out=out/sweep_payload_cg
if [[ $# -gt 0 && $1 != -* ]]; then
    out=$1
    shift
fi
if [[ -n ${PYTHON:-} ]]; then
    py=$PYTHON
elif [[ -x .venv/bin/python ]]; then
    py=.venv/bin/python
else
    py=python3
fi
[[ -f build/EMSVehicle.ssp ]] || "$py" build_fmus.py
# `maglev-cosim sweep` where the command line has it, else the module itself
if "$py" -m maglev_cosim.ems.cli sweep --help >/dev/null 2>&1; then
    sweep=("$py" -m maglev_cosim.ems.cli sweep)
else
    sweep=("$py" -m maglev_cosim.ems.sweep)
fi
exec "${sweep[@]}" lift \
    --vary Plant.M=200:260:7 \
    --vary Plant.x_cg=-0.05:0.05:5 \
    --vary Controller.structure=0:1:2 \
    --out "$out" "$@"
