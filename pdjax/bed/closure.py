"""The bed's closure: the three parameters the reduced bed model cannot derive (docs/MODEL.md §13).

* ``contact_modulus`` E_c (Pa): modulus of the particle–wall Hertz contacts that carry
  each equivalent sphere (``impact.wall_contact_count``);
* ``restitution`` e of those contacts;
* ``pressure_scale``: factor on the gravity (Janssen) pressure between particle layers,
  i.e. on the Coulomb shear force.

``load()`` gives the shipped calibrated values (``pdjax/data/calibration.json``, fitted by
``pdjax.tasks.calibration``); ``PHYSICAL_CLOSURE`` the physical ones.
"""

import functools
import json
from importlib import resources

import equinox as eqx
import jax
import jax.numpy as jnp

from pdjax._validate import check_range

NAMES = ("contact_modulus", "restitution", "pressure_scale")
UNITS = {"contact_modulus": "Pa", "restitution": "", "pressure_scale": ""}
#: The bed's physical (uncalibrated) closure: e, E_c (None: Hertz value of the materials), scale.
PHYSICAL_CLOSURE = (0.6, None, 1.0)


class Closure(eqx.Module):
    """The calibrated parameters of the bed (array leaves, differentiable)."""

    contact_modulus: jax.Array  # Pa
    restitution: jax.Array
    pressure_scale: jax.Array

    def parameters(self):
        """The closure as keyword arguments of ``pdjax.model.system.modal_system``."""
        return {"restitution": self.restitution, "contact_modulus": self.contact_modulus,
                "pressure_scale": self.pressure_scale}


def load(path=None) -> Closure:
    """The shipped (or ``path``'s) calibrated closure."""
    values = record(path)["closure"]
    return Closure(*(jnp.asarray(values[n], jnp.float64) for n in NAMES))


def record(path=None):
    """The whole calibration record (closure, uncertainty, scores, leave-one-out)."""
    if path is not None:
        with open(path) as f:
            return json.load(f)
    return json.loads(_shipped_text())


@functools.cache
def _shipped_text():
    return resources.files("pdjax").joinpath("data/calibration.json").read_text()


def closure_defaults(restitution, contact_modulus, pressure_scale, calibrated=True):
    """Fill the closure parameters left ``None``: from the shipped calibration (``load()``)
    or, with ``calibrated=False``, from ``PHYSICAL_CLOSURE``."""
    given = (restitution, contact_modulus, pressure_scale)
    if calibrated:
        closure = load()
        defaults = (closure.restitution, closure.contact_modulus, closure.pressure_scale)
    else:
        defaults = PHYSICAL_CLOSURE
    return tuple(d if g is None else g for g, d in zip(given, defaults))


class GranularClosure(eqx.Module):
    """The regime-spanning closure of ``pdjax.bed.granular`` (docs/MODEL.md §18): the bed seated
    as acoustic columns on its wall contacts, or lifted as a mass behind its impacts' dashpot.
    Four global parameters, each with a range fixed from physics before any fit (``GRANULAR``); the
    lifted bed's κ comes from the DEM reference (``granular.LIFT_COEFFICIENT``), not a fit."""

    softness: jax.Array  # c / c_Hertz–Mindlin
    micro_slip: jax.Array  # η: the seated bed's loss factor per g of its RMS acceleration
    cohesion: jax.Array  # tensile strength of a 0.1 mm bed, Pa
    wall_softness: jax.Array  # particle–wall contact modulus / smooth Hertz

    def __init__(self, softness, micro_slip, cohesion, wall_softness=1.0):
        for name, value in (("softness", softness), ("micro_slip", micro_slip), ("cohesion", cohesion),
                            ("wall_softness", wall_softness)):
            lo, hi = GRANULAR[name]["lower"], GRANULAR[name]["upper"]
            setattr(self, name, check_range(jnp.asarray(value, jnp.float64), name, lo, hi))

    def parameters(self):
        """The closure as keyword arguments of ``pdjax.model.system.modal_system``."""
        return {"granular": self}


#: The granular closure's parameters: unit, meaning, the range fixed before fitting, and its source.
GRANULAR = {
    "softness": {
        "unit": "", "lower": 0.1, "upper": 1.0,
        "meaning": "wave speed of the seated bed over the Hertz-Mindlin effective-medium speed at the "
                   "particles' real modulus",
        "source": "effective-medium theory over-predicts the moduli of loose packings at low pressure, the "
                  "shear modulus by a factor of several (Makse et al., PRL 83, 5070, 1999); rough grains soften "
                  "further. 1 = the theory; 0.1 = a modulus 100x below it",
    },
    "micro_slip": {
        "unit": "", "lower": 0.01, "upper": 10.0,
        "meaning": "loss factor of the seated bed per g of its RMS acceleration (its contacts' Mindlin micro-slip): "
                   "1/Q = 0.02 + 2 tanh(eta Gamma / 2)",
        "source": "Mindlin-Deresiewicz: a contact's loss factor grows as its tangential load over the friction "
                  "limit mu N, of order 0.1-1 per unit of that ratio (Johnson, Contact Mechanics, section 7.4); the "
                  "ratio is of order Gamma for a bed accelerated at Gamma g. 0.01-10 brackets it",
    },
    "cohesion": {
        "unit": "Pa", "lower": 1.0, "upper": 1e4,
        "meaning": "tensile strength of a 0.1 mm bed (scales as 1/d): it raises the lift-off acceleration by "
                   "itself over the bed's weight per area and adds to the columns' confining pressure",
        "source": "Rumpf's strength (psi/(1-psi)) F/d^2 with contact forces from van der Waals between "
                  "asperities (~1e-8 N) to a full liquid bridge (2 pi gamma R ~ 2e-5 N) for 0.1 mm spheres: "
                  "2 Pa to 3e3 Pa; upper bound 1e4 Pa",
    },
    "wall_softness": {
        "unit": "", "lower": 1e-4, "upper": 1.0,
        "meaning": "modulus of the particle-wall contacts the columns stand on over the smooth Hertz value",
        "source": "at the 4e-6 to 1e-4 N a column's weight puts on each contact (0.1-0.5 mm beds) the smooth "
                  "Hertz contact radius (0.06-0.5 um) is below the roughness of a drilled hole (Ra 1-3 um): "
                  "asperity contacts are more compliant, by up to orders of magnitude (Greenwood & Williamson, "
                  "Proc. R. Soc. A 295, 1966); 1 = smooth Hertz",
    },
}
GRANULAR_NAMES = tuple(GRANULAR)


def load_granular(path=None) -> GranularClosure:
    """The shipped (or ``path``'s) fitted granular closure."""
    values = granular_record(path)["parameters"]
    return GranularClosure(**{n: values[n]["value"] for n in GRANULAR_NAMES})


def granular_record(path=None):
    """The granular closure's fit record (``pdjax/data/granular.json``: parameters with their
    ranges and 1σ, scores)."""
    if path is not None:
        with open(path) as f:
            return json.load(f)
    return json.loads(resources.files("pdjax").joinpath("data/granular.json").read_text())
