#!/bin/bash
# T_c, lambda, ramp and null-space sweeps of the Gauss-Newton PID+OC (with gravity ff), 10 s.
ARMS=paper-arm,planar-3dof,panda,ur5,kinova,xarm7
for tc in 0.001 0.002 0.005 0.01 0.02 0.05 0.1 0.2; do
  python scripts/method_measurements.py --arms $ARMS --ctrls gn-g-oc --tc $tc | tail -n +3 | sed "s/^/tc=$tc /"
done > sweep_tc.txt
for lam in 1e-4 1e-3 1e-2 1e-1 1; do
  python scripts/method_measurements.py --arms $ARMS --ctrls gn-g-oc --lam $lam | tail -n +3 | sed "s/^/lam=$lam /"
done > sweep_lam.txt
for tc in 0.005 0.02; do
  python scripts/method_measurements.py --arms $ARMS --ctrls gn-g-oc --tc $tc --noramp | tail -n +3 | sed "s/^/noramp tc=$tc /"
done > sweep_ramp.txt
for plant in nominal realistic; do
  python scripts/method_measurements.py --arms planar-3dof,panda,ur5,kinova,xarm7,talos_arm --ctrls gn-oc,gn-g-oc --nonull --plant $plant | tail -n +3 | sed "s/^/nonull /"
done > sweep_null.txt
