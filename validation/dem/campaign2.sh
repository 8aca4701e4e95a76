#!/bin/sh
# Follow-up to campaign.sh: the modulus sensitivity extended towards solid WC (200 GPa:
# dt 6x smaller than at 5 GPa), at Γ = 10 on the poured-full bed (about 10 min).
set -e
run="python validation/dem/run_dem.py"
export PYTHONPATH=.
$run vibrate 0.5 1.0 4425 10 --modulus 2e11
$run vibrate 0.5 1.0 1792 10 --modulus 2e11
$run collect
