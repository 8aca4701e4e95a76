"""The ``pdjax`` command line. Errors print one line and exit with status 2."""

import argparse
import json
import math
import os
import sys


def _audit(args):
    import numpy as np

    from pdjax import paper
    from pdjax.bed.material import TUNGSTEN_CARBIDE
    from pdjax.bed.packing import ParticleBed
    from pdjax.bed.pressure import GRAVITY
    from pdjax.paper.specimens import paper_beam
    from pdjax.tasks import calibration
    from pdjax.tasks.audit import audit

    beam = paper_beam()
    rows = []
    full = {d: z for (d, packing), z in paper.table4("experiment").items() if packing == 1.0}
    for d_mm, zeta_exp in sorted(full.items()):
        bed = ParticleBed(TUNGSTEN_CARBIDE, d_mm * 1e-3, 1.0)
        c = calibration.load()
        cases = (("solid WC-steel E*", {}),
                 ("calibrated closure", {"contact_modulus": c.contact_modulus, "restitution": c.restitution,
                                         "pressure_acceleration": GRAVITY * c.pressure_scale}))
        for label, closure in cases:
            r = {k: np.asarray(v) for k, v in audit(beam, bed, zeta_exp, **closure).items()}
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


def _check_material(name):
    """``--material``: a name of ``PARTICLE_MATERIALS`` (one line naming the choices otherwise)."""
    from pdjax._validate import PdjaxInputError
    from pdjax.bed.material import PARTICLE_MATERIALS

    if name not in PARTICLE_MATERIALS:
        raise PdjaxInputError(f"--material = {name!r} is not one of {sorted(PARTICLE_MATERIALS)}")


def _check_structure(name):
    """``--structure``: one of the paper's specimens (one line naming them otherwise)."""
    from pdjax import paper
    from pdjax._validate import PdjaxInputError

    if name not in paper.PROTOCOLS:
        raise PdjaxInputError(f"--structure = {name!r} is not one of {', '.join(map(repr, paper.SPECIMENS))}")


def _bed(args):
    from pdjax._validate import check_range
    from pdjax.bed.material import DIAMETER_RANGE, PARTICLE_MATERIALS
    from pdjax.bed.packing import ParticleBed

    _check_material(args.material)
    check_range(args.diameter_mm, "--diameter-mm", DIAMETER_RANGE[0] * 1e3, DIAMETER_RANGE[1] * 1e3, unit="mm")
    check_range(args.packing, "--packing", 0.0, 1.0, lo_open=True)
    return ParticleBed(PARTICLE_MATERIALS[args.material], args.diameter_mm * 1e-3, args.packing)


def _system(args, bed, closure=None, structure=None):
    """The paper's test on ``--structure`` with ``bed``, under the shipped calibrated closure
    (``--uncalibrated``: the physical one; ``closure``: that contact ``Closure`` or, with
    ``--closure granular``, that ``GranularClosure``, with the specimen ``structure`` built
    beforehand)."""
    from pdjax import paper

    kwargs = {"calibrated": not getattr(args, "uncalibrated", False)}
    granular = getattr(args, "closure", "contact") == "granular"
    if granular:
        from pdjax.bed.closure import load_granular
        from pdjax.tasks.closure_fit import specimen_kwargs

        kwargs = specimen_kwargs(args.structure if args.specimen is None else "user", args.num_modes,
                                 load_granular() if closure is None else closure)
    elif closure is not None:
        kwargs = closure.parameters()
    if args.specimen is not None:  # a structure file's (--config)
        return args.specimen.system(bed, args.num_modes, **kwargs)
    return paper.specimen_system(args.structure, bed, args.num_modes, getattr(args, "arrangement", None),
                                 getattr(args, "partial_fraction", None), structure=structure, **kwargs)


def _protocol(args):
    """How damping is read off the command's structure: the paper specimen's or the structure
    file's (``pdjax.tasks.structure_file.PROTOCOLS``)."""
    from pdjax import paper

    return paper.PROTOCOLS[args.structure] if args.specimen is None else args.specimen.protocol


def _resolve_structure(args):
    """Check --structure/--arrangement/--partial-fraction/--point against the specimen's protocol
    and fill its defaults in place."""
    from pdjax import paper
    from pdjax._validate import PdjaxInputError, check_range

    if args.specimen is None:
        _check_structure(args.structure)
    protocol = _protocol(args)
    args.num_modes = protocol.model_modes if args.num_modes is None else args.num_modes
    fraction = getattr(args, "partial_fraction", None)
    if args.specimen is not None:  # a structure file's: every hole as the file says, any test point
        if args.arrangement is not None or fraction is not None:
            raise PdjaxInputError("--arrangement and --partial-fraction apply to the paper's plate, not to a "
                                  "structure file (its [[holes]] give the fill)")
        args.point = protocol.default_point if args.point is None else args.point
        check_range(args.point, "--point", 1, protocol.points)
        return
    if not protocol.arrangements:
        if args.arrangement is not None or args.point is not None or fraction is not None:
            raise PdjaxInputError("--arrangement, --partial-fraction and --point apply to --structure plate only")
        return
    args.arrangement = protocol.arrangements[0] if args.arrangement is None else args.arrangement
    if args.arrangement not in protocol.arrangements:
        raise PdjaxInputError(f"arrangement = {args.arrangement!r} is not one of "
                              f"{', '.join(map(repr, protocol.arrangements))}")
    if fraction is not None and args.arrangement != "partial":
        raise PdjaxInputError("--partial-fraction applies to --arrangement partial only")
    if args.arrangement == "partial":
        args.partial_fraction = paper.PARTIAL_FRACTION if fraction is None else fraction
        check_range(args.partial_fraction, "partial_fraction", 0.0, 1.0, lo_open=True)
    args.point = protocol.default_point if args.point is None else args.point
    check_range(args.point, "point", 1, protocol.points)


def _damping(args):
    import numpy as np

    from pdjax import io
    from pdjax._validate import check_range
    from pdjax.model.excitation import FORCE_RANGE, PAPER_FORCE_RMS, TEST_FORCE_RMS

    _resolve_structure(args)
    if args.out is not None:
        io.writable_folder(args.out)
    bed = _bed(args)
    granular = args.closure == "granular"
    if granular and args.uncalibrated:
        from pdjax._validate import PdjaxInputError

        raise PdjaxInputError("--uncalibrated applies to --closure contact only")
    if args.force_rms is not None:
        level = args.force_rms
    else:  # each closure's own (closure_fit.TEST_LEVEL_N, calibration.SETTINGS)
        level = PAPER_FORCE_RMS if granular else TEST_FORCE_RMS
    check_range(level, "--force-rms", *FORCE_RANGE, unit="N RMS")
    protocol = _protocol(args)
    count = protocol.reported_modes
    check_range(args.num_modes, "--num-modes", count, protocol.max_modes)
    point = protocol.default_point if args.point is None else args.point
    zeta_std = None  # the fitted closure's, on the linear route
    if args.route == "linear":
        result, zeta_std, record = _linear_damping(args, bed, level, count, point)
        particle_mass, coupled = record["particle_mass_kg"], np.asarray(record["resonances_hz"])
        bands = tuple(tuple(b) for b in record["bands"])
    else:
        from pdjax.model.bands import resonances, search_bands
        from pdjax.model.response import damping

        system = _system(args, bed)
        bands = search_bands(system, count, protocol.band_rule)
        particle_mass, coupled = float(system.particle_mass), np.sort(resonances(system, count))
        if not args.json:
            print(f"simulating the paper's {args.structure}, {args.diameter_mm} mm {args.material}, packing "
                  f"{args.packing}: {args.method} excitation, {args.averages} averages at {args.resolution_hz} Hz ...",
                  file=sys.stderr)
        result = damping(system, "frf", count, point - 1, bands, force_rms=level, resolution_hz=args.resolution_hz,
                         averages=args.averages, method=args.method, peak=args.peak, seed=args.seed)
    f, z = np.asarray(result.frequency_hz), np.asarray(result.zeta)
    if not np.all(np.isfinite(np.asarray(result.frf))):  # a traced check failed as NaN (cache on)
        raise RuntimeError("the linearised solve failed: its response is not finite (rerun with --no-cache "
                           "for the failing check's own message)")
    weight = None if result.point_weight is None else np.asarray(result.point_weight)
    zeta_std = None if zeta_std is None else np.asarray(zeta_std)
    route = result.route
    bad = [k + 1 for k in range(len(z)) if not np.isfinite(z[k])]
    if bad and not protocol.arrangements and args.specimen is None:
        lows, highs = bands
        where = ", ".join(f"mode {k} ({lows[k - 1]:.0f}-{highs[k - 1]:.0f} Hz)" for k in bad)
        cause = ("has no resonance peak of its own in its band: it has merged with the particle bed's "
                 "resonance, so no half-power damping exists there" if args.route == "linear" else
                 "shows no resonance peak in its band: merged with the bed's resonance, or too few lines "
                 "(refine --resolution-hz)")
        raise RuntimeError(f"{where} {cause}")
    # an unresolved mode (merged into the spheres' hump) reports its undamped coupled resonance, zeta null
    f = np.where(np.isfinite(f), f, coupled)
    out = {
        "structure": args.structure, "diameter_mm": args.diameter_mm, "packing": args.packing,
        "particle_mass_kg": particle_mass,
        "modes": [{"mode": k + 1, "frequency_hz": float(f[k]), "zeta": float(z[k]) if np.isfinite(z[k]) else None,
                   "zeta_std": None if zeta_std is None or not np.isfinite(zeta_std[k]) else float(zeta_std[k]),
                   "point_weight": None if weight is None else float(weight[k])} for k in range(len(z))],
        "route": route, "material": args.material, "calibrated": not args.uncalibrated,
        "closure": args.closure, "force_rms_n": float(level),
    }
    if args.specimen is not None:
        out.update({"structure_file": args.specimen.path, "measurement_point": args.point, "unresolved_modes": bad})
    if protocol.arrangements:
        out.update({"arrangement": args.arrangement, "measurement_point": args.point, "unresolved_modes": bad})
    # options of other specimens are left out of the configuration (the beam's hash is unchanged)
    specimen_only = ("arrangement", "point", "partial_fraction")
    config = {k: v for k, v in vars(args).items()
              if k not in ("func", "specimen") and not (k in specimen_only and v is None)}
    if args.specimen is not None:
        config["structure_file"] = args.specimen.table
    out.update(io.provenance(config))
    if args.out is not None:
        _damping_outputs(args, result, out)
    if args.json:
        print(json.dumps(out))
        return
    where = f", {args.arrangement} arrangement, point #{args.point}" if protocol.arrangements else ""
    print(f"{args.structure}{where}: particle mass {out['particle_mass_kg'] * 1e3:.1f} g ({route} route)")
    print(f"{'mode':>4} {'f (Hz)':>9} {'zeta':>9}" + (f" {'± std':>9}" if zeta_std is not None else ""))
    for m in out["modes"]:
        zeta = "unresolved" if m["zeta"] is None else f"{m['zeta']:9.5f}"
        std = "" if m["zeta_std"] is None else f" {m['zeta_std']:9.5f}"
        own = m["point_weight"] is not None and m["point_weight"] < 1.0
        print(f"{m['mode']:>4} {m['frequency_hz']:9.1f} {zeta:>9}{std}" + (" *" if own else ""))
    if zeta_std is not None:
        print("± std: the fitted closure's Laplace uncertainty, propagated by the delta method")
    if any(m["point_weight"] is not None and m["point_weight"] < 1.0 for m in out["modes"]):
        print("* no clear peak at the measurement point (the beds damp the mode into a flank): zeta from the "
              "mode's own coordinate, in part or in full (point_weight in --json; docs/MODEL.md §8)")


def _frf_csv(path, freqs, h, coherence=None):
    """frf.csv: the accelerance (and coherence) at every point, one column per quantity and point."""
    from pdjax import io

    names = ("accelerance_re_m_s2_per_n", "accelerance_im_m_s2_per_n") + (("coherence",) if coherence is not None
                                                                        else ())
    columns = [freqs]
    for i in range(h.shape[0]):
        columns += [h[i].real, h[i].imag] + ([coherence[i]] if coherence is not None else [])
    io.write_csv(path, ["frequency_hz"] + [f"{n}_point{i + 1}" for i in range(h.shape[0]) for n in names], columns)


def _linear_damping(args, bed, level, count, point):
    """``damping``'s linear route as one compiled function of the closure's parameters θ, with
    the fitted closure's ζ std by the delta method (docs/MODEL.md §13, §18; none for
    ``--uncalibrated``). With the cache on it is exported ahead of time (``pdjax.app.aot``):
    a repeat of the command loads it instead of tracing it. **Returns** ``(result, zeta_std
    or None, record)``: the result with a ``Damping``'s fields, the record with the concrete
    values built around it (``bands``, ``particle_mass_kg``, ``resonances_hz``: the coupled
    ones, for an unresolved mode; ``theta``: the closure's parameters)."""
    from types import SimpleNamespace

    import numpy as np

    from pdjax.app import aot, cache

    def result(out):  # the fields a Damping has that the command reads
        return SimpleNamespace(**out["damping"], coherences=None, route="linear"), out["zeta_std"]

    stem = None
    if cache.active() is not None:
        options = {k: v for k, v in vars(args).items() if k not in ("func", "specimen", "out", "json", "no_cache")}
        if args.specimen is not None:
            options["structure_file"] = args.specimen.table
        stem = aot.entry(cache.active(), "damping", options)
        hit = aot.load(stem)
        if hit is not None:
            record, exported = hit
            return *result(exported.call(np.asarray(record["theta"]))), record

    from pdjax import paper
    from pdjax.model.bands import resonances, search_bands
    from pdjax.model.response import damping
    from pdjax.tasks import calibration, closure_fit

    granular = args.closure == "granular"
    if args.uncalibrated:
        theta, covariance = np.zeros(0), None
    else:
        theta, covariance = (closure_fit if granular else calibration).shipped_covariance()
    system = _system(args, bed)
    bands = search_bands(system, count, _protocol(args).band_rule)
    record = {"bands": [list(map(float, b)) for b in bands], "particle_mass_kg": float(system.particle_mass),
              "resonances_hz": np.sort(resonances(system, count)).tolist(), "theta": np.asarray(theta).tolist()}
    iterations = closure_fit.SETTINGS["iterations"] if granular else 4
    specimen = paper.specimen(args.structure) if args.specimen is None else None  # concrete: checks run
    to_closure = closure_fit.to_closure if granular else calibration.from_unconstrained

    def run(t):
        sys_t = system if args.uncalibrated else _system(args, bed, to_closure(t), specimen)
        out = damping(sys_t, "linear", count, point - 1, bands, force_rms=level, iterations=iterations)
        return out.zeta, out

    def damping_with_std(t):
        if covariance is None:
            zeta_std, damped = None, run(t)[1]
        else:
            _, zeta_std, damped = calibration.delta_std(run, t, covariance, has_aux=True)
        fields = {k: getattr(damped, k) for k in ("frequency_hz", "zeta", "freqs", "frf", "point_weight", "frfs")}
        return {"damping": fields, "zeta_std": zeta_std}

    exported = None if stem is None else aot.save(stem, record, damping_with_std, theta)
    if exported is None:
        import equinox as eqx

        out = eqx.filter_jit(damping_with_std)(theta)
    else:
        out = exported.call(theta)
    return *result(out), record


def _damping_outputs(args, result, out):
    """``damping --out``: frf.uff (UFF58, one accelerance set per measurement point, coherence on
    the simulated test), frf.csv, damping.csv, provenance.json and frf.png, appearing together."""
    import os

    import numpy as np

    from pdjax import io, uff
    from pdjax.plot import frf_figure

    freqs, h = np.asarray(result.freqs), np.asarray(result.frfs)
    coherence = None if result.coherences is None else np.asarray(result.coherences)
    modes = out["modes"]
    title = (f"{args.structure}, {args.diameter_mm:g} mm {args.material}, packing {args.packing:g}: "
             f"{out['route']} route, {out['force_rms_n']:g} N RMS")

    def column(key):
        return [np.nan if m[key] is None else m[key] for m in modes]

    with io.staged_folder(args.out) as stage:  # the files appear together or not at all
        uff.write_frf(os.path.join(stage, "frf.uff"), freqs, h, coherence, description=title)
        _frf_csv(os.path.join(stage, "frf.csv"), freqs, h, coherence)
        io.write_csv(os.path.join(stage, "damping.csv"), ["mode", "frequency_hz", "zeta", "zeta_std", "point_weight"],
                     [[m["mode"] for m in modes]] + [column(k) for k in ("frequency_hz", "zeta", "zeta_std",
                                                                         "point_weight")])
        io.write_provenance(stage, out["config"])
        frf_figure(freqs, [(f"point #{k + 1}", h[k]) for k in range(h.shape[0])], title=title,
                   resonances_hz=[m["frequency_hz"] for m in modes], path=os.path.join(stage, "frf.png"))
    if not args.json:
        print(f"wrote frf.uff, frf.csv, damping.csv, {io.PROVENANCE}, frf.png to {args.out}", file=sys.stderr)


def _simulate(args):
    from pdjax import io
    from pdjax.model import excitation
    from pdjax.model.simulate import default_max_steps, simulate

    _check_simulate(args)
    bed = None if args.empty else _bed(args)
    system = _system(args, bed)
    kind = args.excitation
    if kind == "random":
        force = excitation.BandLimitedRandom(args.amplitude, args.band_hz, duration=args.duration + 1e-3,
                                             seed=args.seed)
    elif kind == "harmonic":
        force = excitation.Harmonic(args.amplitude, args.frequency_hz)
    elif kind == "sweep":
        force = excitation.SweptSine(args.amplitude, args.frequency_hz, args.f1_hz, args.duration)
    else:
        force = excitation.Impulse(args.amplitude, width=4.0 / args.sample_rate)  # resolved by the samples
    fs = args.sample_rate
    if not args.quiet:
        what = f"the paper's {args.structure}" if args.specimen is None else f"your {args.specimen.kind}"
        print(f"simulating {args.duration} s of {what} ({'empty' if bed is None else 'filled'}), "
              f"{kind} excitation ...", file=sys.stderr)
    max_steps = args.max_steps or default_max_steps(system, args.duration)
    r = simulate(system, force, args.duration, fs, max_steps=max_steps, progress=not args.quiet)
    config = {"structure": args.structure, "empty": args.empty, "diameter_mm": args.diameter_mm,
              "packing": args.packing, "material": args.material, "excitation": kind, "amplitude": args.amplitude,
              "duration_s": args.duration, "sample_rate_hz": fs, "seed": args.seed, "num_modes": args.num_modes,
              "frequency_hz": args.frequency_hz, "f1_hz": args.f1_hz, "band_hz": args.band_hz,
              "resolution_hz": args.resolution_hz, "max_steps": max_steps}
    if args.specimen is not None:
        config["structure_file"] = args.specimen.table
    columns = [r.ts, r.force]
    header = ["time_s", "force_n"]
    for i in range(r.displacement.shape[0]):
        header += [f"displacement_m_point{i + 1}", f"velocity_m_s_point{i + 1}", f"acceleration_m_s2_point{i + 1}"]
        columns += [r.displacement[i], r.velocity[i], r.acceleration[i]]
    with io.staged_folder(args.out) as stage:  # the files appear together or not at all
        _simulate_outputs(args, stage, r, config, header, columns)
    print(f"wrote timeseries.csv, frf.csv, {io.PROVENANCE}, ledger.json, frf.png to {args.out}")
    print("energy (J): " + ", ".join(f"{k} {float(v[-1]):.4e}" for k, v in r.ledger.items()))


def _simulate_outputs(args, out, r, config, header, columns):
    import os

    import numpy as np

    from pdjax import io
    from pdjax.model.frf import welch_h1
    from pdjax.plot import frf_figure

    kind, fs = args.excitation, args.sample_rate
    io.write_csv(os.path.join(out, "timeseries.csv"), header, columns)
    io.write_provenance(out, config)
    if kind == "impulse":  # one transient record, rectangular window (a hammer test)
        freqs, h, coh = welch_h1(r.acceleration, r.force, fs, len(r.ts), overlap=0.0, window="boxcar")
    else:
        freqs, h, coh = welch_h1(r.acceleration, r.force, fs, int(min(len(r.ts), round(fs / args.resolution_hz))))
    _frf_csv(os.path.join(out, "frf.csv"), freqs, h, coh)
    ledger = {k: float(v[-1]) for k, v in r.ledger.items()}
    io.write_json(os.path.join(out, "ledger.json"),
                  {**io.provenance(config), "energy_J": ledger, "stored_J": float(r.stored[-1]),
                   "max_ledger_residual": float(np.max(np.abs(r.ledger_residual()))),
                   "num_steps": int(r.num_steps)})
    lo, hi = {"random": (50.0, args.band_hz), "sweep": sorted((args.frequency_hz, args.f1_hz))}.get(kind,
                                                                                                (50.0, fs / 2))
    band = (freqs >= max(lo, 50.0)) & (freqs <= hi)  # only where the force has energy
    bed = "empty holes" if args.empty else f"{args.diameter_mm} mm {args.material}, packing {args.packing:.0%}"
    level = f"{args.amplitude:g} N {'RMS' if kind == 'random' else 'peak'}"
    frf_figure(freqs[band], [(f"point #{i + 1}", h[i][band]) for i in range(h.shape[0])],
               title=f"H1 accelerance, time domain, {kind} excitation, {level}; {bed}",
               path=os.path.join(out, "frf.png"))


#: Most output samples one ``simulate`` run may write (duration × sample rate): 2²⁴, 17 min at 16 kHz.
MAX_SAMPLES = 1 << 24


def _check_simulate(args):
    """Every ``simulate`` option checked before any work: one line naming the option."""
    from pdjax import io
    from pdjax._validate import check_range
    from pdjax.model.excitation import FORCE_RANGE

    _check_structure(args.structure)
    io.writable_folder(args.out)
    check_range(args.amplitude, "--amplitude", *FORCE_RANGE, unit="N")
    check_range(args.sample_rate, "--sample-rate", 1e3, 1e6, unit="Hz")
    check_range(args.duration, "--duration", 0.0, MAX_SAMPLES / args.sample_rate, lo_open=True, unit="s")
    nyquist = args.sample_rate / 2.0
    check_range(args.band_hz, "--band-hz", 0.0, nyquist, lo_open=True, unit="Hz (up to half --sample-rate)")
    check_range(args.frequency_hz, "--frequency-hz", 0.0, nyquist, lo_open=True, unit="Hz (up to half --sample-rate)")
    check_range(args.f1_hz, "--f1-hz", 0.0, nyquist, lo_open=True, unit="Hz (up to half --sample-rate)")
    check_range(args.resolution_hz, "--resolution-hz", 0.0, nyquist, lo_open=True, unit="Hz")
    check_range(args.num_modes, "--num-modes", 1, 40)
    check_range(args.seed, "--seed", 0, 2**32 - 1)
    if args.max_steps is not None:
        check_range(args.max_steps, "--max-steps", 1, 1e9, unit="steps")


def _reproduce(args):
    from pdjax import io
    from pdjax._validate import PdjaxInputError
    from pdjax.tasks.reproduce import reproduce

    def say(text):
        print(text, file=sys.stderr, flush=True)

    if args.leave_one_out and not args.recalibrate:
        raise PdjaxInputError("--leave-one-out refits the closure: use it with --recalibrate")
    io.writable_folder(args.out)
    reproduce(args.out, recalibrate=args.recalibrate, leave_one_out=args.leave_one_out,
              progress=None if args.quiet else say)


def _segment(args):
    from pdjax import io
    from pdjax._validate import PdjaxInputError, check_range
    from pdjax.tasks.segment import FREQUENCY_RANGE, GAMMA_RANGE, segment_dissipation

    check_range(args.frequency_hz, "--frequency-hz", *FREQUENCY_RANGE, unit="Hz")
    check_range(args.gamma, "--gamma (peak wall acceleration / g)", *GAMMA_RANGE, lo_open=True)
    check_range(args.hole_diameter_mm, "--hole-diameter-mm", 0.0, 50.0, lo_open=True, unit="mm")
    check_range(args.hole_diameter_mm - args.diameter_mm, "--hole-diameter-mm - --diameter-mm", 0.0, lo_open=True,
                unit="mm")
    modulus = None if args.contact_modulus is None else check_range(args.contact_modulus, "--contact-modulus", 0.0,
                                                                    1e12, lo_open=True, unit="Pa")
    if args.restitution is not None:
        from pdjax.bed.impact import restitution_table

        check_range(args.restitution, "--restitution", float(restitution_table()[1].min()), 1.0)
    if not 10 <= args.cycles <= 5000:
        raise PdjaxInputError(f"--cycles = {args.cycles} is outside the allowed range [10, 5000] (dimensionless)")
    bed = _bed(args)
    r = segment_dissipation(bed, args.frequency_hz, args.gamma, hole_diameter=args.hole_diameter_mm * 1e-3,
                            restitution=args.restitution, contact_modulus=modulus, cycles=args.cycles,
                            average_cycles=args.cycles // 2)
    config = {k: v for k, v in vars(args).items() if k not in ("func", "json", "config")}
    out = {**r, "frequency_hz": args.frequency_hz, "gamma": args.gamma, "diameter_mm": args.diameter_mm,
           "packing": args.packing, "material": args.material, **io.provenance(config)}
    if args.json:
        print(json.dumps(out))
        return
    print(f"hole segment, {args.diameter_mm} mm {args.material}, packing {args.packing}, wall vibrated at "
          f"{args.frequency_hz} Hz, {args.gamma} g (amplitude {r['amplitude_m'] * 1e9:.1f} nm)")
    print(f"dissipation per cycle per metre: {r['dissipation_per_cycle_per_m']:.4e} J/m "
          f"(impact {r['mechanisms']['impact']:.4e}, shear {r['mechanisms']['shear']:.1e}: a rigid translation "
          "does not shear the layers)")
    print(f"effective in-phase mass: {r['effective_mass_per_m']:.4f} kg/m (bed {r['bed_mass_per_m']:.4f} kg/m)")

def _optimise(args):
    import os

    from pdjax import io
    from pdjax._validate import PdjaxInputError
    from pdjax.app.study import describe, run_study

    def say(text):
        if not args.quiet:
            print(text, file=sys.stderr, flush=True)

    if args.config is not None and not os.path.exists(args.config):
        raise PdjaxInputError(f"config {args.config}: cannot read (No such file or directory)")
    io.writable_folder(args.out)
    with io.folder_lock(args.out, wait=False, what="pdjax optimise"):  # one study per folder (its checkpoint)
        record = run_study(args.out, args.config, resume=args.resume, progress=say)
    print(describe(record))


def _bench(args):
    from pdjax.app import bench

    def say(text):
        print(text, file=sys.stderr, flush=True)

    bench.main(quick=args.quick, json_path=args.json, say=None if args.quiet else say)


def _modes(args):
    import numpy as np

    from pdjax._validate import PdjaxInputError

    if args.count < 1 or args.count > 20:
        raise PdjaxInputError(f"--count = {args.count} is outside the allowed range [1, 20] (dimensionless)")
    from pdjax import paper

    if args.specimen is None:
        _check_structure(args.structure)
    structure = paper.specimen(args.structure) if args.specimen is None else args.specimen.structure
    f = np.asarray(structure.modes(args.count).omega[structure.rigid_modes:]) / (2.0 * math.pi)
    out = {"structure": args.structure, "frequencies_hz": [float(x) for x in f]}
    if args.specimen is not None:
        out["structure_file"] = args.specimen.path
    print(json.dumps(out) if args.json else "\n".join(f"{k + 1:>3} {x:10.2f} Hz" for k, x in enumerate(f)))


def _calibrate(args):
    from pdjax import io
    from pdjax._validate import PdjaxInputError, check_range
    from pdjax.tasks import calibration

    def say(text):
        if not args.quiet:
            print(text, file=sys.stderr, flush=True)

    if (args.measured is None) != (args.cases is None):
        raise PdjaxInputError("--measured FILE.uff and --cases CASES.toml go together")
    if args.measured is not None:
        if args.without is not None or args.leave_one_out or args.start is not None:
            raise PdjaxInputError("--without, --leave-one-out and --start apply to the Table-4 calibration, "
                                  "not to --measured")
        from pdjax.tasks import measured

        out = "out/calibrate" if args.out is None else args.out
        io.writable_folder(out)
        check_range(args.max_steps, "--max-steps", 1, 1000, unit="steps")
        measured.run(args.measured, args.cases, out, max_steps=args.max_steps, tol=args.tol, progress=say)
        print(f"wrote calibration.json, measured.csv, {io.PROVENANCE} to {out}")
        return
    result = calibration.run(args.out or calibration.RECORD, leave_one_out_refits=args.leave_one_out,
                             max_steps=args.max_steps, tol=args.tol, without=args.without, start=args.start,
                             progress=say)
    if args.without is not None:  # one refit of a leave-one-out: its prediction, the last stdout line
        print(json.dumps(result))


def _closure(args):
    import os

    from pdjax import io
    from pdjax._validate import PdjaxInputError, check_range
    from pdjax.bed.closure import granular_record

    def say(text):
        if not args.quiet:
            print(text, file=sys.stderr, flush=True)

    if args.force_rms is not None and not args.refit:
        raise PdjaxInputError(f"--force-rms = {args.force_rms:g} N needs --refit (the shipped fit is at "
                              f"{granular_record()['force_rms_n']:g} N RMS)")
    if args.refit:
        from pdjax.model.excitation import FORCE_RANGE
        from pdjax.tasks import closure_fit

        level = closure_fit.TEST_LEVEL_N if args.force_rms is None else args.force_rms
        check_range(level, "--force-rms", *FORCE_RANGE, unit="N RMS")
        check_range(args.steps, "--steps", 1, 100, unit="steps")
        if os.path.isdir(args.out):
            raise PdjaxInputError(f"--out = {args.out!r} is a folder: name the record's file (.json)")
        io.writable_folder(os.path.dirname(os.path.abspath(args.out)), "--out")
        rec = closure_fit.run(args.out, steps=args.steps, force_rms=level, progress=say)
    else:
        rec = granular_record()
    out = {"parameters": rec["parameters"], "score": rec["score"], "force_rms_n": rec["force_rms_n"],
           "lift_coefficient": rec["lift_coefficient"], "host_damping": rec["host_damping"],
           "withheld_predictions": rec["withheld_predictions"]}
    if args.json:
        print(json.dumps(out))
        return
    for name, p in out["parameters"].items():
        flag = "  AT BOUND" if p["at_bound"] else ""
        print(f"{name:>13} = {p['value']:.4g} ± {p['std']:.2g} {p['unit']}  "
              f"(range {p['lower']:g}-{p['upper']:g}){flag}")
        print(f"{'':>15}{p['meaning']}")
    by = ", ".join(f"{d} mm {v:.3f}" for d, v in out["score"]["by_diameter"].items())
    print(f"score (mean |log10|) overall {out['score']['overall']:.3f}: {by}; at {out['force_rms_n']:g} N RMS")


def _amplitude(args):
    from pdjax import io
    from pdjax.tasks import amplitude

    levels = amplitude.DEFAULT_LEVELS if args.levels is None else amplitude.levels_from_text(args.levels)
    io.writable_folder(args.out)

    def say(i, n, force):
        if not args.quiet:
            print(f"  [{i}/{n}] {force:.3g} N", file=sys.stderr, flush=True)

    result = amplitude.curves(args.structure, args.diameter_mm, args.packing, levels, material=args.material,
                              progress=say, specimen=args.specimen)
    import os

    with io.staged_folder(args.out) as stage:  # both files or neither
        io.write_json(os.path.join(stage, "amplitude.json"), result)
        amplitude.plot(result, os.path.join(stage, "amplitude.png"))
    if args.json:
        print(json.dumps(result))
        return
    print(f"{'force N':>9} {'Γrms g':>7} {'χ':>6} " + " ".join(f"{'ζ' + str(m['mode']):>8}" for m in result["modes"]))
    for i, force in enumerate(result["force_rms_n"]):
        print(f"{force:9.3g} {result['gamma_rms'][i]:7.2f} {result['lifted_fraction'][i]:6.3f} "
              + " ".join("merged".rjust(8) if m["zeta"][i] is None else f"{m['zeta'][i]:8.4f}"
                         for m in result["modes"]))
    print(f"wrote {args.out}/amplitude.json and amplitude.png")


def _numbers(option, text, low, high, unit, lo_open=False):
    """A comma-separated ``option`` value: a list of numbers each in [low, high] ``unit`` (one
    line naming the option otherwise)."""
    from pdjax._validate import PdjaxInputError, check_range

    try:
        values = [float(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        raise PdjaxInputError(f"{option} = {text!r} must be comma-separated numbers "
                              f"({unit or 'dimensionless'})") from None
    if not values:
        raise PdjaxInputError(f"{option} = {text!r} names no value")
    for v in values:
        check_range(v, option, low, high, lo_open=lo_open, unit=unit)
    if len(set(values)) != len(values):
        raise PdjaxInputError(f"{option} = {text!r} repeats a value")
    return values


def _sweep(args):
    import os

    from pdjax import io
    from pdjax._validate import PdjaxInputError
    from pdjax.bed.material import DIAMETER_RANGE
    from pdjax.model.excitation import FORCE_RANGE
    from pdjax.tasks import sweep
    from pdjax.tasks.calibration import SETTINGS

    _check_structure(args.structure)
    _check_material(args.material)
    diameters = _numbers("--diameter-mm", args.diameter_mm, DIAMETER_RANGE[0] * 1e3, DIAMETER_RANGE[1] * 1e3, "mm")
    packings = _numbers("--packing", args.packing, 0.0, 1.0, "", lo_open=True)
    swept = args.force_rms is not None
    forces = _numbers("--force-rms", args.force_rms, *FORCE_RANGE, "N RMS") if swept else [SETTINGS["force_rms_n"]]
    count = len(diameters) * len(packings) * len(forces)
    if count > sweep.MAX_DESIGNS:
        raise PdjaxInputError(f"the sweep has {count} designs, more than the allowed {sweep.MAX_DESIGNS}: "
                              "give fewer values")
    io.writable_folder(args.out)

    def say(done, total, seconds):
        if not args.quiet:
            width = 30
            bar = "#" * round(width * done / total)
            eta = seconds / done * (total - done)
            print(f"\r  [{bar:<{width}}] {done}/{total} designs, {seconds:.0f} s, {eta:.0f} s left",
                  end="\n" if done == total else "", file=sys.stderr, flush=True)

    values = sweep.sweep(args.structure, diameters, packings, forces, args.material, progress=say)
    config = {"structure": args.structure, "material": args.material, "diameter_mm": diameters,
              "packing": packings, "force_rms_n": forces, "closure": "contact (calibrated)",
              "resolution_hz": sweep.RESOLUTION_HZ, "iterations": sweep.ITERATIONS}
    meta = io.provenance(config)
    attrs = {"pdjax_version": meta["pdjax_version"], "config_hash": meta["config_hash"],
             "config": json.dumps(config, sort_keys=True)}
    ds = sweep.dataset(values, diameters, packings, forces, attrs, swept)
    table = ds.to_dataframe().reset_index()
    with io.staged_folder(args.out) as stage:  # the set appears together or not at all
        ds.to_netcdf(os.path.join(stage, "sweep.nc"), engine="scipy")
        io.write_csv(os.path.join(stage, "sweep.csv"), list(table.columns), [table[c].to_numpy() for c in table])
        io.write_provenance(stage, config)
    print(f"wrote sweep.nc, sweep.csv and {io.PROVENANCE} to {args.out} ({count} designs)")


def _pair(text):
    """``--without D_MM,THETA``: two numbers."""
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        return tuple(float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not D_MM,THETA (two numbers, e.g. 0.5,1.0)") from None


def _closure_json(text):
    """``--start JSON``: an object of the closure's three parameters."""
    try:
        value = json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        value = None
    if not isinstance(value, dict) or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                              for v in value.values()):
        raise argparse.ArgumentTypeError(f"{text[:80]!r} is not a JSON object of numbers, e.g. "
                                         '\'{"contact_modulus": 1.6e8, "restitution": 0.5, "pressure_scale": 1.0}\'')
    return value


class _Parser(argparse.ArgumentParser):
    """One-line errors (exit 2); no abbreviated long options (``--conf`` is an error, not
    ``--config``). ``options`` records what ``add_argument`` returned: the table from which
    ``--config`` keys and their types are checked (``config_options``)."""

    def __init__(self, *args, **kwargs):
        self.options = []
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def add_argument(self, *args, **kwargs):
        action = super().add_argument(*args, **kwargs)
        self.options.append(action)
        return action

    def error(self, message):  # one line, exit 2
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def config_options(parser):
    """{key: (type, choices)} of the options a ``--config`` file of ``parser``'s command may
    set: every long option but --help and --config, key its name without ``--`` and with
    ``_`` for ``-``; a flag (no value) is ``bool``, an option without ``type`` ``str``."""
    table = {}
    for action in parser.options:
        names = [n for n in action.option_strings if n.startswith("--")]
        if not names or action.dest in ("help", "config") or action.default == argparse.SUPPRESS:
            continue
        kind = bool if action.nargs == 0 else (action.type or str)
        if kind not in (bool, int, float, str):  # parsed from text by its own function: command line only
            continue
        table[names[0][2:].replace("-", "_")] = (kind, action.choices)
    return table


def _bed_args(p):
    """--config and the particle bed's options (diameter, packing, material)."""
    p.add_argument("--config", metavar="FILE.toml",
                   help="TOML file of option values (keys as the long options, with _ for -); flags override it")
    p.add_argument("--diameter-mm", type=float, default=0.5, help="particle diameter, mm (default 0.5)")
    p.add_argument("--packing", type=float, default=1.0, help="volumetric packing ratio Θ in (0, 1] (default 1)")
    p.add_argument("--material", default="tungsten_carbide",
                   help="tungsten_carbide (default), stainless_steel or aluminium")


def _model_args(p):
    _bed_args(p)
    p.add_argument("--structure", default="beam", help="beam (the paper's test beam); damping also takes plate")
    p.add_argument("--num-modes", type=int, default=6, help="elastic modes in the model (default 6; plate 12)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random excitation (default 0)")


def _command(sub, commands, name, summary, description):
    """Add subcommand ``name``: ``summary`` in ``pdjax --help``, ``description`` in its own."""
    p = sub.add_parser(name, help=summary, description=description)
    commands[name] = p
    return p


def build_parser():
    from pdjax.io import version

    parser = _Parser(prog="pdjax", description="Differentiable models of particle damping in beams and "
                     "plates: predictions, simulated tests, calibration, sweeps and design optimisation on the "
                     "reference paper's specimens. 'pdjax COMMAND --help' describes a command and its options.")
    parser.add_argument("--version", action="version", version=f"pdjax {version()}",
                        help="print pdjax's version and exit")
    parser.add_argument("--no-cache", action="store_true",
                        help="no persistent compilation cache (default: on, in $XDG_CACHE_HOME/pdjax/jax or "
                             "~/.cache/pdjax/jax; PDJAX_CACHE_DIR moves it, PDJAX_NO_CACHE=1 turns it off)")
    parser.set_defaults(specimen=None)  # a structure file's Specimen (--config), else the paper's --structure
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    parser.commands = commands = {}  # name: subcommand parser
    p = _command(sub, commands, "audit", "magnitude audit of each damping mechanism on the paper's beam",
                 "Magnitude audit on the paper's beam (tungsten carbide, Θ = 100 %, each measured size): "
                 "the damping ratio each mechanism alone gives, shear by eq. (9) and the equivalent-sphere "
                 "absorbers, under the solid contact and the calibrated closure, beside the measured one.")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(func=_audit)

    p = _command(sub, commands, "reproduce", "the paper's beam experiments end to end: Table 4, metric, figures",
                 "Reproduce the paper's beam experiments: Table 4 predicted beside measured and theory, the "
                 "error metric, the trends and the figures, written to --out.")
    p.add_argument("--out", default="out/reproduce", help="output folder (default out/reproduce)")
    p.add_argument("--recalibrate", action="store_true", help="refit the closure instead of loading the shipped fit")
    p.add_argument("--leave-one-out", action="store_true",
                   help="with --recalibrate: also refit without each configuration (about 6x longer)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=_reproduce)

    p = _command(sub, commands, "calibrate", "refit the bed closure to Table 4 or to your own measured FRFs",
                 "Fit the closure (contact modulus, restitution, pressure scale) by L-BFGS to the visible "
                 "Table-4 damping ratios through the linearised model, with its Laplace uncertainty, and write "
                 "the record (docs/MODEL.md §13); with --measured FILE.uff --cases CASES.toml, to the half-power "
                 "damping of your own measured FRFs instead, writing calibration.json, measured.csv and "
                 "provenance.json to --out. Takes minutes; run with EQX_ON_ERROR=nan, as "
                 "optimise/calibrate.py and `pdjax reproduce --recalibrate` do.")
    p.add_argument("--leave-one-out", action="store_true",
                   help="also refit without each configuration and predict it (each refit in a fresh process)")
    p.add_argument("--out", default=None,
                   help="where to write the record (default pdjax/data/calibration.json); with --measured, the "
                        "output folder (default out/calibrate)")
    p.add_argument("--measured", metavar="FILE.uff", default=None,
                   help="fit to your own measured FRFs instead: a universal file (dataset 58) of accelerance, "
                        "mobility or receptance, with --cases")
    p.add_argument("--cases", metavar="CASES.toml", default=None,
                   help="with --measured: which configuration each FRF set measures ([[case]] tables of set or "
                        "name, diameter_mm, packing; see pdjax.tasks.measured)")
    p.add_argument("--max-steps", type=int, default=40, help="L-BFGS steps at most (default 40)")
    p.add_argument("--tol", type=float, default=1e-7, help="stop when the loss improves by less (default 1e-7)")
    p.add_argument("--without", metavar="D_MM,THETA", type=_pair, default=None,
                   help="refit without this configuration and print its prediction as JSON (one leave-one-out "
                        "refit; writes nothing)")
    p.add_argument("--start", metavar="JSON", type=_closure_json, default=None,
                   help="starting closure as a JSON object of contact_modulus, restitution, pressure_scale "
                        "(default: 1.6e8 Pa, 0.5, 1)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=_calibrate)

    p = _command(sub, commands, "bench", "benchmarks: prediction, sweep, gradient, memory, NumPy/SciPy ratio, scaling",
                 "Time the prediction, a design sweep and its gradient, memory, the NumPy/SciPy reference "
                 "loop and the scaling with model size, on this machine.")
    p.add_argument("--json", metavar="OUT", help="write the figures to OUT (JSON) and OUT with .md (table)")
    p.add_argument("--quick", action="store_true", help="tiny mode: reduced grid and sizes (seconds, for tests)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=_bench)

    p = _command(sub, commands, "damping", "calibrated modal damping ratios of the paper's beam or plate",
                 "Modal damping ratios of the paper's beam (modes 1-5) or plate (modes 1-8) with particle-filled "
                 "holes, under the calibrated closure: by the linearised model (default) or a simulated test "
                 "and a fitted H1 FRF. Options may come from --config FILE.toml.")
    _model_args(p)
    p.set_defaults(num_modes=None)
    p.add_argument("--arrangement", default=None,
                   help="plate only: full (every hole, default) or partial (3 holes each way around the "
                        "excitation, over --partial-fraction of their length)")
    p.add_argument("--partial-fraction", type=float, default=None,
                   help="plate, partial arrangement only: filled fraction of each hole's length (default 0.8, "
                        "which holds the measured 402 g; the paper prints 3/5, docs/MODEL.md §11)")
    p.add_argument("--point", type=int, default=None,
                   help="plate only: measurement point #1-#4 whose FRF gives the damping (default 2)")
    p.add_argument("--route", choices=("linear", "frf"), default="linear",
                   help="linear: calibrated linearised model, the prediction route (default, seconds); "
                        "frf: simulate the test in the time domain and fit the H1 (tens of seconds)")
    p.add_argument("--force-rms", type=float, default=None,
                   help="test level: random force RMS over 0-6.4 kHz, N (default: the closure's, 0.5 for contact, "
                        "the paper's 10 for granular)")
    p.add_argument("--closure", choices=("contact", "granular"), default="contact",
                   help="contact: the calibrated equivalent-sphere closure at 0.5 N (default); granular: seated "
                        "columns that lift off, fitted at the paper's 10 N on the linear route (docs/MODEL.md §18)")
    p.add_argument("--uncalibrated", action="store_true", help="the model's physical defaults, not the fitted closure")
    p.add_argument("--resolution-hz", type=float, default=1.0, help="FRF line spacing, Hz (default 1)")
    p.add_argument("--averages", type=int, default=2, help="FRF averages (default 2)")
    p.add_argument("--method", choices=("periodic", "random"), default="periodic",
                   help="periodic random multisine (default, leakage-free) or continuous random with Hann windows")
    p.add_argument("--peak", choices=("fit", "lines"), default="fit",
                   help="half-power of a least-squares single-mode fit (default) or of interpolated line crossings")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="also write frf.uff (UFF58 accelerance at every measurement point, for test-lab "
                        "software), frf.csv, damping.csv, provenance.json and frf.png to DIR")
    p.set_defaults(func=_damping)

    p = _command(sub, commands, "simulate", "time series, FRF and energy ledger of one run, with a plot",
                 "Simulate the paper's beam (empty or particle-filled) in the time domain under one "
                 "excitation; write timeseries.csv, frf.csv (H1), provenance.json, ledger.json (energy ledger) "
                 "and frf.png to --out. Options may come from --config FILE.toml.")
    _model_args(p)
    p.add_argument("--empty", action="store_true", help="no particles (the empty drilled beam)")
    p.add_argument("--excitation", choices=("random", "harmonic", "sweep", "impulse"), default="random",
                   help="force at the drive point: band-limited random (default), harmonic, linear sweep "
                        "(--frequency-hz to --f1-hz) or impulse (a hammer test)")
    p.add_argument("--amplitude", type=float, default=10.0, help="force: RMS (random) or peak, N (default 10)")
    p.add_argument("--frequency-hz", type=float, default=1000.0,
                   help="harmonic frequency / sweep start, Hz (default 1000)")
    p.add_argument("--f1-hz", type=float, default=6400.0, help="sweep end frequency, Hz (default 6400)")
    p.add_argument("--band-hz", type=float, default=6400.0, help="random excitation band, Hz (default 6400)")
    p.add_argument("--duration", type=float, default=0.5, help="simulated time, s (default 0.5)")
    p.add_argument("--sample-rate", type=float, default=16384.0, help="output sample rate, Hz (default 16384)")
    p.add_argument("--resolution-hz", type=float, default=4.0, help="FRF line spacing, Hz (default 4)")
    p.add_argument("--out", default="out/simulate", help="output folder (default out/simulate)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="solver step budget (default: 100 steps per period of the fastest mode or contact)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=_simulate)

    p = _command(sub, commands, "segment", "dissipation per cycle per metre of a hole segment whose wall is "
                                            "vibrated across the hole (reduced model; DEM reference in validation/dem)",
                 "Dissipation per cycle per metre of a particle-filled hole segment whose wall is vibrated "
                 "harmonically across the hole (reduced model; the DEM reference is in validation/dem). "
                 "Options may come from --config FILE.toml.")
    _bed_args(p)
    p.add_argument("--frequency-hz", type=float, default=None,
                   help="wall vibration frequency f, Hz (required: here or in --config)")
    p.add_argument("--gamma", type=float, default=None,
                   help="peak wall acceleration Γ = A(2πf)²/g (required: here or in --config)")
    p.add_argument("--hole-diameter-mm", type=float, default=6.0, help="hole diameter, mm (default 6)")
    p.add_argument("--restitution", type=float, default=None,
                   help="restitution of the particle-wall contacts (default: the calibrated closure)")
    p.add_argument("--contact-modulus", type=float, default=None,
                   help="modulus of the particle-wall contacts E_c, Pa (default: the calibrated closure)")
    p.add_argument("--cycles", type=int, default=120, help="periods simulated; the last half is averaged")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_segment)
    p.needs = ("frequency_hz", "gamma")  # required, from the command line or --config

    p = _command(sub, commands, "optimise", "gradient-based design of the beam's (default) or plate's particle dampers",
                 "Gradient-based design of the particle dampers of the paper's beam (default) or plate: a "
                 "study configured by a TOML file, with checkpoints; writes result.json, result.csv and "
                 "figures to --out.")
    p.add_argument("--config", metavar="FILE.toml", default=None,
                   help="study configuration (keys and defaults: optimise/beam.toml; structure = \"plate\": "
                        "optimise/plate.toml)")
    p.add_argument("--out", default="out/optimise", help="output folder (default out/optimise)")
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.eqx")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=_optimise, own_config=True)

    p = _command(sub, commands, "closure", "the granular closure's fitted parameters, their ranges and score",
                 "The granular closure (docs/MODEL.md §18): each fitted parameter with its 1σ, the range fixed "
                 "before fitting, unit, meaning and source, and the fit's score on the visible Table-4 rows at the "
                 "paper's 10 N RMS test level. --refit fits it again (minutes).")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--refit", action="store_true", help="refit to the visible Table-4 rows and write --out")
    p.add_argument("--out", default="pdjax/data/granular.json",
                   help="with --refit: where to write the record (default pdjax/data/granular.json)")
    p.add_argument("--steps", type=int, default=10, help="with --refit: Levenberg-Marquardt steps at most (default 10)")
    p.add_argument("--force-rms", type=float, default=None,
                   help="with --refit: the random force's RMS to fit at, N (default the paper's level, 10 N)")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=_closure)

    p = _command(sub, commands, "amplitude", "damping against the random force level, per mode, with the bed's regime",
                 "Modal damping of the paper's beam (default) or plate with particle-filled holes under the "
                 "granular closure at a series of random-force levels (N RMS over 0-6.4 kHz), with the bed's RMS "
                 "wall acceleration and lifted fraction; writes amplitude.json and amplitude.png to --out.")
    _bed_args(p)
    p.add_argument("--structure", default="beam", help="beam (default) or plate (every hole filled)")
    p.add_argument("--levels", metavar="N1,N2,...", default=None,
                   help="force levels, N RMS, comma-separated (default 8 log-spaced over 0.1-30 N)")
    p.add_argument("--out", default="out/amplitude", help="output folder (default out/amplitude)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress messages")
    p.set_defaults(func=_amplitude)

    p = _command(sub, commands, "sweep", "damping over a grid of designs, labelled (netCDF) and tidy (CSV)",
                 "Modal damping, its uncertainty (the calibrated closure's, delta method) and the resonance "
                 "frequency at every measurement point and mode of the paper's beam (default) or plate, for "
                 "every combination of particle diameter, packing and (optionally) force level, on the linear "
                 "route under the calibrated contact closure; writes sweep.nc (an xarray Dataset: zeta, "
                 "zeta_std, frequency_hz over diameter_mm, packing, [force_rms_n,] point, mode), sweep.csv "
                 "(the same, one row per value) and provenance.json to --out.")
    p.add_argument("--diameter-mm", metavar="D1,D2,...", required=True, help="particle diameters, mm, comma-separated")
    p.add_argument("--packing", metavar="P1,P2,...", required=True, help="packing ratios Θ in (0, 1], comma-separated")
    p.add_argument("--force-rms", metavar="F1,F2,...", default=None,
                   help="random force levels, N RMS, comma-separated (a dimension of the result; default the "
                        "calibration's 0.5 N, no such dimension)")
    p.add_argument("--material", default="tungsten_carbide", help="particle material (default tungsten_carbide)")
    p.add_argument("--structure", default="beam", help="beam (default) or plate (every hole filled)")
    p.add_argument("--out", default="out/sweep", help="output folder (default out/sweep)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_sweep)

    p = _command(sub, commands, "modes", "natural frequencies of the drilled structure with empty holes",
                 "Natural frequencies of the paper's drilled beam or plate, or of your own structure "
                 "(--config FILE.toml), with empty holes.")
    p.add_argument("--config", metavar="FILE.toml",
                   help="TOML file: your own structure ([structure], [[holes]]: pdjax.tasks.structure_file) or "
                        "option values")
    p.add_argument("--structure", default="beam", help="beam (the paper's test beam) or plate (its test plate)")
    p.add_argument("--count", type=int, default=5, help="number of elastic modes (default 5)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_modes)
    return parser


def apply_config(parser, args, argv):
    """``args`` (``argv`` parsed by ``parser``) with ``--config FILE.toml`` applied, whatever
    spelling argparse accepted (``--config F``, ``--config=F``): the file's values become the
    command's defaults and ``argv`` is parsed again, so the flags on the command line override
    them. A command with ``own_config`` (optimise) reads its file itself. **Raises**
    ``PdjaxInputError`` naming the file and the key."""
    command = parser.commands.get(args.command)
    if command is None:
        return args
    if getattr(args, "config", None) is not None and not getattr(args, "own_config", False):
        from pdjax import io
        from pdjax.app.config import read_options

        table, defaults = io.read_toml(args.config), {}
        options = config_options(command)
        if any(k in table for k in ("structure", "holes", "bed")):  # your own structure (pdjax.tasks.structure_file)
            from pdjax.tasks import structure_file

            specimen = structure_file.from_table(table, args.config)
            defaults = {"specimen": specimen, "structure": specimen.kind,
                        **structure_file.bed_defaults(args.config, table)}
            table = {k: v for k, v in table.items() if k not in structure_file.TABLES}
        command.set_defaults(**defaults, **read_options(args.config, options, table))
        args = parser.parse_args(argv)
    missing = [name for name in getattr(command, "needs", ()) if getattr(args, name) is None]
    if missing:
        command.error("the following arguments are required: "
                      + ", ".join("--" + name.replace("_", "-") for name in missing))
    return args


def _process_settings():
    """The process-wide settings the command line makes (a library import makes none): one
    OpenBLAS thread unless ``OPENBLAS_NUM_THREADS`` is set (read when NumPy loads OpenBLAS, so
    before anything imports NumPy; its threads fight XLA's for the cores, docs/MODEL.md §16)
    and JAX's float64 mode (pdjax computes in double precision)."""
    import os

    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import jax

    jax.config.update("jax_enable_x64", True)


def main(argv=None):
    """Run the ``pdjax`` command line on ``argv`` (default ``sys.argv[1:]``); **returns** the
    exit status: 0, 2 for an error (one line on stderr), 130 when interrupted."""
    _process_settings()
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    try:
        args = apply_config(parser, args, argv)
    except ValueError as exc:  # PdjaxInputError: the --config file, one line naming it and the key
        print(f"pdjax {args.command}: error: {exc}", file=sys.stderr)
        return 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    import contextlib

    from pdjax.app import cache

    if _cacheable_library_checks(args) and not cache.disabled(args.no_cache) and "equinox" not in sys.modules:
        # the libraries' own run-time checks (lineax's solves in the fixed point's implicit
        # derivative) fail as NaN too, so the executable has no host callback and is cached;
        # equinox reads this once, when imported (a failed solve is caught below, in _damping)
        os.environ.setdefault("EQX_ON_ERROR", "nan")
    from pdjax._validate import traced_checks_as

    try:
        # with the cache on, no host callbacks (cannot be cached): for this command only
        with traced_checks_as("nan") if cache.enable(args.no_cache) else contextlib.nullcontext():
            args.func(args)
    except KeyboardInterrupt:  # Ctrl-C: one line; the study's checkpoint is whole (written atomically)
        again = " (continue with --resume)" if args.command == "optimise" else ""
        print(f"pdjax {args.command}: interrupted{again}", file=sys.stderr)
        return 130
    except Exception as exc:  # one line, no traceback; PdjaxInputError (bad input) among them
        text = str(exc).strip()
        message = _first_meaningful_line(text) if text else type(exc).__name__
        failed_solve = type(exc).__name__ == "SimulationError" or message.startswith("the solve")
        if failed_solve and hasattr(args, "packing"):  # name the failing configuration
            message += (f" [configuration: structure={args.structure}, material={args.material}, "
                        f"diameter_mm={args.diameter_mm}, packing={args.packing}]")
        print(f"pdjax {args.command}: error: {message}", file=sys.stderr)
        return 2
    return 0


def _cacheable_library_checks(args):
    """True for the command whose compiled function is worth caching with the libraries' checks
    as NaN: ``damping`` on the linear route (it reports a non-finite response as a failed
    solve, ``_damping``)."""
    return args.command == "damping" and getattr(args, "route", None) == "linear"


def _first_meaningful_line(text):
    """The line of an error that says what is wrong (equinox wraps its message in stack text)."""
    for line in text.splitlines():  # "equinox.EquinoxRuntimeError: …" (filter_jit), "_EquinoxRuntimeError: …" (jit)
        if "EquinoxRuntimeError:" in line:
            return line.split("EquinoxRuntimeError:", 1)[1].strip()
    return text.splitlines()[0]


if __name__ == "__main__":
    sys.exit(main())
