"""Gradient-based design of particle dampers (docs/MODEL.md §15, "Design optimisation").

One interface, two structures: an ``AbstractDesignSpace`` (``space``) maps unconstrained
designs onto feasible ones and evaluates them on the calibrated linearised route;
``BeamSpace`` (``beam_space``: the paper's drilled beam, holes placed and filled) and
``PlateSpace`` (``plate_space``: the paper's plate, per-hole fills) are its implementations.
Objectives (``OBJECTIVES``, or any JAX function of ``Outputs``) and the optimiser driver
(``run``: Adam or L-BFGS, seeded starts, checkpoints, exact resume) serve every space.
"""

from pdjax._validate import PdjaxInputError
from pdjax.tasks.design.beam import BeamDesign, BeamPhysical, BeamSpace, beam_space
from pdjax.tasks.design.driver import load_checkpoint, make_optimiser, make_step, run, save_checkpoint
from pdjax.tasks.design.objectives import (
    OBJECTIVES,
    Outputs,
    damping_per_mass,
    in_band,
    loss_from,
    min_damping,
    peak_accelerance,
    rms_accelerance,
    smooth_min,
)
from pdjax.tasks.design.plate import (
    EXTENT_FLOOR,
    PAPER_DIAMETER,
    PAPER_PACKING,
    REPORTED_MODES,
    PlateDesign,
    PlateModes,
    PlatePhysical,
    PlateSpace,
    plate_space,
)
from pdjax.tasks.design.space import (
    EPS,
    TRACED_MODES,
    AbstractDesignSpace,
    AbstractPhysical,
    as_material,
    budget_scale,
    constraint_row,
    fits,
)

__all__ = ["EPS", "EXTENT_FLOOR", "OBJECTIVES", "PAPER_DIAMETER", "PAPER_PACKING", "REPORTED_MODES", "TRACED_MODES",
           "AbstractDesignSpace", "AbstractPhysical", "BeamDesign", "BeamPhysical", "BeamSpace", "Outputs",
           "PdjaxInputError", "PlateDesign", "PlateModes", "PlatePhysical", "PlateSpace", "as_material",
           "beam_space", "budget_scale", "constraint_row", "damping_per_mass", "fits", "in_band", "load_checkpoint",
           "loss_from", "make_optimiser", "make_step", "min_damping", "peak_accelerance", "plate_space",
           "rms_accelerance", "run", "save_checkpoint", "smooth_min"]
