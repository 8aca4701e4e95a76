"""Your own structure from a TOML file: geometry, material, boundary conditions, holes and beds.

.. code-block:: toml

    [structure]
    kind = "beam"                 # "beam" | "plate"
    length_mm = 400.0
    width_mm = 40.0
    height_mm = 20.0              # plate: thickness_mm, and length_mm × width_mm in plan
    boundary = "clamped-free"     # beam: free-free (default), clamped-free, pinned-pinned, clamped-clamped
                                  # plate: free (default), clamped or simply-supported for every edge,
                                  # or a list of four for the edges x = 0, x = length, y = 0, y = width
    structural_damping = 0.001    # optional: the host's modal damping ratio (default 0.001)
    theory = "timoshenko"         # beam: "timoshenko" (default: shear and rotary inertia) or "euler-bernoulli";
                                  # plate: "mindlin" (default) or "kirchhoff"
    [structure.material]          # or: material = "steel" | "aluminium" | "stainless_steel"
    density_kg_m3 = 7850.0
    youngs_modulus_pa = 2.0e11
    poisson_ratio = 0.3
    [[holes]]                     # zero or more
    diameter_mm = 6.0
    offset_mm = 0.0               # from the neutral axis, in the bending direction
    lateral_mm = -10.0            # across the width (plate: from the centre line)
    direction = "x"               # plate only: the axis the hole runs along, "x" or "y"
    fill_start_mm = 0.0           # optional, default the whole hole
    fill_end_mm = 400.0
    # [holes.bed]                 # optional: this hole's own diameter_mm and packing (one material)
    [bed]                         # the particles, for every hole unless a hole overrides it
    material = "tungsten_carbide"
    diameter_mm = 0.5
    packing = 0.9

A hole runs the whole length of its axis (a plate's y-hole: the width). Every error is one
line naming the key, its value, the allowed range and the unit.
"""

import json
import math

import equinox as eqx

from pdjax import io
from pdjax._validate import PdjaxInputError, check_range
from pdjax.bed.material import ALUMINIUM, DIAMETER_RANGE, PARTICLE_MATERIALS, STAINLESS_STEEL, STEEL, Material
from pdjax.bed.packing import Hole, ParticleBed
from pdjax.model.system import modal_system
from pdjax.paper.specimens import Protocol
from pdjax.structures.base import DEFAULT_STRUCTURAL_DAMPING, AbstractStructure, TestSetup
from pdjax.structures.beam import BOUNDARIES, THEORIES, Beam, Section
from pdjax.structures.plate import EDGES, MIN_WALL, Plate
from pdjax.structures.plate import THEORIES as PLATE_THEORIES

#: Named structure materials (``material = "steel"``).
STRUCTURE_MATERIALS = {"steel": STEEL, "aluminium": ALUMINIUM, "stainless_steel": STAINLESS_STEEL}
#: The tables of a structure file.
TABLES = ("structure", "holes", "bed")
#: The smallest wall between a hole and a face, an edge or another hole, mm.
MIN_WALL_MM = MIN_WALL * 1e3
#: Ritz basis of a user's plate (as the paper's plate in the command line's predictions).
PLATE_BASIS = 12
#: How damping is read off a user's structure: beam modes 1–5 of a 6-mode model, plate modes
#: 1–8 of 12, search bands as for the paper's specimens, measurement point #1 shown.
PROTOCOLS = {"beam": Protocol(5, 6, 40, "modes", 3, 1),
             "plate": Protocol(8, 12, PLATE_BASIS**2 - 4, "resonances", 4, 1)}


class Specimen(eqx.Module):
    """A structure of the user's with its test protocol and the holes' own beds: what a
    command needs to predict its damping. ``hole_beds`` one entry per hole (``structure.holes()``
    order): a ``ParticleBed`` where the hole has its own, else ``None`` (the command's bed)."""

    structure: AbstractStructure
    hole_beds: tuple
    setup: TestSetup  # the structure's default test points, computed once (concrete)
    kind: str = eqx.field(static=True)
    path: str = eqx.field(static=True)
    source: str = eqx.field(static=True, default="{}")  # the file's tables as JSON: the provenance

    @property
    def table(self):
        """The structure file's tables (``TABLES``) as read: what a result's provenance records."""
        return json.loads(self.source)

    @property
    def protocol(self):
        return PROTOCOLS[self.kind]

    def beds(self, bed):
        """One bed per hole: each hole's own, else ``bed`` (the command's; ``None``: empty). The
        holes' particles are one material (their sizes and packings may differ)."""
        beds = tuple(bed if own is None else own for own in self.hole_beds)
        names = {b.material.name for b in beds if b is not None}
        if len(names) > 1:
            raise PdjaxInputError(f"{self.path}: the holes' beds are of {', '.join(sorted(names))}: every hole's "
                                  "particles must be one material ([bed] or --material; a [holes.bed] may change "
                                  "diameter_mm and packing)")
        return beds

    def system(self, bed, num_modes=None, **kwargs):
        """``modal_system`` of the structure with ``bed`` in every hole without its own."""
        num_modes = self.protocol.model_modes if num_modes is None else num_modes
        kwargs.setdefault("setup", self.setup)
        return modal_system(self.structure, self.beds(bed), int(num_modes), **kwargs)


def _number(path, table, key, lo, hi, unit, default=None, lo_open=False, prefix=""):
    """``table[key]`` as a float in [lo, hi] (open at ``lo`` with ``lo_open``), one line otherwise."""
    name = prefix + key
    if key not in table:
        if default is None:
            raise PdjaxInputError(f"{path}: {name} is missing ({unit or 'dimensionless'})")
        return default
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PdjaxInputError(f"{path}: {name} = {io.short(value)} must be a number ({unit or 'dimensionless'})")
    return float(check_range(float(value), f"{path}: {name}", lo, hi, unit=unit, lo_open=lo_open))


def _keys(path, table, allowed, name):
    if not isinstance(table, dict):
        raise PdjaxInputError(f"{path}: [{name}] must be a table")
    extra = sorted(set(table) - set(allowed))
    if extra:
        raise PdjaxInputError(f"{path}: unknown key {name}.{extra[0]} (allowed: {', '.join(allowed)})")


def _choice(path, value, name, allowed):
    if not isinstance(value, str) or value not in allowed:
        raise PdjaxInputError(f"{path}: {name} = {io.short(value)} is not one of {', '.join(map(repr, allowed))}")
    return value


def _material(path, table):
    """The structure's material: a name or a table of density, modulus and Poisson ratio."""
    value = table.get("material", "steel")
    if isinstance(value, str):
        return STRUCTURE_MATERIALS[_choice(path, value, "structure.material", STRUCTURE_MATERIALS)]
    keys = ("density_kg_m3", "youngs_modulus_pa", "poisson_ratio")
    _keys(path, value, keys, "structure.material")
    prefix = "structure.material."
    return Material(_number(path, value, keys[0], 100.0, 3e4, "kg/m^3", prefix=prefix),
                    _number(path, value, keys[1], 1e6, 1e13, "Pa", prefix=prefix),
                    _number(path, value, keys[2], -0.99, 0.49, "", prefix=prefix), name="user")


def _bed_values(path, table, name):
    """The values a bed table gives ({material, diameter_mm, packing}, those present), checked."""
    _keys(path, table, ("material", "diameter_mm", "packing"), name)
    out = {}
    if "material" in table:
        out["material"] = _choice(path, table["material"], f"{name}.material", PARTICLE_MATERIALS)
    for key, lo, hi, unit, lo_open in (("diameter_mm", DIAMETER_RANGE[0] * 1e3, DIAMETER_RANGE[1] * 1e3, "mm", False),
                                       ("packing", 0.0, 1.0, "", True)):
        if key in table:
            out[key] = _number(path, table, key, lo, hi, unit, lo_open=lo_open, prefix=f"{name}.")
    return out


def _bed(path, table, name):
    """A hole's own ``ParticleBed`` (its [holes.bed] table: diameter and packing needed)."""
    values = _bed_values(path, table, name)
    for key in ("diameter_mm", "packing"):
        if key not in values:
            raise PdjaxInputError(f"{path}: {name}.{key} is missing")
    return ParticleBed(PARTICLE_MATERIALS[values.get("material", "tungsten_carbide")], values["diameter_mm"] * 1e-3,
                       values["packing"])


def bed_defaults(path, table):
    """The [bed] table's values as the commands' option defaults: {material, diameter_mm, packing}
    (those given)."""
    return _bed_values(path, table["bed"], "bed") if "bed" in table else {}


def _holes(path, table, kind, length, width, depth):
    """The [[holes]] as ``Hole``s (m) with their axes and own beds, every hole inside the
    section with a wall of ``MIN_WALL_MM`` to each face and to every parallel hole."""
    holes = table.get("holes", [])
    if not isinstance(holes, list) or not all(isinstance(h, dict) for h in holes):
        raise PdjaxInputError(f"{path}: holes must be [[holes]] tables")
    keys = ("diameter_mm", "offset_mm", "lateral_mm", "fill_start_mm", "fill_end_mm", "bed")
    keys += ("direction",) if kind == "plate" else ()
    out = []
    for i, h in enumerate(holes, 1):
        name = f"holes[{i}]"
        _keys(path, h, keys, name)
        direction = _choice(path, h.get("direction", "x"), f"{name}.direction", ("x", "y"))
        along, across = (length, width) if direction == "x" else (width, length)
        diameter = _number(path, h, "diameter_mm", 0.0, min(depth, across), "mm", lo_open=True, prefix=f"{name}.")
        radius = 0.5 * diameter
        limit = 0.5 * depth - radius - MIN_WALL_MM
        offset = _number(path, h, "offset_mm", -max(limit, 0.0), max(limit, 0.0), "mm", default=0.0,
                         prefix=f"{name}.")
        if limit < 0:
            raise PdjaxInputError(f"{path}: {name}.diameter_mm = {diameter:g} mm leaves no {MIN_WALL_MM:g} mm wall "
                                  f"in a section {depth:g} mm deep")
        side = 0.5 * across - radius - MIN_WALL_MM
        lateral = _number(path, h, "lateral_mm", -max(side, 0.0), max(side, 0.0), "mm", default=0.0,
                          prefix=f"{name}.")
        start = _number(path, h, "fill_start_mm", 0.0, along, "mm", default=0.0, prefix=f"{name}.")
        end = _number(path, h, "fill_end_mm", 0.0, along, "mm", default=along, prefix=f"{name}.")
        if end <= start:
            raise PdjaxInputError(f"{path}: {name}.fill_end_mm = {end:g} mm must exceed fill_start_mm = {start:g} mm")
        for j, (o, o_direction, _) in enumerate(out, 1):
            if o_direction != direction:
                continue
            gap = math.hypot(offset - o.offset * 1e3, lateral - o.lateral * 1e3) - radius - o.radius * 1e3
            if gap < MIN_WALL_MM:
                raise PdjaxInputError(f"{path}: holes[{j}] and {name} overlap: their wall is {gap:g} mm, at least "
                                      f"{MIN_WALL_MM:g} mm is allowed")
        bed = _bed(path, h["bed"], f"{name}.bed") if "bed" in h else None
        hole = Hole(diameter * 1e-3, along * 1e-3, start * 1e-3, end * 1e-3, offset * 1e-3, lateral * 1e-3)
        out.append((hole, direction, bed))
    return out


def from_table(table, path="structure file"):
    """A ``Specimen`` from a structure file's parsed TOML ``table`` (see the module docstring)."""
    if "structure" not in table:
        raise PdjaxInputError(f"{path}: a [structure] table is needed beside [[holes]] and [bed]")
    s = table["structure"]
    kind = _choice(path, s.get("kind") if isinstance(s, dict) else s, "structure.kind", ("beam", "plate"))
    depth_key = "height_mm" if kind == "beam" else "thickness_mm"
    _keys(path, s, ("kind", "length_mm", "width_mm", depth_key, "boundary", "structural_damping", "material")
          + ("theory",), "structure")
    length = _number(path, s, "length_mm", 1.0, 1e5, "mm", prefix="structure.")
    width = _number(path, s, "width_mm", 1.0, 1e5, "mm", prefix="structure.")
    depth = _number(path, s, depth_key, 0.1, 1e4, "mm", prefix="structure.")
    damping = _number(path, s, "structural_damping", 0.0, 0.5, "", default=DEFAULT_STRUCTURAL_DAMPING,
                      prefix="structure.")
    material = _material(path, s)
    holes = _holes(path, table, kind, length, width, depth)
    if kind == "beam":
        boundary = _choice(path, s.get("boundary", "free-free"), "structure.boundary", BOUNDARIES)
        theory = _choice(path, s.get("theory", "timoshenko"), "structure.theory", THEORIES)
        structure = Beam(length * 1e-3, Section(width * 1e-3, depth * 1e-3, [h for h, _, _ in holes]), material,
                         damping=damping, boundary=boundary, theory=theory)
        beds = tuple(b for _, _, b in holes)
    else:
        edges = s.get("boundary", "free")
        edges = [edges] * 4 if isinstance(edges, str) else edges
        if not isinstance(edges, list) or len(edges) != 4:
            raise PdjaxInputError(f"{path}: structure.boundary = {io.short(s.get('boundary'))} must be one of "
                                  f"{', '.join(map(repr, EDGES))} or a list of four (x = 0, x = length, y = 0, "
                                  "y = width)")
        for edge in edges:
            _choice(path, edge, "structure.boundary", EDGES)
        xs = [(h, b) for h, d, b in holes if d == "x"]
        ys = [(h, b) for h, d, b in holes if d == "y"]
        theory = _choice(path, s.get("theory", "mindlin"), "structure.theory", PLATE_THEORIES)
        structure = Plate(length * 1e-3, width * 1e-3, depth * 1e-3, material, [h for h, _ in xs], [h for h, _ in ys],
                          basis_size=PLATE_BASIS, damping=damping, edges=tuple(edges), theory=theory)
        beds = tuple(b for _, b in xs + ys)  # the plate's hole order: x-holes first
    source = json.dumps({k: table[k] for k in TABLES if k in table}, sort_keys=True)
    return Specimen(structure, beds, structure.default_setup(), kind, str(path), source)


def has_structure(table):
    """Whether a parsed ``--config`` file describes a structure (any of ``TABLES``)."""
    return any(k in table for k in TABLES)
