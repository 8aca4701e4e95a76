"""Solid-element (3-D linear elasticity) modal analysis of drilled beams and plates.

An independent reference for pdjax's beam and plate models: nothing here imports pdjax's
structures. The pieces, each usable alone:

* **Meshes** (gmsh's OpenCASCADE kernel, second order so the hole walls are curved):
  ``beam_mesh`` (a prismatic bar with holes along its length: the cross-section is meshed
  in triangles and extruded into tetrahedra, so elements can be longer along the bar than
  across it) and ``plate_mesh`` (a box minus crossing cylinders, a quarter of the plate
  and half its depth, cut on its planes of symmetry). ``from_gmsh`` turns gmsh's
  10-node tetrahedra into scikit-fem's isoparametric ``MeshTet2``.
* **Matrices**: ``assemble`` gives the stiffness K and consistent mass M of quadratic
  (10-node) tetrahedra, ``ElementVector(ElementTetP2)``.
* **Constraints**: ``dofs_on_plane`` picks displacement components on a plane: a clamp
  (all three), a symmetry plane (the normal component) or an antisymmetry plane (the two
  tangential ones).
* **Eigenpairs**: ``eigenmodes`` solves K φ = ω² M φ by shift-invert Lanczos
  (``scipy.sparse.linalg.eigsh``) about a negative shift, so free structures (singular K)
  need no special treatment; the rigid-body modes come out at ≈ 0 Hz.
* **Mode families**: ``beam_families`` fits a rigid cross-section motion to each slice of
  a bar's mode and sorts the mode into vertical or lateral bending, torsion or axial by the
  largest share of the fitted kinetic energy; ``component_energy`` gives the share of the
  kinetic energy in each displacement component.
* **Convergence**: ``richardson`` extrapolates a quantity from three meshes.

Units are SI throughout (m, Pa, kg/m³, Hz). Coordinates: a bar runs along x from 0 to its
length, y across (width), z up (height), the section centred on y = z = 0; the plate has its
centre at x = y = 0 and its mid-plane at z = 0.
"""

import dataclasses
import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from skfem import Basis, BilinearForm, ElementTetP2, ElementVector, MeshTet2, asm
from skfem.helpers import dot
from skfem.models.elasticity import lame_parameters, linear_elasticity
from skfem.refdom import RefTet

COMPONENTS = {"x": 0, "y": 1, "z": 2}


@dataclasses.dataclass(frozen=True)
class Material:
    """Isotropic linear-elastic material: ``youngs`` E (Pa), ``poisson`` ν, ``density`` ρ (kg/m³)."""

    youngs: float = 2.0e11
    poisson: float = 0.3
    density: float = 7800.0


STEEL = Material()


@dataclasses.dataclass(frozen=True)
class Hole:
    """A circular through-hole: ``diameter`` (m), axis at ``lateral`` across the section and
    ``offset`` above the mid-plane (m)."""

    diameter: float
    lateral: float = 0.0
    offset: float = 0.0


# --------------------------------------------------------------------------- meshes
def _gmsh_session():
    import gmsh

    if not gmsh.isInitialized():
        gmsh.initialize(readConfigFiles=False)
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.option.setNumber("General.NumThreads", 1)
    gmsh.clear()
    return gmsh


def _edge_permutation():
    """Positions of scikit-fem's tetrahedron edges (``RefTet.edges``) among gmsh's 10-node
    tetrahedron's nodes 4–9, read off gmsh's own reference coordinates of those nodes."""
    import gmsh

    local = np.asarray(gmsh.model.mesh.getElementProperties(11)[4]).reshape(10, 3)
    perm = []
    for a, b in RefTet.edges:
        mid = 0.5 * (local[a] + local[b])
        perm.append(int(np.argmin(np.linalg.norm(local[4:] - mid, axis=1))) + 4)
    assert sorted(perm) == list(range(4, 10)), perm
    return perm


def from_gmsh(transform=None):
    """The second-order tetrahedral mesh in the current gmsh model as a ``MeshTet2``.

    ``transform`` (optional) maps the (3, n) node coordinates, e.g. to rotate the axes.
    Unused nodes are dropped; every edge carries exactly one mid-edge node (curved onto the
    geometry by gmsh).
    """
    import gmsh

    tags, coords, _ = gmsh.model.mesh.getNodes()
    coords = coords.reshape(-1, 3).T
    types, _, nodes = gmsh.model.mesh.getElements(3)
    if list(types) != [11]:
        raise RuntimeError(f"expected only 10-node tetrahedra (gmsh type 11), got types {list(types)}")
    index = np.full(int(tags.max()) + 1, -1, dtype=np.int64)
    index[tags.astype(np.int64)] = np.arange(tags.size)
    t = index[nodes[0].astype(np.int64)].reshape(-1, 10).T
    t = t[[0, 1, 2, 3, *_edge_permutation()]]
    used, t = np.unique(t, return_inverse=True)
    t = t.reshape(10, -1)
    p = coords[:, used]
    if transform is not None:
        p = transform(p)
    return MeshTet2(np.ascontiguousarray(p), np.ascontiguousarray(t.astype(np.int32)))


def _check_section(width, height, holes, min_wall=0.5e-3):
    for hole in holes:
        r = 0.5 * hole.diameter
        if abs(hole.lateral) + r > 0.5 * width - min_wall or abs(hole.offset) + r > 0.5 * height - min_wall:
            raise ValueError(f"hole {hole} leaves less than {min_wall} m of wall in a {width} × {height} m section")


def beam_mesh(length, width, height, holes=(), size=3e-3, layer_length=None, hole_size=None):
    """A bar ``length`` × ``width`` × ``height`` (m) with through-holes (``Hole``) along x.

    The cross-section (y across, z up) is meshed in triangles of size ``size`` (``hole_size``,
    default ``size``/2, on the hole walls), extruded along x in layers of ``layer_length``
    (default 3 × ``size``), each prism split into tetrahedra, then made second order with
    the mid-edge nodes on the hole walls. **Returns** a ``MeshTet2``.
    """
    _check_section(width, height, holes)
    gmsh = _gmsh_session()
    occ = gmsh.model.occ
    hole_size = 0.5 * size if hole_size is None else hole_size
    layer_length = 3.0 * size if layer_length is None else layer_length
    # The section in gmsh's (X, Y) plane, extruded along Z; then (X, Y, Z) -> (y, z, x).
    rect = occ.addRectangle(-0.5 * width, -0.5 * height, 0.0, width, height)
    disks = [occ.addDisk(h.lateral, h.offset, 0.0, 0.5 * h.diameter, 0.5 * h.diameter) for h in holes]
    if disks:
        out, _ = occ.cut([(2, rect)], [(2, d) for d in disks])
        surfaces = [s for s in out if s[0] == 2]
    else:
        surfaces = [(2, rect)]
    occ.synchronize()
    gmsh.option.setNumber("Mesh.MeshSizeMax", size)
    gmsh.option.setNumber("Mesh.MeshSizeMin", min(size, hole_size) * 0.5)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 1)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 1)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.model.mesh.setSize(gmsh.model.getEntities(0), size)
    if holes:
        boundary = gmsh.model.getBoundary(surfaces, oriented=False, recursive=False)
        for dim, curve in boundary:
            xmin, ymin, _, xmax, ymax, _ = gmsh.model.getBoundingBox(dim, abs(curve))
            if max(xmax - xmin, ymax - ymin) < min(width, height) * 0.999:  # a hole's circle
                n = max(8, math.ceil(math.pi * max(xmax - xmin, ymax - ymin) / hole_size))
                gmsh.model.mesh.setTransfiniteCurve(abs(curve), n + 1)
    layers = max(1, round(length / layer_length))
    occ.extrude(surfaces, 0.0, 0.0, length, numElements=[layers], recombine=False)
    occ.synchronize()
    gmsh.option.setNumber("Mesh.ElementOrder", 2)
    gmsh.option.setNumber("Mesh.HighOrderOptimize", 0)
    gmsh.option.setNumber("Mesh.SecondOrderLinear", 0)
    gmsh.model.mesh.generate(3)
    mesh = from_gmsh(lambda p: p[[2, 0, 1]])
    gmsh.clear()
    return mesh


def plate_mesh(side, thickness, hole_axes=(), diameter=6e-3, size=4e-3, hole_size=None):
    """A quarter of a square plate ``side`` × ``side`` × ``thickness`` (m), the half above its
    mid-plane: 0 ≤ x, y ≤ side/2 (x = y = 0 is the plate's centre), 0 ≤ z ≤ thickness/2.

    ``hole_axes``: positions of the hole axes from the plate's centre (m); one hole runs along
    x at each y = position and one along y at each x = position, all on the mid-plane (so
    they cross); only the non-negative positions lie in the quarter (the layout must be
    symmetric). Tetrahedra of size ``size``, ``hole_size`` (default ``size``/2) on the hole
    walls, second order. **Returns** a ``MeshTet2``.
    """
    r = 0.5 * diameter
    axes = sorted(a for a in hole_axes if a > 0)
    if sorted(hole_axes) != sorted([-a for a in axes] + axes):
        raise ValueError(f"hole axes {hole_axes} are not symmetric about the centre (or one lies on it)")
    if axes and (axes[0] < r + 0.5e-3 or axes[-1] > 0.5 * side - r - 0.5e-3 or r > 0.5 * thickness - 0.5e-3):
        raise ValueError("a hole leaves less than 0.5 mm of wall")
    gmsh = _gmsh_session()
    occ = gmsh.model.occ
    hole_size = 0.5 * size if hole_size is None else hole_size
    half = 0.5 * side
    box = occ.addBox(0.0, 0.0, 0.0, half, half, 0.5 * thickness)
    tools = []
    for a in axes:
        tools.append((3, occ.addCylinder(-0.01 * side, a, 0.0, half * 1.04, 0.0, 0.0, r)))
        tools.append((3, occ.addCylinder(a, -0.01 * side, 0.0, 0.0, half * 1.04, 0.0, r)))
    if tools:
        occ.cut([(3, box)], tools)
    occ.synchronize()
    gmsh.option.setNumber("Mesh.MeshSizeMax", size)
    gmsh.option.setNumber("Mesh.MeshSizeMin", min(size, hole_size) * 0.5)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    if axes:
        # Size field: hole_size on the hole walls (the cylindrical faces), growing to size.
        walls = [tag for dim, tag in gmsh.model.getEntities(2) if gmsh.model.getType(dim, tag) == "Cylinder"]
        dist = gmsh.model.mesh.field.add("Distance")
        gmsh.model.mesh.field.setNumbers(dist, "SurfacesList", walls)
        gmsh.model.mesh.field.setNumber(dist, "Sampling", 40)
        thr = gmsh.model.mesh.field.add("Threshold")
        gmsh.model.mesh.field.setNumber(thr, "InField", dist)
        gmsh.model.mesh.field.setNumber(thr, "SizeMin", hole_size)
        gmsh.model.mesh.field.setNumber(thr, "SizeMax", size)
        gmsh.model.mesh.field.setNumber(thr, "DistMin", 0.25 * r)
        gmsh.model.mesh.field.setNumber(thr, "DistMax", 0.25 * r + 2.0 * (size - hole_size))
        gmsh.model.mesh.field.setAsBackgroundMesh(thr)
    gmsh.option.setNumber("Mesh.ElementOrder", 2)
    gmsh.option.setNumber("Mesh.HighOrderOptimize", 0)
    gmsh.option.setNumber("Mesh.SecondOrderLinear", 0)
    gmsh.model.mesh.generate(3)
    mesh = from_gmsh()
    gmsh.clear()
    return mesh


def mesh_volume(mesh):
    """Volume of ``mesh`` (m³), integrated on its (curved) elements."""
    from skfem import Functional

    basis = Basis(mesh, ElementTetP2())
    return float(asm(Functional(lambda w: 1.0 + 0.0 * w.x[0]), basis))


# --------------------------------------------------------------------------- matrices
def assemble(mesh, material=STEEL):
    """Stiffness and consistent mass of ``mesh`` with quadratic tetrahedra.

    **Returns** ``(basis, K, M)``: the scikit-fem ``Basis`` of ``ElementVector(ElementTetP2)``
    and the two sparse matrices (CSR), in N/m and kg.
    """
    basis = Basis(mesh, ElementVector(ElementTetP2()))
    lam, mu = lame_parameters(material.youngs, material.poisson)
    stiffness = asm(linear_elasticity(lam, mu), basis)
    rho = material.density

    @BilinearForm
    def mass(u, v, _):
        return rho * dot(u, v)

    return basis, stiffness.tocsr(), asm(mass, basis).tocsr()


def dof_components(basis):
    """The displacement component (0 = x, 1 = y, 2 = z) of each degree of freedom."""
    comp = np.empty(basis.N, dtype=np.int8)
    for i in range(3):
        comp[basis.nodal_dofs[i]] = i
        comp[basis.edge_dofs[i]] = i
    return comp


def dofs_on_plane(basis, axis, value, components, tol=1e-9):
    """Degrees of freedom of ``components`` (a string of "x", "y", "z") at nodes on the plane
    {coordinate ``axis`` = ``value``} (``axis`` "x", "y" or "z"; ``tol`` m)."""
    on = np.abs(basis.doflocs[COMPONENTS[axis]] - value) <= tol
    comp = dof_components(basis)
    wanted = np.isin(comp, [COMPONENTS[c] for c in components])
    return np.flatnonzero(on & wanted)


def symmetry_dofs(basis, axis, value, kind):
    """The constrained degrees of freedom of a mirror plane {``axis`` = ``value``}: ``kind``
    "symmetric" fixes the normal component, "antisymmetric" the two tangential ones."""
    if kind == "symmetric":
        return dofs_on_plane(basis, axis, value, axis)
    if kind == "antisymmetric":
        return dofs_on_plane(basis, axis, value, "".join(c for c in "xyz" if c != axis))
    raise ValueError(f"kind = {kind!r}: not 'symmetric' or 'antisymmetric'")


# --------------------------------------------------------------------------- eigenpairs
def eigenmodes(stiffness, mass, count, fixed=(), shift_hz=-10.0):
    """The ``count`` lowest modes of K φ = ω² M φ with the degrees of freedom ``fixed`` held.

    Shift-invert Lanczos about ω_s² = −(2π ``shift_hz``)² (negative, so K − ω_s² M is positive
    definite even for a free structure), factorised once by SuperLU. **Returns**
    ``(frequencies_hz, modes)``: ascending; a rigid-body mode's (ω² ≈ 0, possibly slightly
    negative) is reported with its sign, −√|ω²|/2π; ``modes`` (N, count), mass-normalised, zero
    on ``fixed``.
    """
    n = stiffness.shape[0]
    free = np.setdiff1d(np.arange(n), np.asarray(fixed, dtype=np.int64))
    k = stiffness[free][:, free]
    m = mass[free][:, free]
    sigma = -((2.0 * math.pi * shift_hz) ** 2) if shift_hz < 0 else (2.0 * math.pi * shift_hz) ** 2
    a = (k - sigma * m).tocsc()
    lu = sla.splu(a, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    op = sla.LinearOperator(a.shape, matvec=lu.solve, dtype=np.float64)
    rng = np.random.default_rng(0)  # a fixed start vector: the same modes on every run
    # A Krylov space of at least count + 20 vectors: with ARPACK's default (2 count + 1) a few
    # modes with repeated pairs (the square plate's) take many restarts.
    w, v = sla.eigsh(k, k=count, M=m, sigma=sigma, OPinv=op, which="LM", v0=rng.standard_normal(len(free)),
                     ncv=min(len(free) - 1, max(2 * count + 1, count + 20)))
    order = np.argsort(w)
    w, v = w[order], v[:, order]
    full = np.zeros((n, count))
    full[free] = v
    return np.sign(w) * np.sqrt(np.abs(w)) / (2.0 * math.pi), full


def nonzeros(stiffness):
    """Nonzeros of ``stiffness`` (for reporting the problem size)."""
    return int(sp.csr_matrix(stiffness).nnz)


# --------------------------------------------------------------------------- mode families
def component_energy(basis, mass, modes):
    """Share of each mode's kinetic energy (φᵀMφ) in the x, y and z displacements: (count, 3).

    The consistent mass of ``assemble`` couples no two components, so the shares add to 1.
    """
    comp = dof_components(basis)
    out = np.empty((modes.shape[1], 3))
    for i in range(3):
        sel = (comp == i).astype(float)
        masked = modes * sel[:, None]
        out[:, i] = np.einsum("ij,ij->j", masked, mass @ masked)
    return out / out.sum(axis=1, keepdims=True)


FAMILIES = ("vertical bending", "lateral bending", "torsion", "axial")


def beam_families(basis, modes, length, width, height, slices=None):
    """Sort a bar's modes into ``FAMILIES`` by their cross-section motion.

    The nodes are grouped into ``slices`` slices along x (default: one per node plane of an
    extruded mesh, at most 400); in each, the rigid motion of the section (translations
    ū, v̄, w̄ along x, y, z and the twist θ about x) is fitted to the nodal displacements by
    least squares. Each family's share is the slice-summed kinetic energy of its motion:
    vertical bending w̄², lateral bending v̄², axial ū², torsion θ²(b² + h²)/12.
    **Returns** ``(labels, shares)``: the family with the largest share for each mode, and the
    shares (count, 4) in ``FAMILIES`` order.
    """
    comp = dof_components(basis)
    loc = basis.doflocs
    sel = {i: np.flatnonzero(comp == i) for i in range(3)}
    # The same node carries the three components: order each component's dofs by node location.
    keys = [np.lexsort((loc[2, s], loc[1, s], loc[0, s])) for s in sel.values()]
    idx = [sel[i][keys[i]] for i in range(3)]
    x, y, z = loc[0, idx[0]], loc[1, idx[0]], loc[2, idx[0]]
    if slices is None:
        planes, bins = np.unique(np.round(x / length, 9), return_inverse=True)
        if len(planes) > 400:
            slices = 400
    if slices is not None:
        bins = np.clip((x / length * slices).astype(int), 0, slices - 1)
    nb = bins.max() + 1
    polar = (width**2 + height**2) / 12.0
    shares = np.zeros((modes.shape[1], 4))
    for j in range(modes.shape[1]):
        ux, uy, uz = (modes[idx[i], j] for i in range(3))
        e = np.zeros(4)
        for b in range(nb):
            s = bins == b
            if s.sum() < 4:
                continue
            ys, zs = y[s] - y[s].mean(), z[s] - z[s].mean()
            # u_y = v − θ z, u_z = w + θ y (least squares for v, w, θ); u_x mean for ū.
            a = np.zeros((2 * s.sum(), 3))
            a[: s.sum(), 0], a[: s.sum(), 2] = 1.0, -zs
            a[s.sum():, 1], a[s.sum():, 2] = 1.0, ys
            sol = np.linalg.lstsq(a, np.concatenate([uy[s], uz[s]]), rcond=None)[0]
            v, w, theta = sol
            e += np.array([w**2, v**2, theta**2 * polar, ux[s].mean() ** 2])
        shares[j] = e / max(e.sum(), 1e-300)
    labels = [FAMILIES[int(np.argmax(s))] for s in shares]
    return labels, shares


# --------------------------------------------------------------------------- convergence
def richardson(sizes, values, order=None, safety=None):
    """Richardson extrapolation of ``values`` computed on meshes of characteristic ``sizes``
    (three, coarse to fine; any consistent measure, e.g. (number of dofs)^(−1/3)).

    The observed order p solves (f₁ − f₂)/(f₂ − f₃) = (h₁ᵖ − h₂ᵖ)/(h₂ᵖ − h₃ᵖ). Where the
    three values converge monotonically with 0.5 ≤ p ≤ 8, that p is used with safety factor
    1.25, else ``order`` (default 2, a conservative bound for quadratic elements on curved
    walls) with safety factor 3 (Roache's grid-convergence index, GCI). ``order`` given
    forces that order. **Returns** a dict: ``extrapolated`` f₃ + (f₃ − f₂)/((h₂/h₃)ᵖ − 1),
    ``error`` = |extrapolated − f₃| (the estimated discretisation error of the finest mesh),
    ``gci`` = safety · error (a bound on it), ``order`` p, ``observed_order`` (or None) and
    ``monotone``.
    """
    h1, h2, h3 = (float(s) for s in sizes)
    f1, f2, f3 = (float(v) for v in values)
    d12, d23 = f1 - f2, f2 - f3
    monotone = d12 * d23 > 0 and abs(d12) > abs(d23)
    observed = None
    if monotone:
        ratio = d12 / d23

        def g(p):
            return (h1**p - h2**p) / (h2**p - h3**p) - ratio

        lo, hi = 0.05, 12.0
        if g(lo) * g(hi) < 0:
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                if g(lo) * g(mid) <= 0:
                    hi = mid
                else:
                    lo = mid
            observed = 0.5 * (lo + hi)
    if order is not None:
        p, fs = float(order), 1.25 if safety is None else safety
    elif observed is not None and 0.5 <= observed <= 8.0:
        p, fs = observed, 1.25 if safety is None else safety
    else:
        p, fs = 2.0, 3.0 if safety is None else safety
    if d23 == 0.0:
        extrapolated = f3
    else:
        extrapolated = f3 - d23 / ((h2 / h3) ** p - 1.0)
    error = abs(extrapolated - f3)
    return {"extrapolated": extrapolated, "error": error, "gci": fs * error, "order": p,
            "observed_order": observed, "monotone": bool(monotone)}
