"""How a time-domain solve ended: ``RESULTS``, an enumeration with messages (as diffrax's).

``RESULTS.successful`` reached the end; ``RESULTS.max_steps_reached`` ran out of steps;
``RESULTS.failed`` stopped otherwise (step size collapse, non-finite state). Items compare
with ``==`` (elementwise over a batch) and work under ``jit``/``vmap``.
"""

import diffrax
import equinox as eqx

from pdjax._validate import error_if


class RESULTS(eqx.Enumeration):
    successful = ""
    max_steps_reached = ("the solve hit max_steps before the end: pass a larger max_steps, a shorter duration, "
                         "looser rtol/atol, or a softer contact_modulus")
    failed = ("the solve failed (step size collapsed or non-finite state): loosen rtol/atol, raise "
              "contact_smoothing or slip_rate_smoothing, or check the inputs")


#: The failures, in the order they are checked.
FAILURES = (RESULTS.max_steps_reached, RESULTS.failed)


def from_diffrax(result):
    """The ``RESULTS`` item of a diffrax solve's ``result``."""
    return RESULTS.where(result == diffrax.RESULTS.successful, RESULTS.successful,
                         RESULTS.where(result == diffrax.RESULTS.max_steps_reached, RESULTS.max_steps_reached,
                                       RESULTS.failed))


def message(item):
    """The message of a concrete ``RESULTS`` item ("" for success)."""
    return RESULTS[item]


def check(token, status, error, detail=""):
    """Raise ``error`` (eagerly) or a run-time error (under tracing) with the message of a
    failed ``status``; **returns** ``token``."""
    if not status.is_traced():
        if status != RESULTS.successful:
            raise error(message(status) + detail)
        return token
    for item in FAILURES:
        token = error_if(token, status == item, message(item) + detail)
    return token
