#!/bin/sh
# Follow-up to campaign.sh (about 15 min): (1) the modulus sensitivity extended towards
# solid WC (200 GPa: time step 6x smaller than at 5 GPa) at Γ = 10 (and 1 at 1792 Hz) on the poured-full bed;
# (2) which contact mechanism dissipates: the same runs without friction (μ = 0.01) and
# with nearly elastic normal contacts (e = 0.95).
set -e
run="python validation/dem/run_dem.py"
export PYTHONPATH=.
$run vibrate 0.5 1.0 4425 10 --modulus 2e11
$run vibrate 0.5 1.0 1792 10 --modulus 2e11
$run vibrate 0.5 1.0 1792 1 --modulus 2e11
# below lift-off: is the loss still linear in A?
$run vibrate 0.5 1.0 1792 0.3
$run vibrate 0.5 1.0 4425 0.3
for f in 1792 4425; do
  $run vibrate 0.5 1.0 $f 10 --friction 0.01
  $run vibrate 0.5 1.0 $f 10 --restitution 0.95
done
$run collect
