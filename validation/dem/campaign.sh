#!/bin/sh
# The whole DEM campaign, one LIGGGHTS job at a time (about 35 min on one core).
# Run from the repository root: sh validation/dem/campaign.sh
set -e
run="python validation/dem/run_dem.py"
export PYTHONPATH=.
# 1. 0.5 mm, full and 90 % beds, both modes, four levels
$run settle 0.5 1.0
$run settle 0.5 0.9 0.579
for th in 1.0 0.9; do for f in 1792 4425; do for g in 1 3 10 30; do $run vibrate 0.5 $th $f $g; done; done; done
# 2. sensitivity to the reduced modulus (4x stiffer, half the time step)
for th in 1.0 0.9; do $run vibrate 0.5 $th 1792 10 --modulus 2e10; $run vibrate 0.5 $th 4425 10 --modulus 2e10; done
# 3. half-full bed
$run settle 0.5 0.5 0.579
for f in 1792 4425; do for g in 1 3 10 30; do $run vibrate 0.5 0.5 $f $g; done; done
# 4. 0.3 mm, full bed, two levels
$run settle 0.3 1.0
for f in 1792 4425; do for g in 3 30; do $run vibrate 0.3 1.0 $f $g; done; done
$run collect
