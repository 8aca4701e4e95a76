"""Fit the bed closure to the visible Table-4 values and write the shipped calibration.

    python optimise/calibrate.py [--leave-one-out] [--out pdjax/data/calibration.json]

Protocol (docs/MODEL.md §13): three global parameters (contact modulus E_c of the
particle–wall contacts, their restitution e, the pressure scale of the inter-layer
friction), L-BFGS (optax) on the mean squared log10 error over the 30 visible values of
Table 4 through the linearised model, Laplace uncertainty, and optionally a refit
without each of the six visible configurations to predict it (leave-one-out).
"""

import argparse
import sys
import time

import pdjax  # noqa: F401  (float64)
from pdjax import calibration, io


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--leave-one-out", action="store_true", help="also refit without each configuration")
    parser.add_argument("--out", default="pdjax/data/calibration.json", help="where to write the record")
    parser.add_argument("--max-steps", type=int, default=40, help="L-BFGS steps at most (default 40)")
    args = parser.parse_args(argv)
    clock = time.time()

    def say(text):
        print(text, file=sys.stderr, flush=True)

    fit = calibration.calibrate(max_steps=args.max_steps,
                                progress=lambda s, v, t: say(f"step {s:2d}  loss {v:.6f}  {t:.0f} s"))
    say(f"closure {calibration.to_json(fit)['closure']}  std {fit.std()}")
    loo = None
    if args.leave_one_out:
        loo = calibration.leave_one_out(fit, progress=lambda i, n, k: say(f"leave-one-out [{i}/{n}] without {k}"))
    record = calibration.to_json(fit, loo, seconds=round(time.time() - clock, 1))
    io.write_json(args.out, record)
    say(f"score {record['score']}" + (f"  leave-one-out {record['leave_one_out']['score']}" if loo else ""))
    say(f"wrote {args.out} in {time.time() - clock:.0f} s")


if __name__ == "__main__":
    main()
