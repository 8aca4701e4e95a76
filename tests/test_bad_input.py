"""Bad input across the public API and the command line: one table, one contract.

Every physical parameter outside its range raises ``PdjaxInputError`` whose message names
the parameter, shows the offending value, the allowed range and the unit (or
"(dimensionless)"); a bad choice among strings raises it too (a ``ValueError``), naming the
parameter, the value and the choices. The CLI turns each into one line on stderr and exit
status 2.
"""

import functools
import math
import re

import jax
import jax.numpy as jnp
import pytest

import pdjax  # noqa: F401  (float64)
from pdjax.model import excitation, frf
from pdjax.bed import impact, packing
from pdjax.structures import plate
from pdjax._validate import PdjaxInputError
from pdjax.structures.beam import Beam, Section
from pdjax import paper
from pdjax.paper.specimens import paper_beam
from pdjax.app.cli import main
from pdjax.model.response import frf_damping
from pdjax.bed.material import STEEL, TUNGSTEN_CARBIDE, Material, internal_friction
from pdjax.bed.packing import Hole, ParticleBed
from pdjax.model.system import modal_system
from pdjax.model.simulate import simulate

NAN = float("nan")
ND = "(dimensionless)"


# --------------------------------------------------------------------------- shared, built once


@functools.cache
def _setup(excitation, measurement=(0.49,)):
    from pdjax.structures.base import TestSetup

    return TestSetup(jnp.asarray(excitation, jnp.float64), jnp.asarray(measurement, jnp.float64))


def _beam():
    return paper_beam()


@functools.cache
def _empty():
    return modal_system(_beam(), None, num_modes=2)


def _bed(**kw):
    return ParticleBed(TUNGSTEN_CARBIDE, kw.pop("diameter", 0.5e-3), **kw)


def _hole(**kw):
    return Hole(6e-3, 0.5, **kw)


def _section(*holes, width=0.05, height=0.015):
    return Section(width, height, holes)


def _plate(**kw):
    args = dict(length=0.3, width=0.3, thickness=0.013, basis_size=3)
    args.update(kw)
    return plate.Plate(args.pop("length"), args.pop("width"), args.pop("thickness"), **args)


def _tiny_frf_damping(**kw):
    """frf_damping on the empty two-mode beam with a 1 ms record (cheap)."""
    return frf_damping(_empty(), modes=2, resolution_hz=1000.0, averages=1, transient=0.0, **kw)


# --------------------------------------------------------------------------- the table

# (id, call, exception, name, value, allowed range (str or compiled regex), unit or None)
# ``value`` includes the unit where the parameter has one, exactly as the message shows it.
CASES = [
    # Material
    ("material-density-zero", lambda: Material(0.0, 2e11, 0.3), PdjaxInputError,
     "density", "0 kg/m^3", "(0, inf)", "kg/m^3"),
    ("material-density-negative", lambda: Material(-7800.0, 2e11, 0.3), PdjaxInputError,
     "density", "-7800 kg/m^3", "(0, inf)", "kg/m^3"),
    ("material-youngs-negative", lambda: Material(7800.0, -1.0, 0.3), PdjaxInputError,
     "youngs_modulus", "-1 Pa", "(0, inf)", "Pa"),
    ("material-poisson-half", lambda: Material(7800.0, 2e11, 0.5), PdjaxInputError,
     "poisson_ratio", "0.5", "(-1, 0.5)", ND),
    ("material-poisson-minus-one", lambda: Material(7800.0, 2e11, -1.0), PdjaxInputError,
     "poisson_ratio", "-1", "(-1, 0.5)", ND),
    ("internal-friction-diameter-large", lambda: internal_friction(TUNGSTEN_CARBIDE, 2e-3), PdjaxInputError,
     "diameter", "0.002 m", "[5e-05, 0.001]", "m"),
    ("internal-friction-diameter-small", lambda: internal_friction(TUNGSTEN_CARBIDE, 1e-5), PdjaxInputError,
     "diameter", "1e-05 m", "[5e-05, 0.001]", "m"),
    # ParticleBed
    ("bed-diameter-large", lambda: _bed(diameter=1.5e-3), PdjaxInputError,
     "particle diameter", "0.0015 m", "[5e-05, 0.001]", "m"),
    ("bed-diameter-zero", lambda: _bed(diameter=0.0), PdjaxInputError,
     "particle diameter", "0 m", "[5e-05, 0.001]", "m"),
    ("bed-packing-zero", lambda: _bed(packing=0.0), PdjaxInputError,
     "packing ratio Theta", "0", "(0, 1]", ND),
    ("bed-packing-above-one", lambda: _bed(packing=1.2), PdjaxInputError,
     "packing ratio Theta", "1.2", "(0, 1]", ND),
    ("bed-packing-nan", lambda: _bed(packing=NAN), PdjaxInputError,
     "packing ratio Theta", "nan", "(0, 1]", ND),
    ("bed-filling-ratio-low", lambda: _bed(filling_ratio=0.5), PdjaxInputError,
     "filling ratio psi", "0.5", "[0.5236, 0.7406]", ND),
    ("bed-filling-ratio-high", lambda: _bed(filling_ratio=0.75), PdjaxInputError,
     "filling ratio psi", "0.75", "[0.5236, 0.7406]", ND),
    ("bed-friction-zero", lambda: _bed(friction=0.0), PdjaxInputError,
     "internal friction mu", "0", "(0, inf)", ND),
    ("bed-friction-negative", lambda: _bed(friction=-0.1), PdjaxInputError,
     "internal friction mu", "-0.1", "(0, inf)", ND),
    ("bed-wall-friction-zero", lambda: _bed(wall_friction=0.0), PdjaxInputError,
     "wall friction mu_w", "0", "(0, inf)", ND),
    ("bed-wall-friction-negative", lambda: _bed(wall_friction=-0.3), PdjaxInputError,
     "wall friction mu_w", "-0.3", "(0, inf)", ND),
    ("bed-pressure-coefficient-zero", lambda: _bed(pressure_coefficient=0.0), PdjaxInputError,
     "pressure coefficient K_a", "0", "(0, inf)", ND),
    ("bed-pressure-coefficient-negative", lambda: _bed(pressure_coefficient=-0.7), PdjaxInputError,
     "pressure coefficient K_a", "-0.7", "(0, inf)", ND),
    # Hole
    ("hole-diameter-zero", lambda: Hole(0.0, 0.5), PdjaxInputError,
     "hole diameter", "0 m", "(0, inf)", "m"),
    ("hole-length-negative", lambda: Hole(6e-3, -0.5), PdjaxInputError,
     "hole length", "-0.5 m", "(0, inf)", "m"),
    ("hole-fill-start-negative", lambda: _hole(fill_start=-0.01), PdjaxInputError,
     "fill_start", "-0.01 m", "[0, inf)", "m"),
    ("hole-fill-end-negative", lambda: _hole(fill_end=-0.1), PdjaxInputError,
     "fill_end", "-0.1 m", "[0, inf)", "m"),
    # derived checks show the checked quantity's value (length - fill_end = 0.5 - 0.6)
    ("hole-fill-end-beyond-length", lambda: _hole(fill_end=0.6), PdjaxInputError,
     "fill_end", "0.6 m", "[0, 0.5]", "m"),
    ("hole-empty-extent", lambda: _hole(fill_start=0.3, fill_end=0.3), PdjaxInputError,
     "fill extent (fill_end - fill_start)", "0 m", "(0, inf)", "m"),
    ("hole-reversed-extent", lambda: _hole(fill_start=0.4, fill_end=0.2), PdjaxInputError,
     "fill extent (fill_end - fill_start)", "-0.2 m", "(0, inf)", "m"),
    ("bed-larger-than-hole", lambda: packing.check_bed_in_hole(_bed(diameter=1e-3), Hole(0.8e-3, 0.5)),
     PdjaxInputError, "hole diameter - particle diameter", "-0.0002 m", "(0, inf)", "m"),
    ("bed-equal-to-hole", lambda: packing.check_bed_in_hole(_bed(diameter=1e-3), Hole(1e-3, 0.5)),
     PdjaxInputError, "hole diameter - particle diameter", "0 m", "(0, inf)", "m"),
    # Section and Beam
    ("section-hole-near-face", lambda: _section(_hole(offset=5e-3)), PdjaxInputError,
     "hole 0 wall (top/bottom)", "-0.0005 m", "[0.0005, inf)", "m"),
    ("section-hole-near-side", lambda: _section(_hole(lateral=0.023)), PdjaxInputError,
     "hole 0 wall (side)", "-0.001 m", "[0.0005, inf)", "m"),
    ("section-holes-overlap", lambda: _section(_hole(lateral=0.0), _hole(lateral=4e-3)), PdjaxInputError,
     "wall between holes 0 and 1", "-0.002 m", "[0.0005, inf)", "m"),
    ("section-width-zero", lambda: _section(width=0.0), PdjaxInputError,
     "section width", "0 m", "(0, inf)", "m"),
    ("section-height-negative", lambda: _section(height=-0.015), PdjaxInputError,
     "section height", "-0.015 m", "(0, inf)", "m"),
    ("beam-length-zero", lambda: Beam(0.0, _section()), PdjaxInputError,
     "beam length", "0 m", "(0, inf)", "m"),
    ("beam-modulus-scale-zero", lambda: Beam(0.5, _section(), STEEL, 0.0), PdjaxInputError,
     "modulus_scale", "0", "(0, inf)", ND),
    ("beam-modulus-scale-negative", lambda: Beam(0.5, _section(), STEEL, -1.0), PdjaxInputError,
     "modulus_scale", "-1", "(0, inf)", ND),
    # Plate
    ("plate-length-zero", lambda: _plate(length=0.0), PdjaxInputError,
     "plate length", "0 m", "(0, inf)", "m"),
    ("plate-width-negative", lambda: _plate(width=-0.3), PdjaxInputError,
     "plate width", "-0.3 m", "(0, inf)", "m"),
    ("plate-thickness-zero", lambda: _plate(thickness=0.0), PdjaxInputError,
     "plate thickness", "0 m", "(0, inf)", "m"),
    ("plate-poisson-negative", lambda: _plate(material=Material(7800.0, 2e11, -0.2)), PdjaxInputError,
     "plate poisson_ratio", "-0.2", "(0, 0.5)", ND),
    ("plate-basis-size-small", lambda: _plate(basis_size=2), PdjaxInputError,
     "basis_size", "2", "[3, inf)", ND),
    ("plate-quadrature-order-small", lambda: _plate(quadrature_order=1), PdjaxInputError,
     "quadrature_order", "1", "[2, inf)", ND),
    ("plate-hole-longer-than-plate", lambda: _plate(holes_x=(Hole(6e-3, 0.4),)), PdjaxInputError,
     "plate length - hole x0 length", "-0.1 m", "[0, inf)", "m"),
    ("plate-hole-near-face", lambda: _plate(holes_y=(Hole(6e-3, 0.3, offset=4e-3),)), PdjaxInputError,
     "hole y0 wall (top/bottom)", "-0.0005 m", "[0.0005, inf)", "m"),
    ("plate-hole-near-edge", lambda: _plate(holes_x=(Hole(6e-3, 0.3, lateral=0.148),)), PdjaxInputError,
     "hole x0 wall (side)", "-0.001 m", "[0.0005, inf)", "m"),
    ("plate-line-mass-negative", lambda: _plate(holes_x=(Hole(6e-3, 0.3),), line_mass_x=(-1.0,)),
     PdjaxInputError, "line_mass_x", "-1 kg/m", "[0, inf)", "kg/m"),
    ("paper-plate-hole-offset", lambda: paper.paper_plate(hole_offset=4e-3, basis_size=3), PdjaxInputError,
     "hole x0 wall (top/bottom)", "-0.0005 m", "[0.0005, inf)", "m"),
    ("paper-plate-hole-pitch", lambda: paper.paper_plate(hole_pitch=5e-3, basis_size=3), PdjaxInputError,
     "wall between holes x0 and x1", "-0.001 m", "[0.0005, inf)", "m"),
    # packing functions
    ("fill-height-theta-zero", lambda: packing.fill_height(0.0, 3e-3), PdjaxInputError,
     "packing ratio Theta", "0", "(0, 1]", ND),
    ("fill-height-theta-above-one", lambda: packing.fill_height(1.01, 3e-3), PdjaxInputError,
     "packing ratio Theta", "1.01", "(0, 1]", ND),
    ("layer-spacing-psi-high", lambda: packing.layer_spacing(0.8, 0.25e-3), PdjaxInputError,
     "filling ratio psi", "0.8", "[0.5236, 0.7406]", ND),
    ("layer-spacing-psi-low", lambda: packing.layer_spacing(0.5, 0.25e-3), PdjaxInputError,
     "filling ratio psi", "0.5", "[0.5236, 0.7406]", ND),
    # impact
    ("damping-coefficient-above-one", lambda: impact.damping_coefficient(1.1), PdjaxInputError,
     "restitution e", "1.1", re.compile(r"\[0\.\d+, 1\]"), ND),
    ("damping-coefficient-negative", lambda: impact.damping_coefficient(-0.2), PdjaxInputError,
     "restitution e", "-0.2", re.compile(r"\[0\.\d+, 1\]"), ND),
    ("contact-force-restitution", lambda: impact.contact_force(1e-9, 0.0, 1e9, 1e-3, 2.0), PdjaxInputError,
     "restitution e", "2", re.compile(r"\[0\.\d+, 1\]"), ND),
    ("equivalent-spheres-modulus-zero",
     lambda: impact.equivalent_spheres(_bed(), _hole(), STEEL, modulus=0.0), PdjaxInputError,
     "contact modulus", "0 Pa", "(0, inf)", "Pa"),
    ("equivalent-spheres-restitution",
     lambda: impact.equivalent_spheres(_bed(), _hole(), STEEL, restitution=1.5), PdjaxInputError,
     "restitution e", "1.5", re.compile(r"\[0\.\d+, 1\]"), ND),
    ("equivalent-spheres-smoothing-zero",
     lambda: impact.equivalent_spheres(_bed(), _hole(), STEEL, smoothing=0.0), PdjaxInputError,
     "contact smoothing", "0 m", "(0, inf)", "m"),
    # excitations
    ("harmonic-amplitude-negative", lambda: excitation.Harmonic(-1.0, 100.0), PdjaxInputError,
     "amplitude", "-1 N", "[0, inf)", "N"),
    ("harmonic-frequency-zero", lambda: excitation.Harmonic(1.0, 0.0), PdjaxInputError,
     "frequency", "0 Hz", "(0, inf)", "Hz"),
    ("sweep-f0-negative", lambda: excitation.SweptSine(1.0, -10.0, 100.0, 1.0), PdjaxInputError,
     "f0", "-10 Hz", "[0, inf)", "Hz"),
    ("sweep-f1-negative", lambda: excitation.SweptSine(1.0, 10.0, -100.0, 1.0), PdjaxInputError,
     "f1", "-100 Hz", "[0, inf)", "Hz"),
    ("sweep-duration-zero", lambda: excitation.SweptSine(1.0, 10.0, 100.0, 0.0), PdjaxInputError,
     "duration", "0 s", "(0, inf)", "s"),
    ("impulse-amplitude-negative", lambda: excitation.Impulse(-5.0), PdjaxInputError,
     "amplitude", "-5 N", "[0, inf)", "N"),
    ("impulse-width-zero", lambda: excitation.Impulse(5.0, 0.0), PdjaxInputError,
     "width", "0 s", "(0, inf)", "s"),
    ("random-band-above-nyquist", lambda: excitation.BandLimitedRandom(10.0, 30000.0), PdjaxInputError,
     "band", "30000 Hz", "(0, 2.56e+04]", "Hz"),
    ("random-band-zero", lambda: excitation.BandLimitedRandom(10.0, 0.0), PdjaxInputError,
     "band", "0 Hz", "(0, 2.56e+04]", "Hz"),
    ("random-rms-negative", lambda: excitation.BandLimitedRandom(-1.0), PdjaxInputError,
     "rms", "-1 N", "[0, inf)", "N"),
    ("random-duration-zero", lambda: excitation.BandLimitedRandom(10.0, 6400.0, duration=0.0), PdjaxInputError,
     "duration", "0 s", "(0, inf)", "s"),
    # modal_system and simulate
    ("modal-excitation-beyond-end", lambda: modal_system(_beam(), None, num_modes=2, setup=_setup(0.6)),
     PdjaxInputError, "excitation point", "0.6 m", "[0, 0.5]", "m"),
    ("modal-excitation-negative", lambda: modal_system(_beam(), None, num_modes=2, setup=_setup(-0.01)),
     PdjaxInputError, "excitation point", "-0.01 m", "[0, 0.5]", "m"),
    ("modal-measurement-beyond-end",
     lambda: modal_system(_beam(), None, num_modes=2, setup=_setup(0.01, (0.1, 0.55))),
     PdjaxInputError, "measurement points", "0.55 m", "[0, 0.5]", "m"),
    ("modal-zeta-one", lambda: modal_system(_beam(), None, num_modes=2, zeta=1.0), PdjaxInputError,
     "zeta", "1", "[0, 1)", ND),
    ("modal-zeta-negative", lambda: modal_system(_beam(), None, num_modes=2, zeta=(0.01, -0.01)),
     PdjaxInputError, "zeta", "-0.01", "[0, 1)", ND),
    ("modal-pressure-scale-negative",
     lambda: modal_system(_beam(), _bed(), num_modes=2, spheres_per_hole=1, shear_nodes=4, pressure_scale=-1.0),
     PdjaxInputError, "pressure_scale", "-1", "[0, inf)", ND),
    ("simulate-duration-zero", lambda: simulate(_empty(), excitation.Harmonic(1.0, 100.0), 0.0, 16384.0),
     PdjaxInputError, "duration", "0 s", "(0, inf)", "s"),
    ("simulate-duration-negative", lambda: simulate(_empty(), excitation.Harmonic(1.0, 100.0), -0.1, 16384.0),
     PdjaxInputError, "duration", "-0.1 s", "(0, inf)", "s"),
    ("simulate-sample-rate-zero", lambda: simulate(_empty(), excitation.Harmonic(1.0, 100.0), 0.01, 0.0),
     PdjaxInputError, "sample_rate", "0 Hz", "(0, inf)", "Hz"),
    # FRF and damping extraction: choices and record lengths
    ("frf-damping-method", lambda: frf_damping(_empty(), method="sine"), PdjaxInputError,
     "method", "'sine'", "'periodic', 'random'", None),
    ("frf-damping-peak", lambda: _tiny_frf_damping(peak="max"), PdjaxInputError,
     "peak", "'max'", "'fit', 'lines'", None),
    ("welch-segment-longer-than-record", lambda: frf.welch_h1(jnp.ones(50), jnp.ones(50), 1000.0, 100),
     PdjaxInputError, "segment_length", "100 samples", "[2, 50]", "samples"),
    ("welch-segment-zero", lambda: frf.welch_h1(jnp.ones(50), jnp.ones(50), 1000.0, 0),
     PdjaxInputError, "segment_length", "0", "50", None),
    ("welch-window-choice", lambda: frf.welch_h1(jnp.ones(50), jnp.ones(50), 1000.0, 10, window="hamming"),
     PdjaxInputError, "window", "'hamming'", "'hann', 'boxcar'", None),
    ("modal-frf-kind-choice",
     lambda: frf.modal_frf(jnp.ones(3), jnp.ones(1), jnp.full(1, 0.01), jnp.ones(1), jnp.ones(1), kind="force"),
     PdjaxInputError, "kind", "'force'", "'displacement'", None),
    ("half-power-fit-kind-choice",
     lambda: frf.half_power_fit(jnp.arange(1.0, 11.0), jnp.ones(10), 2.0, 8.0, kind="jerk"),
     PdjaxInputError, "kind", "'jerk'", "'acceleration'", None),
    ("ring-down-empty-band", lambda: frf.ring_down(jnp.ones(64), 1000.0, 300.0, 100.0), PdjaxInputError,
     "f_hi - f_lo", "-200 Hz", "(0, inf)", "Hz"),
]

assert len(CASES) >= 40


def _range_pattern(text):
    """The allowed-range text as a regex; an unbounded side may close with ")" or "]" here
    (the bracket on infinity has its own test, ``test_unbounded_range_is_written_open``)."""
    return re.compile(re.escape(text).replace(r"inf\)", r"inf[)\]]"))
assert len({c[0] for c in CASES}) == len(CASES), "case ids must be distinct"


@pytest.mark.parametrize("call, exc, name, value, allowed, unit", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_message(call, exc, name, value, allowed, unit):
    with pytest.raises(exc) as info:
        call()
    if exc is PdjaxInputError:
        assert type(info.value) is PdjaxInputError
    message = str(info.value)
    assert "\n" not in message, message
    assert name in message, f"parameter {name!r} not named: {message}"
    assert value in message, f"value {value!r} not shown: {message}"
    pattern = allowed if isinstance(allowed, re.Pattern) else _range_pattern(allowed)
    assert pattern.search(message), f"allowed range {pattern.pattern!r} not shown: {message}"
    if unit is not None:
        assert unit in message, f"unit {unit!r} not shown: {message}"
    if exc is PdjaxInputError and " is not one of " not in message:  # the one format for range errors
        assert re.search(r" = \S+( \S+)? is outside the allowed range [\[(]", message), message


def test_unbounded_range_is_written_open():
    """Infinity is never allowed (non-finite values are rejected), so an unbounded range
    must be written "(0, inf)", not "(0, inf]", which claims inf is inside it."""
    with pytest.raises(PdjaxInputError) as info:
        excitation.Harmonic(1.0, math.inf)
    message = str(info.value)
    assert "frequency = inf Hz" in message, message
    assert "(0, inf) Hz" in message, message


def test_frf_damping_validates_peak_before_simulating(monkeypatch):
    """A typo in ``peak`` must not cost a full simulation before it is reported."""
    import pdjax.model.response

    def no_simulation(*args, **kwargs):
        raise AssertionError("frf_damping simulated before validating its 'peak' choice")

    monkeypatch.setattr(pdjax.model.response, "simulate", no_simulation)
    with pytest.raises(PdjaxInputError, match="peak = 'max'"):
        pdjax.model.response.frf_damping(_empty(), peak="max")


def test_error_under_jit_names_parameter_and_range():
    with pytest.raises(Exception) as info:
        jax.block_until_ready(jax.jit(lambda t: packing.fill_height(t, 3e-3))(1.5))
    text = str(info.value)
    assert "packing ratio Theta" in text and "(0, 1]" in text, text


# --------------------------------------------------------------------------- command line

OUT = "/tmp/pdjax-bad-input-never-written"

# (id, argv, needles that must all be on the one stderr line)
CLI_CASES = [
    ("damping-packing-zero", ["damping", "--packing", "0", "--json"],
     ["--packing = 0", "(0, 1]"]),
    ("damping-packing-just-above-one", ["damping", "--packing", "1.0000001", "--json"],
     ["--packing = 1.0000001", "(0, 1]"]),
    ("simulate-packing-above-one", ["simulate", "--packing", "1.5", "--quiet", "--out", OUT],
     ["--packing = 1.5", "(0, 1]"]),
    ("simulate-packing-nan", ["simulate", "--packing", "nan", "--quiet", "--out", OUT],
     ["--packing = nan", "(0, 1]"]),
    ("damping-diameter-large", ["damping", "--diameter-mm", "2"],
     ["--diameter-mm = 2 mm", "[0.05, 1] mm"]),
    ("damping-diameter-negative", ["damping", "--diameter-mm", "-0.4"],
     ["--diameter-mm = -0.4 mm", "[0.05, 1] mm"]),
    ("damping-material", ["damping", "--material", "gold"], ["--material = 'gold'", "tungsten_carbide"]),
    ("modes-structure", ["modes", "--structure", "shell"], ["structure = 'shell'", "'beam'"]),
    ("damping-structure", ["damping", "--structure", "shell"], ["--structure = 'shell'", "'beam'"]),
    ("damping-num-modes-zero", ["damping", "--num-modes", "0"], ["--num-modes = 0", "[5, 40]"]),
    ("damping-num-modes-huge", ["damping", "--num-modes", "100000"], ["--num-modes = 100000", "[5, 40]"]),
    ("damping-num-modes-negative", ["damping", "--num-modes", "-1"], ["--num-modes = -1", "[5, 40]"]),
    ("damping-num-modes-below-reported", ["damping", "--num-modes", "3"], ["--num-modes = 3", "[5, 40]"]),
    ("damping-force-tiny", ["damping", "--force-rms", "1e-12"], ["--force-rms = 1e-12 N RMS", "[0.001, 1000]"]),
    ("damping-force-huge", ["damping", "--force-rms", "1e12"], ["--force-rms = 1e+12 N RMS", "[0.001, 1000]"]),
    ("modes-count-zero", ["modes", "--count", "0"], ["--count = 0", "[1, 20]"]),
    ("modes-count-above-range", ["modes", "--count", "21"], ["--count = 21", "[1, 20]"]),
    ("simulate-duration-zero", ["simulate", "--duration", "0", "--quiet", "--out", OUT],
     ["--duration = 0 s", "(0, 1024] s"]),
    ("simulate-duration-huge", ["simulate", "--duration", "1e9", "--quiet", "--out", OUT],
     ["--duration = 1000000000 s", "(0, 1024] s"]),
    ("simulate-duration-times-rate", ["simulate", "--duration", "100", "--sample-rate", "1e6", "--quiet",
                                      "--out", OUT], ["--duration = 100 s", "(0, 16.78] s"]),
    ("simulate-amplitude-nan", ["simulate", "--amplitude", "nan", "--quiet", "--out", OUT],
     ["--amplitude = nan N", "[0.001, 1000] N"]),
    ("simulate-amplitude-huge", ["simulate", "--amplitude", "1e12", "--quiet", "--out", OUT],
     ["--amplitude = 1e+12 N", "[0.001, 1000] N"]),
    ("simulate-band-above-nyquist", ["simulate", "--band-hz", "9000", "--quiet", "--out", OUT],
     ["--band-hz = 9000", "(0, 8192]"]),
    ("simulate-frequency-zero", ["simulate", "--frequency-hz", "0", "--quiet", "--out", OUT],
     ["--frequency-hz = 0", "(0, 8192]"]),
    ("simulate-f1-negative", ["simulate", "--f1-hz", "-5", "--quiet", "--out", OUT], ["--f1-hz = -5", "(0, 8192]"]),
    ("simulate-sample-rate", ["simulate", "--sample-rate", "10", "--quiet", "--out", OUT],
     ["--sample-rate = 10 Hz", "[1000, 1e+06] Hz"]),
    ("simulate-resolution-zero", ["simulate", "--resolution-hz", "0", "--quiet", "--out", OUT],
     ["--resolution-hz = 0 Hz", "(0, 8192] Hz"]),
    ("simulate-max-steps-zero", ["simulate", "--max-steps", "0", "--quiet", "--out", OUT],
     ["--max-steps = 0 steps", "[1, 1e+09] steps"]),
    ("simulate-seed-negative", ["simulate", "--seed", "-1", "--quiet", "--out", OUT],
     ["--seed = -1", "[0, 4.295e+09]"]),
    ("simulate-num-modes-zero", ["simulate", "--num-modes", "0", "--quiet", "--out", OUT],
     ["--num-modes = 0", "[1, 40]"]),
    ("segment-frequency", ["segment", "--frequency-hz", "0", "--gamma", "1"],
     ["--frequency-hz = 0 Hz", "[1, 2e+04] Hz"]),
    ("segment-gamma", ["segment", "--frequency-hz", "1000", "--gamma", "500"], ["--gamma", "= 500", "(0, 100]"]),
    ("segment-hole", ["segment", "--frequency-hz", "1000", "--gamma", "1", "--hole-diameter-mm", "500"],
     ["--hole-diameter-mm = 500 mm", "(0, 50] mm"]),
    ("segment-cycles", ["segment", "--frequency-hz", "1000", "--gamma", "1", "--cycles", "1000000"],
     ["--cycles = 1000000", "[10, 5000]"]),
    ("segment-restitution", ["segment", "--frequency-hz", "1000", "--gamma", "1", "--restitution", "1.5"],
     ["--restitution = 1.5", ", 1]"]),
    ("segment-modulus", ["segment", "--frequency-hz", "1000", "--gamma", "1", "--contact-modulus", "-1"],
     ["--contact-modulus = -1 Pa", "(0, 1e+12] Pa"]),
    ("damping-packing-not-a-number", ["damping", "--packing", "abc"], ["--packing", "'abc'"]),
    ("modes-count-not-an-integer", ["modes", "--count", "two"], ["--count", "'two'"]),
    ("damping-method-choice", ["damping", "--method", "sine"], ["--method", "'sine'"]),
    ("unknown-subcommand", ["frobnicate"], ["'frobnicate'"]),
    ("unknown-flag", ["modes", "--bogus"], ["--bogus"]),
]


def _exit_code(argv):
    try:
        return main(argv)
    except SystemExit as stop:  # argparse errors leave through SystemExit
        return stop.code


@pytest.mark.parametrize("argv, needles", [c[1:] for c in CLI_CASES], ids=[c[0] for c in CLI_CASES])
def test_cli_bad_input(capsys, argv, needles):
    code = _exit_code(list(argv))
    out, err = capsys.readouterr()
    assert code == 2, (code, out, err)
    assert out == "", out
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("pdjax") and ": error: " in lines[0], lines[0]
    for needle in needles:
        assert _range_pattern(needle).search(lines[0]), f"{needle!r} not in {lines[0]!r}"


def test_cli_case_count():
    assert len(CLI_CASES) >= 8 and len({c[0] for c in CLI_CASES}) == len(CLI_CASES)
