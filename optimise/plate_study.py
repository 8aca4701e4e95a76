"""Design optimisation of the particle dampers in the paper's plate (issue 6).

    python optimise/plate_study.py [--config optimise/plate.toml] [--out out/optimise-plate] [--resume]

Same as ``pdjax optimise --config optimise/plate.toml``; the study itself is
``pdjax.app.study.run_study`` (the one runner of the beam and plate studies; docs/MODEL.md
§15, "Plate").
"""

import sys

from pdjax.app.cli import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--config" not in argv:
        argv = ["--config", "optimise/plate.toml", *argv]
    if "--out" not in argv:
        argv = [*argv, "--out", "out/optimise-plate"]
    sys.exit(main(["optimise", *argv]))
