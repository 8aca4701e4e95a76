"""Damping against excitation level (``pdjax amplitude``): the granular closure's modal damping
of the paper's beam or plate at a series of random-force levels, with the bed's regime (RMS wall
acceleration Γ_rms in g and lifted fraction χ, averaged over the bed by mass) at each.

A bed that stays seated (Γ_rms ≪ 1) damps through its columns' acoustics only, independently of
the level; as the walls pass g the bed lifts for a growing fraction of the time and the impacts'
momentum sink takes over (docs/MODEL.md §18).
"""


import equinox as eqx
import jax.numpy as jnp
import numpy as np

from pdjax import paper
from pdjax._validate import PdjaxInputError, check_range
from pdjax.bed.closure import GRANULAR_NAMES, GranularClosure, load_granular
from pdjax.bed.material import PARTICLE_MATERIALS
from pdjax.bed.packing import ParticleBed
from pdjax.bed.pressure import GRAVITY
from pdjax.model.bands import lines, search_bands
from pdjax.model.excitation import FORCE_RANGE
from pdjax.model.linear import granular_response
from pdjax.model.response import fit_bands
from pdjax.tasks.closure_fit import SETTINGS, TEST_LEVEL_N, specimen_kwargs

#: Default levels: random force RMS over 0–6.4 kHz, N (8 log-spaced over 0.1–30 N).
DEFAULT_LEVELS = tuple(float(x) for x in np.geomspace(0.1, 30.0, 8))


def _system(structure, bed, closure, specimen=None):
    if specimen is not None:  # a structure file's (pdjax.tasks.structure_file)
        protocol = specimen.protocol
        return specimen.system(bed, protocol.model_modes, **specimen_kwargs("user", protocol.model_modes,
                                                                            closure)), protocol
    protocol = paper.PROTOCOLS[structure]
    num_modes = SETTINGS["num_modes"] if structure == "beam" else protocol.model_modes
    return paper.specimen_system(structure, bed, num_modes, **specimen_kwargs(structure, num_modes, closure)), protocol


@eqx.filter_jit
def _level(sys, bands, point, force):
    """ζ and frequency of the modes in ``bands`` at measurement ``point`` and the bed's
    mass-averaged Γ_rms (g) and χ, at ``force`` N RMS: one fixed point, compiled once per
    system shape and bands."""
    freqs = lines(bands, SETTINGS["resolution_hz"])
    frf, stats = granular_response(sys, freqs, force, SETTINGS["band_hz"], SETTINGS["iterations"])
    frequency, zeta = fit_bands(freqs, frf[point], bands)
    share = sys.sphere_mass / jnp.sum(sys.sphere_mass)
    return (frequency, zeta, jnp.sum(share * stats["wall_acceleration"]) / GRAVITY, jnp.sum(share * stats["lifted"]))


def curves(structure="beam", diameter_mm=0.5, packing=1.0, levels=DEFAULT_LEVELS,
           closure: GranularClosure | None = None, material="tungsten_carbide", progress=None, specimen=None):
    """ζ and resonance frequency of each reported mode at each level (N RMS), and the bed's
    mass-averaged Γ_rms and χ. **Returns** the ``pdjax amplitude`` JSON object: a mode whose peak
    merges into the bed's own resonance at a level (no resonance of its own in its band, see
    ``frf.half_power_fit``) has ``null`` frequency and ζ there, as in ``pdjax damping``. With
    ``specimen`` (a structure file's ``pdjax.tasks.structure_file.Specimen``) that structure instead
    of the paper's ``structure``."""
    if specimen is None and structure not in paper.PROTOCOLS:
        raise PdjaxInputError(f"structure = {structure!r} is not one of {', '.join(map(repr, paper.SPECIMENS))}")
    if material not in PARTICLE_MATERIALS:
        raise PdjaxInputError(f"material = {material!r} is not one of {', '.join(sorted(PARTICLE_MATERIALS))}")
    levels = [float(check_range(x, "force level", *FORCE_RANGE, unit="N")) for x in levels]
    if len(levels) < 2:
        raise PdjaxInputError(f"levels = {levels} needs at least 2 force levels")
    closure = load_granular() if closure is None else closure
    bed = ParticleBed(PARTICLE_MATERIALS[material], diameter_mm * 1e-3, packing)
    sys, protocol = _system(structure, bed, closure, specimen)
    bands = search_bands(sys, protocol.reported_modes, protocol.band_rule)
    rows = []
    for i, force in enumerate(levels):
        rows.append([np.asarray(a) for a in _level(sys, bands, protocol.default_point - 1,
                                                   jnp.asarray(force, jnp.float64))])
        if progress is not None:
            progress(i + 1, len(levels), force)
    f = np.array([r[0] for r in rows])
    z = np.array([r[1] for r in rows])
    where = {"structure": structure} if specimen is None else {"structure": specimen.kind,
                                                                "structure_file": specimen.path}
    return {**where, "diameter_mm": float(diameter_mm), "packing": float(packing), "material": material,
            "force_rms_n": levels,
            "gamma_rms": [float(r[2]) for r in rows], "lifted_fraction": [float(r[3]) for r in rows],
            "modes": [{"mode": k + 1, "frequency_hz": _finite_or_none(f[:, k]), "zeta": _finite_or_none(z[:, k])}
                      for k in range(z.shape[1])],
            "closure": {n: float(getattr(closure, n)) for n in GRANULAR_NAMES},
            "paper_level_n": TEST_LEVEL_N}


def _finite_or_none(values):
    return [float(x) if np.isfinite(x) else None for x in values]


def plot(result, path):
    """ζ against force level per mode (log–log) over the bed's regime: RMS wall acceleration
    Γ_rms at the bed and lifted fraction χ, with the levels where Γ_rms ≥ 1 g shaded; the
    legends beside the axes, off the data. Drawn on a ``matplotlib.figure.Figure`` (no
    ``pyplot``, no backend needed). **Returns** ``path``."""
    from matplotlib.figure import Figure

    from pdjax import io

    force = np.asarray(result["force_rms_n"])
    gamma = np.asarray(result["gamma_rms"])
    fig = Figure(figsize=(8.6, 6.5), layout="constrained")
    ax, reg = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.4]})
    for m in result["modes"]:
        zeta, freq = (np.array(m[k], dtype=float) for k in ("zeta", "frequency_hz"))  # None -> NaN: a gap
        label = f"mode {m['mode']}" + (f" ({np.nanmedian(freq):.0f} Hz)" if np.isfinite(freq).any() else "")
        ax.loglog(force, zeta, "o-", label=label)
    lifted = gamma >= 1.0
    for a in (ax, reg):
        if lifted.any():
            a.axvspan(force[np.argmax(lifted)], force[-1], color="0.9", zorder=0, label="Γ_rms ≥ 1 g")
        a.axvline(result["paper_level_n"], color="k", ls=":", lw=1, label=f"the paper's {result['paper_level_n']:g} N")
        a.grid(True, which="both", alpha=0.2)
    ax.set_ylabel("damping ratio ζ")
    where = result["structure"]
    if "structure_file" in result:
        import os

        where += f" of {os.path.basename(result['structure_file'])}"
    ax.set_title(f"{where}: {result['diameter_mm']} mm {result['material']}, Θ = {result['packing']}; "
                 f"granular closure, linear route, {force.min():g}–{force.max():g} N RMS", fontsize=10)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    reg.loglog(force, gamma, "k.-", label="Γ_rms at the bed (g)")
    reg.loglog(force, np.maximum(result["lifted_fraction"], 1e-6), "r.-", label="lifted fraction χ")
    reg.axhline(1.0, color="0.5", lw=0.8)
    reg.set_ylim(1e-4, None)
    reg.set_xlabel("random force, N RMS (0–6.4 kHz)")
    handles, labels = reg.get_legend_handles_labels()
    keep = [i for i, t in enumerate(labels) if t.startswith(("Γ_rms at", "lifted"))]  # the rest are above
    reg.legend([handles[i] for i in keep], [labels[i] for i in keep], fontsize=7, loc="upper left",
               bbox_to_anchor=(1.01, 1.0), frameon=False)
    io.save_figure(fig, path)
    return path


def levels_from_text(text):
    """``--levels`` "0.1,1,10" → a list of floats (N)."""
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise PdjaxInputError(f"--levels = {text!r} must be comma-separated numbers (N RMS)") from None



