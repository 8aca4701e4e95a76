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
