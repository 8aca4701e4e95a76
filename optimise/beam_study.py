"""Design optimisation of the particle dampers in the paper's beam (issue 6).

    python optimise/beam_study.py [--config optimise/beam.toml] [--out out/optimise] [--resume]

Same as ``pdjax optimise``; the study itself is ``pdjax.app.study.run_study`` (docs/MODEL.md,
"Design optimisation").
"""

import sys

from pdjax.app.cli import main

if __name__ == "__main__":
    argv = sys.argv[1:]
    if "--config" not in argv:
        argv = ["--config", "optimise/beam.toml", *argv]
    sys.exit(main(["optimise", *argv]))
