"""The reference paper in one place: "Particle damping for passive vibration suppression:
numerical modelling and experimental investigation" — its measurements (Tables 1–4,
``tables``), its test specimens, test points and the plate's two arrangements
(``specimens``). Every departure from the paper is recorded in docs/MODEL.md with its
evidence.
"""

from pdjax.paper.specimens import (
    ARRANGEMENTS,
    BEAM_SETUP,
    EMPTY_BEAM_DAMPING,
    PARTIAL_FRACTION,
    PARTIAL_FRACTION_PRINTED,
    PLATE_SETUP,
    POINT_2,
    POINT_4,
    PROTOCOLS,
    SOLID_BEAM_FREQUENCIES_HZ,
    SPECIMENS,
    arrangement,
    arrangement_system,
    paper_beam,
    paper_plate,
    specimen,
    specimen_system,
)
from pdjax.paper.tables import DIAMETERS_MM, KEYS, PACKINGS, configurations, load, log_error, score, table4

__all__ = ["ARRANGEMENTS", "BEAM_SETUP", "DIAMETERS_MM", "EMPTY_BEAM_DAMPING", "KEYS", "PACKINGS",
           "PARTIAL_FRACTION", "PARTIAL_FRACTION_PRINTED", "PLATE_SETUP", "POINT_2", "POINT_4", "PROTOCOLS",
           "SOLID_BEAM_FREQUENCIES_HZ", "SPECIMENS", "arrangement", "arrangement_system", "configurations", "load",
           "log_error",
           "paper_beam", "paper_plate", "score", "specimen", "specimen_system", "table4"]
