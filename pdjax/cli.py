"""The ``pdjax`` command line. Errors print one line and exit with status 2."""

import argparse
import json
import sys

PAPER_TABLE4_100 = {  # Table 4, experiment, Θ = 100 %, modes 1–5 (visible rows only)
    0.1: (0.00553, 0.00151, 0.00355, 0.00358, 0.0448),
    0.5: (0.0128, 0.00402, 0.0649, 0.0354, 0.101),
}


def _audit(args):
    import numpy as np

    from pdjax.audit import audit
    from pdjax.beam import paper_beam
    from pdjax.material import TUNGSTEN_CARBIDE
    from pdjax.packing import ParticleBed

    beam = paper_beam()
    rows = []
    for d_mm, zeta_exp in PAPER_TABLE4_100.items():
        bed = ParticleBed(TUNGSTEN_CARBIDE, d_mm * 1e-3, 1.0)
        for label, modulus in (("solid WC-steel E*", None), ("bed E* = 1 GPa", 1e9)):
            r = {k: np.asarray(v) for k, v in audit(beam, bed, zeta_exp, contact_modulus=modulus).items()}
            for k in range(5):
                rows.append({
                    "diameter_mm": d_mm, "contact": label, "mode": k + 1,
                    "frequency_hz": float(r["frequency_hz"][k]), "zeta_measured": zeta_exp[k],
                    "zeta_shear": float(r["zeta_shear"][k]), "zeta_spheres": float(r["zeta_spheres"][k]),
                    "tip_acceleration_g": float(r["tip_acceleration_g"][k]),
                    "sphere_frequency_hz": float(r["sphere_frequency_hz"]),
                })
    if args.json:
        print(json.dumps({"structure": "beam", "packing": 1.0, "rows": rows}, indent=1))
        return
    print("Magnitude audit, paper's beam, tungsten carbide, Theta = 100 %, 10 N RMS random (0-6.4 kHz)")
    print(f"{'d mm':>5} {'contact':>18} {'mode':>4} {'f Hz':>8} {'zeta exp':>9} {'shear':>9} "
          f"{'spheres':>9} {'exp/shear':>9} {'tip a/g':>7}")
    for r in rows:
        print(f"{r['diameter_mm']:>5} {r['contact']:>18} {r['mode']:>4} {r['frequency_hz']:8.1f} "
              f"{r['zeta_measured']:9.5f} {r['zeta_shear']:9.5f} {r['zeta_spheres']:9.5f} "
              f"{r['zeta_measured'] / r['zeta_shear']:9.1f} {r['tip_acceleration_g']:7.1f}")
    print("shear: eq. (9) as an energy with gravity pressure; spheres: linearised equivalent-sphere "
          "absorbers (docs/MODEL.md, 'Magnitude audit').")


def build_parser():
    parser = argparse.ArgumentParser(prog="pdjax", description="Differentiable particle-damping models.")
    parser.add_argument("--version", action="version", version="pdjax 0.1.0")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("audit", help="magnitude audit of each damping mechanism on the paper's beam")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(func=_audit)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        args.func(args)
    except Exception as exc:  # one line, no traceback
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"pdjax {args.command}: error: {message}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
