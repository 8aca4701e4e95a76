"""Small dense solves without LAPACK custom calls, batched over a leading axis.

``jnp.linalg.solve`` and ``jnp.linalg.lstsq`` on CPU call LAPACK through custom calls that
split a batch over XLA's intra-op thread pool and wait for it (jaxlib 0.10.2
``ParallelBatchMap``). When two such calls run at once, from independent parts of one
computation or from two devices' computations in one process, their waits can take every
worker and the process hangs: observed here with ``zgetrf`` under two forced host devices
and with ``dgesdd`` (15 independent batched fits under ``vmap``); the same re-entrancy wedge
is reported for XLA's FFT. The routines below are plain XLA operations, so they cannot
wedge. ``tests/leaf/test_linalg.py`` reproduces the wedge (a batched ``zgetrf`` under
``shard_map`` on two host devices, in a child process pinned to two CPUs) as an expected
failure: it turns into a failure once a jax release no longer hangs, and this workaround can
go. ``solve`` uses LAPACK while this process has one device (it is 2–4× faster there and a
chain of solves never overlaps) and the plain LU otherwise; ``lstsq3`` (the
half-power fit's three columns) is always plain. Derivatives: ``solve`` goes through
``lax.custom_linear_solve`` (implicit differentiation; the factors are not differentiated,
as in ``jnp.linalg.solve``), ``lstsq3`` through its arithmetic.

``dynamic_solve`` (the last section) replaces the LU per line by one eigen-decomposition of
the uncondensed system for every line; its LAPACK calls (``geev``, the small inverses, the
fallback LU) form one chain, so they never overlap either.
"""

import functools

import jax
import jax.numpy as jnp


def lu_factor(a):
    """Partial-pivoting LU of a batch ``a`` (B, n, n): **returns** (lu, perm), batch *last*
    ((n, n, B) and (n, B)), with ``a[b, perm[:, b]] = L U``, L unit lower (below the
    diagonal of lu) and U upper. Rows are Python lists of (n, B) arrays and row swaps are
    selects, so XLA sees only elementwise work over the batch."""
    n = a.shape[-1]
    rows = [jnp.moveaxis(a[:, i, :], 0, -1) for i in range(n)]  # row i: (n, B)
    perm = [jnp.full(a.shape[:1], i) for i in range(n)]
    for k in range(n - 1):
        p = k + jnp.argmax(jnp.stack([jnp.abs(rows[i][k]) for i in range(k, n)]), axis=0)
        row_k, perm_k = rows[k], perm[k]
        for i in range(k + 1, n):  # row k <- row p, row p <- row k
            chosen = p == i
            rows[k], perm[k] = jnp.where(chosen, rows[i], rows[k]), jnp.where(chosen, perm[i], perm[k])
            rows[i], perm[i] = jnp.where(chosen, row_k, rows[i]), jnp.where(chosen, perm_k, perm[i])
        pivot = rows[k][k]
        for i in range(k + 1, n):
            f = rows[i][k] / pivot
            rows[i] = jnp.concatenate([rows[i][:k], f[None], rows[i][k + 1:] - f * rows[k][k + 1:]])
    return jnp.stack(rows), jnp.stack(perm)


def lu_solve(lu, perm, b, transpose=False):
    """Solve A x = b (or Aᵀ x = b) for a batch b (B, n) with ``lu_factor``'s factors."""
    n = lu.shape[0]
    zero = jnp.zeros(b.shape[:1], jnp.result_type(lu, b))
    if not transpose:  # x = U⁻¹ L⁻¹ P b
        y = []
        for i in range(n):
            yi = sum((jnp.where(perm[i] == j, b[:, j], 0) for j in range(n)), start=zero)
            y.append(yi - sum((lu[i, j] * y[j] for j in range(i)), start=zero))
        x = [None] * n
        for i in reversed(range(n)):
            x[i] = (y[i] - sum((lu[i, j] * x[j] for j in range(i + 1, n)), start=zero)) / lu[i, i]
        return jnp.stack(x, axis=1)
    # Aᵀ = Uᵀ Lᵀ P: z = U⁻ᵀ b, w = L⁻ᵀ z, x = Pᵀ w
    z = []
    for i in range(n):
        z.append((b[:, i] - sum((lu[j, i] * z[j] for j in range(i)), start=zero)) / lu[i, i])
    w = [None] * n
    for i in reversed(range(n)):
        w[i] = z[i] - sum((lu[j, i] * w[j] for j in range(i + 1, n)), start=zero)
    return jnp.stack([sum((jnp.where(perm[i] == j, w[i], 0) for i in range(n)), start=zero) for j in range(n)],
                     axis=1)


def solve(a, b, plain=None):
    """x with a[i] x[i] = b[i] for a batch a (B, n, n), b (B, n); differentiable in a and b.
    ``plain`` (default: more than one local device) forces the LAPACK-free LU."""
    if plain is None:
        plain = jax.local_device_count() > 1
    if not plain:
        return jnp.linalg.solve(a, b[..., None])[..., 0]
    lu, perm = jax.lax.stop_gradient(lu_factor(a))

    def matvec(x):
        return jnp.einsum("bij,bj->bi", a, x)

    return jax.lax.custom_linear_solve(matvec, b, lambda _, r: lu_solve(lu, perm, r),
                                       transpose_solve=lambda _, r: lu_solve(lu, perm, r, transpose=True))


def lstsq3(basis, y):
    """Least-squares coefficients of three columns, ``basis`` (m, 3), ``y`` (m,), by
    modified Gram–Schmidt on [basis | y] (backward stable for least squares)."""
    q = [basis[:, 0], basis[:, 1], basis[:, 2]]
    r = {}
    rhs = y
    for i in range(3):
        for j in range(i):
            r[j, i] = jnp.dot(q[j], q[i])
            q[i] = q[i] - r[j, i] * q[j]
        r[i, i] = jnp.sqrt(jnp.dot(q[i], q[i]))
        q[i] = q[i] / r[i, i]
    c = []
    for i in range(3):
        c.append(jnp.dot(q[i], rhs))
        rhs = rhs - c[i] * q[i]
    x2 = c[2] / r[2, 2]
    x1 = (c[1] - r[1, 2] * x2) / r[1, 1]
    x0 = (c[0] - r[0, 1] * x1 - r[0, 2] * x2) / r[0, 0]
    return jnp.stack([x0, x1, x2])


# ---------------------------------------------------------------- eigen-expansion of a pass

#: Above this condition estimate ‖V‖‖V⁻¹‖ of the eigenvectors ``dynamic_solve`` falls back to
#: the LU per line: near a coalescence of eigenvalues (a critically damped sphere, a Jordan
#: block) the expansion loses accuracy, relative error ≈ 2e-19 κ on the paper's beam, O(1) at
#: an exact Jordan block; κ is 1e5–5e6 away from critical damping (docs/MODEL.md §16).
SPECTRAL_CONDITION_LIMIT = 1e10


def spectral_ready():
    """Whether ``dynamic_solve`` may use the eigen-expansion: ``eig`` exists on CPU only, and
    with several devices concurrent LAPACK calls can wedge (above)."""
    return jax.default_backend() == "cpu" and jax.local_device_count() == 1


@jax.jit
def rigid_split(mass, null):
    """The damping-independent part of ``spectral_factor``: (q, m_inv, rigid) for the
    symmetric positive definite ``mass`` (N, N) and the rigid-body motions ``null`` (N, r),
    whose leading r×r block is the identity.

    x = Nα + Qβ with Q (N, N − r) the M-orthogonal complement of N: every coordinate but the
    r leading ones, minus its M-projection on N. Where K N = C N = 0, Nᵀ(K + iωC − ω²M) =
    −ω²NᵀM, so α = −(NᵀMN)⁻¹Nᵀb/ω² (``rigid`` = −N(NᵀMN)⁻¹Nᵀ) and β solves the reduced
    system of ``spectral_factor``, which has no zero eigenvalue. ``m_inv`` = (QᵀMQ)⁻¹."""
    size, r = null.shape
    keep = jnp.eye(size)[:, r:]
    mn = mass @ null
    gram_inv = jnp.linalg.inv(null.T @ mn) if r else jnp.zeros((0, 0))
    q = keep - null @ (gram_inv @ (mn.T @ keep))
    return q, jnp.linalg.inv(q.T @ mass @ q), -null @ gram_inv @ null.T


@jax.jit
def spectral_factor(split, stiffness, damping):
    """The eigen-expansion of (K + iωC − ω²M)⁻¹ for ``rigid_split``'s ``split`` of M:
    **returns** ((λ, into, out, rigid), κ) with x_l = out diag(1/(iω_l − λ)) into b_l +
    rigid b_l/ω_l², and κ = ‖V‖‖V⁻¹‖.

    The reduced system (K_r + iωC_r − ω²M_r)β = Qᵀb (K_r = QᵀKQ, …) in first-order form
    S = [[0, I], [−M_r⁻¹K_r, −M_r⁻¹C_r]] = V diag(λ) V⁻¹ gives
    β = [I 0] V diag(1/(iω − λ)) V⁻¹ [0; M_r⁻¹Qᵀb].
    """
    q, m_inv, rigid = split
    m = q.shape[1]
    state = jnp.block([[jnp.zeros((m, m)), jnp.eye(m)], [-m_inv @ (q.T @ stiffness @ q), -m_inv @ (q.T @ damping @ q)]])
    lam, v = jnp.linalg.eig(state)
    v_inv = jnp.linalg.inv(v)
    kappa = jnp.linalg.norm(v) * jnp.linalg.norm(v_inv)
    return (lam, v_inv[:, m:] @ (m_inv @ q.T), q @ v[:m], rigid), kappa


@jax.jit
def spectral_apply(factor, w, b):
    """x_l on the leading n coordinates for loads ``b`` on them (the others unloaded): (lines,
    n), or (n,) the same load on every line; at ``w`` (lines,) rad/s, all nonzero:
    ``spectral_factor``'s expansion, in real arithmetic. One load folds into the residues
    (h_r = out_r (into_r · b), so x = [1/(iω − λ)] h: one product over the lines, not two)."""
    lam, into, out, rigid = factor
    n = b.shape[-1]
    re, im = -jnp.real(lam)[None], w[:, None] - jnp.imag(lam)[None]  # iω − λ
    den = re * re + im * im
    if b.ndim == 1:
        h = (into[:, :n] @ b)[:, None] * out[:n].T  # (2m, n)
        return _product(re / den, -im / den, h) + (rigid[:n, :n] @ b)[None] / w[:, None] ** 2
    coef = b @ into[:, :n].T
    cr, ci = jnp.real(coef), jnp.imag(coef)
    p = _product((re * cr + im * ci) / den, (re * ci - im * cr) / den, out[:n].T)  # coef/(iω − λ) @ outᵀ
    return p + (b @ rigid[:n, :n].T) / w[:, None] ** 2


def _product(ar, ai, b):
    """(ar + i ai) @ b for real ``ar``, ``ai`` and complex ``b``, as four real products."""
    br, bi = jnp.real(b), jnp.imag(b)
    return (ar @ br - ai @ bi) + 1j * (ar @ bi + ai @ br)


def _solver(system, dynamic, operands, w):
    """(solve(b), f) of ``dynamic_solve``, undifferentiated: solve(b) is the lines' response to
    ``b`` ((lines, n), or (n,) on every line) by the expansion, or by ``solve``'s LU after it
    where κ ≥ ``SPECTRAL_CONDITION_LIMIT`` (two LAPACK calls never overlap: above)."""
    mass, stiffness, damping, null, f = system(operands)
    factor, kappa = spectral_factor(rigid_split(mass, null), stiffness, damping)

    def fallback(b):
        a, _ = jax.lax.optimization_barrier((product_matrices(dynamic, operands, w, f.shape[0]), kappa))
        return solve(a, jnp.broadcast_to(b, a.shape[:2]))

    return lambda b: jax.lax.cond(kappa < SPECTRAL_CONDITION_LIMIT, spectral_apply, lambda _, __, b: fallback(b),
                                  factor, w, b), f


@functools.partial(jax.jit, static_argnums=(0, 3))
def product_matrices(dynamic, operands, w, n):
    """The matrices (lines, n, n) of the product ``dynamic``, column by column."""
    unit = jnp.broadcast_to(jnp.eye(n, dtype=complex)[:, None], (n, w.shape[0], n))
    return jax.vmap(lambda e: dynamic(operands, w, e), out_axes=-1)(unit)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def dynamic_solve(system, dynamic, operands, w):
    """x (lines, n) with a_l x_l = f on every line l, for the complex-symmetric dynamic
    stiffness a_l at ``w`` (lines,) rad/s, all nonzero, given as its product
    ``dynamic(operands, w, y)`` = (a_l y_l)_l: the uncondensed system K + iω_l C − ω_l² M
    condensed onto its leading n coordinates (unloaded elsewhere), where
    (M, K, C, null, f) = ``system(operands)``, f (n,) and K, C vanishing on the rigid
    motions ``null`` (N, r). Differentiable in ``operands`` (a pytree; ``w`` is not
    differentiated).

    One eigen-decomposition of (M, K, C) for every line (``spectral_factor``), or ``solve``'s
    LU per line where the eigenvectors are ill-conditioned. The derivative is implicit,
    ẋ = a⁻¹(ḟ − ȧx), by the same solve (``lax.custom_linear_solve``, symmetric): ``eig`` is
    never differentiated, a itself is formed only in the fallback (ȧx is the tangent of the
    product at x), and the choice between expansion and LU sits inside the linear solve, so
    linearising it keeps no LU-sized residuals. Under ``vmap`` both branches run
    (``lax.cond`` becomes a select): prefer ``lax.map``."""
    solver, f = _solver(system, dynamic, operands, w)
    return solver(f)


@dynamic_solve.defjvp
def _dynamic_solve_jvp(system, dynamic, primals, tangents):
    (operands, w), (tangent, _) = primals, tangents
    solver, f = _solver(system, dynamic, operands, w)
    x = solver(f)
    a_dot_x = jax.jvp(lambda o: dynamic(o, w, x), (operands,), (tangent,))[1]
    f_dot = jax.jvp(lambda o: system(o)[4], (operands,), (tangent,))[1]
    x_dot = jax.lax.custom_linear_solve(lambda y: dynamic(operands, w, y), f_dot[None] - a_dot_x,
                                        lambda _, r: solver(r), symmetric=True)
    return x, x_dot
