"""Fit the bed closure to the visible Table-4 values and write the shipped calibration.

    python optimise/calibrate.py [--leave-one-out] [--out pdjax/data/calibration.json]

Protocol (docs/MODEL.md §13): three global parameters (contact modulus E_c of the
particle–wall contacts, their restitution e, the pressure scale of the inter-layer
friction), L-BFGS (optax) on the mean squared log10 error over the 30 visible values of
Table 4 through the linearised model, Laplace uncertainty, and optionally a refit
without each of the six visible configurations to predict it (leave-one-out). Same as
``pdjax calibrate``.
"""

import os

# Before equinox is imported: traced range checks become NaN instead of host callbacks,
# which deadlock repeated jitted fits on CPU (docs/MODEL.md §13). Concrete inputs are
# still checked in Python.
os.environ.setdefault("EQX_ON_ERROR", "nan")

import sys  # noqa: E402

from pdjax.app.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main(["calibrate", *sys.argv[1:]]))
