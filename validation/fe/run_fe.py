"""Solid-element modal reference for the drilled beam, plate and a user cantilever.

    python validation/fe/run_fe.py --out validation/fe/results             # everything (~1 h on 1 core)
    python validation/fe/run_fe.py --out /tmp/fe --case beam --levels 0    # one case, coarsest mesh
    python validation/fe/run_fe.py --out /tmp/fe --scale 2                 # every case, sizes ×2 (quick)
    python validation/fe/run_fe.py --out validation/fe/results --table     # print the tables from the results

Each case is meshed at three refinements (element sizes ``SIZES`` × ``--scale``), solved
with quadratic tetrahedra (``solid.py``) and written to ``OUT/<case>.json`` with its
provenance; the modes of each family are Richardson-extrapolated over the three meshes.
``--compare`` (on by default with every case) writes ``OUT/pdjax.json``: pdjax's own beam,
plate and cantilever frequencies for the same specimens. See validation/fe/README.md.
"""

import argparse
import json
import math
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import solid  # noqa: E402

MM = 1e-3
#: Element sizes (m) of the three refinements, coarse to fine: the bars' section size and
#: layer length along the bar (the holes' walls get half, at least 8 chords round a hole), and
#: the plate's size away from the holes (half on their walls). Successive sizes differ by 1.25.
SIZES = {"bar": (12.0 * MM, 9.6 * MM, 7.68 * MM), "plate": (6.0 * MM, 4.8 * MM, 3.84 * MM)}
LAYER_FACTOR = 1.0


def _holes(laterals, diameter=6 * MM, offset=0.0):
    return tuple(solid.Hole(diameter, lat, offset) for lat in laterals)


CASES = {
    "beam": dict(kind="bar", title="The paper's beam, drilled (free-free)", length=0.5, width=0.05, height=0.015,
                 holes=_holes((-12.5 * MM, 0.0, 12.5 * MM)), clamp=False, count=22, bending=6),
    "beam_solid": dict(kind="bar", title="The paper's beam, undrilled (free-free)", length=0.5, width=0.05,
                       height=0.015, holes=(), clamp=False, count=22, bending=6),
    "plate": dict(kind="plate", title="The paper's plate, drilled (free)", side=0.3, thickness=0.013,
                  axes=(-90 * MM, -30 * MM, 30 * MM, 90 * MM), diameter=6 * MM, per_class=5, elastic=8),
    "plate_solid": dict(kind="plate", title="The paper's plate, undrilled (free)", side=0.3, thickness=0.013,
                        axes=(), diameter=6 * MM, per_class=5, elastic=8),
    "cantilever": dict(kind="bar", title="User cantilever 400 x 40 x 20 mm, two 6 mm holes (clamped at x = 0)",
                       length=0.4, width=0.04, height=0.02, holes=_holes((-10 * MM, 10 * MM)), clamp=True,
                       count=20, bending=6),
    "cantilever_solid": dict(kind="bar", title="User cantilever 400 x 40 x 20 mm, undrilled (clamped at x = 0)",
                             length=0.4, width=0.04, height=0.02, holes=(), clamp=True, count=20, bending=6),
}
#: Rigid-body modes are those below this frequency (Hz); the elastic ones start above 300 Hz.
RIGID_HZ = 1.0
#: The plate's symmetry classes: (x = 0 plane, y = 0 plane); all antisymmetric about the
#: mid-plane (the flexural modes). "s": symmetric, "a": antisymmetric.
PLATE_CLASSES = ("ss", "sa", "as", "aa")
_KIND = {"s": "symmetric", "a": "antisymmetric"}


def log(msg):
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", flush=True)


def versions():
    import gmsh
    import scipy
    import skfem

    return {"gmsh": gmsh.__version__, "scikit-fem": skfem.__version__, "numpy": np.__version__,
            "scipy": scipy.__version__, "python": platform.python_version(), "machine": platform.machine()}


def _provenance(config):
    from pdjax.io import provenance

    out = provenance(config)
    out.update(versions())
    out["command"] = "python validation/fe/run_fe.py " + " ".join(sys.argv[1:])
    out["date_utc"] = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    return out


def _config(name, spec, sizes):
    cfg = {"case": name, "sizes_m": list(sizes)}
    for k, v in spec.items():
        if k == "holes":
            v = [{"diameter_m": h.diameter, "lateral_m": h.lateral, "offset_m": h.offset} for h in v]
        cfg[k] = list(v) if isinstance(v, tuple) else v
    cfg["material"] = {"youngs_pa": solid.STEEL.youngs, "poisson": solid.STEEL.poisson,
                       "density_kg_m3": solid.STEEL.density}
    return cfg


def _mass(basis, mass):
    """Mass of the meshed solid (kg): uᵀMu for a unit translation in z."""
    u = (solid.dof_components(basis) == 2).astype(float)
    return float(u @ (mass @ u))


# --------------------------------------------------------------------------- bars
def run_bar(spec, size):
    t0 = time.perf_counter()
    mesh = solid.beam_mesh(spec["length"], spec["width"], spec["height"], spec["holes"], size=size,
                           layer_length=LAYER_FACTOR * size)
    t1 = time.perf_counter()
    basis, k, m = solid.assemble(mesh)
    fixed = solid.dofs_on_plane(basis, "x", 0.0, "xyz") if spec["clamp"] else np.array([], dtype=int)
    t2 = time.perf_counter()
    freqs, modes = solid.eigenmodes(k, m, spec["count"], fixed)
    t3 = time.perf_counter()
    labels, shares = solid.beam_families(basis, modes, spec["length"], spec["width"], spec["height"])
    energy = solid.component_energy(basis, m, modes)
    rows = []
    for f, lab, s, e in zip(freqs, labels, shares, energy):
        rows.append({"frequency_hz": float(f), "family": "rigid" if abs(f) < RIGID_HZ else lab,
                     "family_shares": dict(zip(solid.FAMILIES, np.round(s, 4).tolist())),
                     "energy_xyz": np.round(e, 4).tolist()})
    counts = {}
    for r in rows:
        counts[r["family"]] = counts.get(r["family"], 0) + 1
        r["index"] = counts[r["family"]]
    level = {"size_m": size, "hole_size_m": 0.5 * size, "layer_length_m": LAYER_FACTOR * size,
             "nodes": int(mesh.doflocs.shape[1]), "vertices": int(mesh.p.shape[1]), "elements": int(mesh.t.shape[1]),
             "dofs": int(basis.N), "free_dofs": int(basis.N - len(fixed)), "stiffness_nnz": solid.nonzeros(k),
             "mass_kg": _mass(basis, m), "volume_m3": solid.mesh_volume(mesh),
             "wall_s": {"mesh": t1 - t0, "assemble": t2 - t1, "solve": t3 - t2}, "modes": rows}
    vb = [r for r in rows if r["family"] == "vertical bending"]
    if len(vb) < spec["bending"]:
        raise RuntimeError(f"only {len(vb)} vertical bending modes among the {spec['count']} lowest: raise 'count'")
    return level


# --------------------------------------------------------------------------- plates
def run_plate(spec, size):
    t0 = time.perf_counter()
    mesh = solid.plate_mesh(spec["side"], spec["thickness"], spec["axes"], spec["diameter"], size=size)
    t1 = time.perf_counter()
    basis, k, m = solid.assemble(mesh)
    mid = solid.symmetry_dofs(basis, "z", 0.0, "antisymmetric")
    t2 = time.perf_counter()
    rows = []
    for cls in PLATE_CLASSES:
        fixed = np.concatenate([mid, solid.symmetry_dofs(basis, "x", 0.0, _KIND[cls[0]]),
                                solid.symmetry_dofs(basis, "y", 0.0, _KIND[cls[1]])])
        freqs, _ = solid.eigenmodes(k, m, spec["per_class"], fixed)
        for i, f in enumerate(freqs):
            rows.append({"frequency_hz": float(f), "class": cls, "class_index": i + 1,
                         "family": "rigid" if abs(f) < RIGID_HZ else "flexural"})
    t3 = time.perf_counter()
    rows.sort(key=lambda r: r["frequency_hz"])
    n = 0
    for r in rows:
        if r["family"] != "rigid":
            n += 1
            r["index"] = n
    copies = 8.0  # the mesh is one eighth of the plate
    level = {"size_m": size, "hole_size_m": 0.5 * size, "nodes": int(mesh.doflocs.shape[1]),
             "vertices": int(mesh.p.shape[1]), "elements": int(mesh.t.shape[1]), "dofs": int(basis.N),
             "stiffness_nnz": solid.nonzeros(k), "mass_kg": copies * _mass(basis, m),
             "volume_m3": copies * solid.mesh_volume(mesh),
             "wall_s": {"mesh": t1 - t0, "assemble": t2 - t1, "solve": t3 - t2}, "modes": rows}
    return level


def plate_in_plane_check(spec, size):
    """The lowest modes symmetric about the mid-plane (in-plane motion) at mesh ``size``: the
    classes the flexural runs leave out, to show they start above the eighth flexural mode."""
    mesh = solid.plate_mesh(spec["side"], spec["thickness"], spec["axes"], spec["diameter"], size=size)
    basis, k, m = solid.assemble(mesh)
    mid = solid.symmetry_dofs(basis, "z", 0.0, "symmetric")
    out = []
    for cls in PLATE_CLASSES:
        fixed = np.concatenate([mid, solid.symmetry_dofs(basis, "x", 0.0, _KIND[cls[0]]),
                                solid.symmetry_dofs(basis, "y", 0.0, _KIND[cls[1]])])
        freqs, _ = solid.eigenmodes(k, m, 3, fixed)
        out += [{"frequency_hz": float(f), "class": cls} for f in freqs]
    out.sort(key=lambda r: r["frequency_hz"])
    return {"size_m": size, "dofs": int(basis.N), "modes": out,
            "rigid": sum(abs(r["frequency_hz"]) < RIGID_HZ for r in out),
            "lowest_elastic_hz": min(r["frequency_hz"] for r in out if abs(r["frequency_hz"]) >= RIGID_HZ)}


# --------------------------------------------------------------------------- convergence
def convergence(levels, key_of, wanted):
    """Richardson extrapolation per mode over the three ``levels``; ``key_of(row)`` identifies
    a mode across meshes, ``wanted`` the keys, in the order reported."""
    if len(levels) != 3:
        return []
    # The nominal element size: every size of the mesh generator (section, hole walls, layers)
    # scales with it; the node counts of the coarse unstructured sections scale less regularly.
    sizes = [lv["size_m"] for lv in levels]
    out = []
    for key in wanted:
        values = []
        for lv in levels:
            match = [r["frequency_hz"] for r in lv["modes"] if key_of(r) == key]
            values.append(match[0] if match else None)
        if None in values:
            continue
        fit = solid.richardson(sizes, values)
        out.append({"mode": key, "frequencies_hz": values, **fit})
    return out


def run_case(name, args):
    spec = CASES[name]
    sizes = [s * args.scale for s in SIZES[spec["kind"]]]
    chosen = [sizes[i] for i in args.levels]
    log(f"{name}: {spec['title']}; element sizes {', '.join(f'{s / MM:.2f} mm' for s in chosen)}")
    start = time.perf_counter()
    levels = []
    for size in chosen:
        lv = run_bar(spec, size) if spec["kind"] == "bar" else run_plate(spec, size)
        w = lv["wall_s"]
        log(f"  size {size / MM:.2f} mm: {lv['dofs']} dofs, {lv['elements']} elements; mesh {w['mesh']:.1f} s, "
            f"assembly {w['assemble']:.1f} s, eigenpairs {w['solve']:.1f} s")
        shown = [r for r in lv["modes"] if r["family"] in ("vertical bending", "flexural")]
        log("    " + ", ".join(f"{r['frequency_hz']:.2f}" for r in shown) + " Hz")
        levels.append(lv)
    result = {"case": name, "title": spec["title"], "levels": levels}
    if spec["kind"] == "bar":
        families = []
        for r in levels[-1]["modes"]:
            if r["family"] != "rigid" and (r["family"], r["index"]) not in families:
                families.append((r["family"], r["index"]))
        conv = convergence(levels, lambda r: (r["family"], r.get("index")), families)
        for c in conv:
            c["family"], c["mode"] = c["mode"]
        result["convergence"] = conv
        result["bending_hz"] = [c["extrapolated"] for c in conv if c["family"] == "vertical bending"][:spec["bending"]]
    else:
        keys = [(r["class"], r["class_index"]) for r in levels[-1]["modes"] if r["family"] != "rigid"]
        conv = convergence(levels, lambda r: (r["class"], r["class_index"]), keys)
        conv.sort(key=lambda c: c["extrapolated"])
        for i, c in enumerate(conv):
            c["class"], c["class_index"] = c["mode"]
            c["mode"] = i + 1
        result["convergence"] = conv[:spec["elastic"]]
        result["elastic_hz"] = [c["extrapolated"] for c in conv[:spec["elastic"]]]
        if args.in_plane_check:
            log("  in-plane (mid-plane symmetric) classes, coarsest mesh")
            result["in_plane_check"] = plate_in_plane_check(spec, sizes[0])
            log(f"    lowest in-plane elastic mode {result['in_plane_check']['lowest_elastic_hz']:.1f} Hz")
    result["wall_time_s"] = time.perf_counter() - start
    result["provenance"] = _provenance(_config(name, spec, chosen))
    path = os.path.join(args.out, f"{name}.json")
    with open(path, "w") as fh:
        json.dump(result, fh, indent=1)
        fh.write("\n")
    for c in result.get("convergence", []):
        if spec["kind"] == "plate" or c["family"] == "vertical bending":
            log(f"    mode {c['mode']}: {c['extrapolated']:.2f} ± {c['error']:.2f} Hz (order {c['order']:.2f})")
    log(f"{name}: wrote {path} ({result['wall_time_s']:.0f} s)")
    return result


# --------------------------------------------------------------------------- pdjax's numbers
def pdjax_reference(out):
    """pdjax's own frequencies for the same specimens (``OUT/pdjax.json``): the Euler–Bernoulli
    beam (nominal and calibrated modulus) and the Rayleigh–Ritz Kirchhoff plate, and under
    ``shear`` the Timoshenko beam and the Mindlin plate (nominal modulus)."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from pdjax.bed.material import STEEL
    from pdjax.bed.packing import Hole
    from pdjax.paper.specimens import PLATE_BASIS, SOLID_BEAM_FREQUENCIES_HZ, paper_beam, paper_plate
    from pdjax.structures.beam import Beam, Section
    from pdjax.structures.plate import Plate

    def listed(a):
        return [float(v) for v in np.asarray(a)]

    beam = paper_beam()
    solid_section = Section(0.05, 0.015)
    cant_holes = tuple(Hole(6e-3, 0.4, offset=0.0, lateral=s) for s in (-10e-3, 10e-3))
    plate = paper_plate(basis_size=PLATE_BASIS)
    plain = Plate(0.3, 0.3, 13e-3, STEEL, basis_size=PLATE_BASIS, damping=plate.damping)
    ref = {
        "beam": {"calibrated": listed(beam.bending_frequencies(6)),
                 "nominal": listed(Beam(0.5, beam.section, STEEL).bending_frequencies(6)),
                 "modulus_scale": float(beam.modulus_scale)},
        "beam_solid": {"calibrated": listed(Beam(0.5, solid_section, STEEL, beam.modulus_scale)
                                            .bending_frequencies(6)),
                       "nominal": listed(Beam(0.5, solid_section, STEEL).bending_frequencies(6)),
                       "measured": list(SOLID_BEAM_FREQUENCIES_HZ)},
        "plate": {"nominal": _plate_hz(plate)},
        "plate_solid": {"nominal": _plate_hz(plain)},
        "cantilever": {"nominal": listed(Beam(0.4, Section(0.04, 0.02, cant_holes), STEEL, boundary="clamped-free")
                                         .bending_frequencies(6))},
        "cantilever_solid": {"nominal": listed(Beam(0.4, Section(0.04, 0.02), STEEL, boundary="clamped-free")
                                               .bending_frequencies(6))},
    }
    for name, structure in (("beam", Beam(0.5, beam.section, STEEL)), ("beam_solid", Beam(0.5, solid_section, STEEL)),
                            ("cantilever", Beam(0.4, Section(0.04, 0.02, cant_holes), STEEL, boundary="clamped-free")),
                            ("cantilever_solid", Beam(0.4, Section(0.04, 0.02), STEEL, boundary="clamped-free"))):
        timoshenko = Beam(structure.length, structure.section, STEEL, boundary=structure.boundary,
                          theory="timoshenko")
        ref[name]["shear"] = listed(timoshenko.modes(6).omega[timoshenko.rigid_modes:] / (2.0 * np.pi))
    for name, structure in (("plate", plate), ("plate_solid", plain)):
        ref[name]["shear"] = _plate_hz(Plate(0.3, 0.3, 13e-3, STEEL, structure.holes_x, structure.holes_y,
                                             basis_size=PLATE_BASIS, theory="mindlin"))
    ref["provenance"] = _provenance({"pdjax_reference": True, "plate_basis": PLATE_BASIS})
    with open(os.path.join(out, "pdjax.json"), "w") as fh:
        json.dump(ref, fh, indent=1)
        fh.write("\n")
    log(f"pdjax's frequencies: wrote {os.path.join(out, 'pdjax.json')}")
    return ref


def _plate_hz(plate):
    from pdjax.structures.plate import elastic_frequencies

    return [float(v) for v in np.asarray(elastic_frequencies(plate, 8))]


# --------------------------------------------------------------------------- tables
def tables(out):
    """Markdown tables of every result in ``out`` (the README's)."""
    ref_path = os.path.join(out, "pdjax.json")
    ref = json.load(open(ref_path)) if os.path.exists(ref_path) else {}
    lines = []
    for name in CASES:
        path = os.path.join(out, f"{name}.json")
        if not os.path.exists(path):
            continue
        res = json.load(open(path))
        lv = res["levels"]
        lines.append(f"\n**{res['title']}** (`{name}.json`; dofs {', '.join(str(x['dofs']) for x in lv)}; "
                     f"{res['wall_time_s'] / 60:.1f} min)\n")
        head = "| mode | " + " | ".join(f"h = {x['size_m'] / MM:.2f} mm" for x in lv)
        head += " | extrapolated | est. error | order | pdjax |"
        lines.append(head)
        lines.append("|" + "---|" * (head.count("|") - 1))
        pd = ref.get(name, {}).get("nominal", [])
        for c in res["convergence"]:
            if res["levels"][0]["modes"][0].get("class") is None and c["family"] != "vertical bending":
                continue
            idx = c["mode"]
            p = f"{pd[idx - 1]:.1f}" if idx - 1 < len(pd) else ""
            label = f"{idx}" if "class" not in c else f"{idx} ({c['class']})"
            obs = "" if c["observed_order"] is not None and abs(c["order"] - c["observed_order"]) < 1e-9 else "*"
            share = 100 * c["error"] / c["extrapolated"]
            lines.append(f"| {label} | " + " | ".join(f"{v:.2f}" for v in c["frequencies_hz"])
                         + f" | {c['extrapolated']:.2f} | {c['error']:.2f} ({share:.3f} %)"
                         + f" | {c['order']:.1f}{obs} | {p} |")
        if name.startswith(("beam", "cantilever")):
            others = [c for c in res["convergence"] if c["family"] != "vertical bending"]
            lines.append("\nOther families (extrapolated, Hz): " + "; ".join(
                f"{c['family']} {c['mode']} {c['extrapolated']:.1f}" for c in others))
        if "in_plane_check" in res:
            chk = res["in_plane_check"]
            lines.append(f"\nIn-plane classes (coarsest mesh): {chk['rigid']} rigid modes, lowest elastic "
                         f"{chk['lowest_elastic_hz']:.0f} Hz.")
    lines += _comparison(out, ref)
    return "\n".join(lines)


def _comparison(out, ref):
    """FE against pdjax, drilled and undrilled, and the holes' effect (drilled / undrilled)."""
    lines = []
    for name, what in (("beam", "bending_hz"), ("plate", "elastic_hz"), ("cantilever", "bending_hz")):
        paths = [os.path.join(out, f"{n}.json") for n in (name, f"{name}_solid")]
        if not all(os.path.exists(p) for p in paths) or name not in ref:
            continue
        drilled, plain = (json.load(open(p)) for p in paths)
        fd, fs = np.array(drilled[what]), np.array(plain[what])
        pd, ps = np.array(ref[name]["nominal"]), np.array(ref[f"{name}_solid"]["nominal"])
        n = min(len(fd), len(pd))
        lines.append(f"\n**{name}: FE (extrapolated) against pdjax (E = 200 GPa)**\n")
        lines.append("| mode | FE drilled | pdjax drilled | pdjax/FE | FE solid | pdjax solid | pdjax/FE "
                     "| holes' effect FE | holes' effect pdjax |")
        lines.append("|" + "---|" * 9)
        for i in range(n):
            lines.append(f"| {i + 1} | {fd[i]:.1f} | {pd[i]:.1f} | {pd[i] / fd[i]:.4f} | {fs[i]:.1f} | {ps[i]:.1f} "
                         f"| {ps[i] / fs[i]:.4f} | {fd[i] / fs[i]:.4f} | {pd[i] / ps[i]:.4f} |")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, help="folder for the results (created)")
    ap.add_argument("--case", nargs="+", choices=list(CASES), default=list(CASES), help="cases (default all)")
    ap.add_argument("--levels", nargs="+", type=int, choices=(0, 1, 2), default=[0, 1, 2],
                    help="refinements to run, 0 coarsest (default all three; extrapolation needs all three)")
    ap.add_argument("--scale", type=float, default=1.0, help="multiply every element size (default 1)")
    ap.add_argument("--no-compare", dest="compare", action="store_false", help="skip pdjax's own frequencies")
    ap.add_argument("--no-in-plane-check", dest="in_plane_check", action="store_false",
                    help="skip the plate's in-plane classes")
    ap.add_argument("--table", action="store_true", help="only print the tables of the results in --out")
    args = ap.parse_args(argv)
    if args.table:
        print(tables(args.out))
        return 0
    if args.scale <= 0 or not math.isfinite(args.scale):
        ap.error("--scale must be a positive number")
    args.levels = sorted(set(args.levels))
    os.makedirs(args.out, exist_ok=True)
    log(f"solid-element reference: {', '.join(args.case)} -> {args.out}")
    if args.compare:
        pdjax_reference(args.out)
    for name in args.case:
        run_case(name, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
