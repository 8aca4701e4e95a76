#!/bin/sh
# Follow-up to campaign2.sh (about 2 h on one core): WC at its real modulus, 600 GPa (time step
# 11x smaller than at 5 GPa), from the seated bed (Γ = 0.5) to the lifted one (Γ = 30), on the
# 0.5 mm beds at Θ = 1 and 0.5 at the paper's modes 1, 3 and 5 (332, 1792, 4425 Hz), and the
# 5 GPa points the comparison lacks (Γ = 0.5). `collect` merges them into the shipped data.
set -e
run="python validation/dem/run_dem.py"
export PYTHONPATH=.
$run settle 0.5 1.0
$run settle 0.5 0.5 0.579
for th in 1.0 0.5; do
  for f in 1792 4425; do $run vibrate 0.5 $th $f 0.5; done
  for f in 1792 4425; do for g in 0.5 1 3 10 30; do $run vibrate 0.5 $th $f $g --modulus 6e11; done; done
  $run collect
done
for th in 1.0 0.5; do for g in 0.5 3 10; do $run vibrate 0.5 $th 332 $g --modulus 6e11; done; done
$run collect
