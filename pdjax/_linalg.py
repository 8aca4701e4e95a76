"""Small dense solves without LAPACK custom calls, batched over a leading axis.

``jnp.linalg.solve`` and ``jnp.linalg.lstsq`` on CPU call LAPACK through custom calls that
split a batch over XLA's intra-op thread pool and wait for it (jaxlib 0.10.2
``ParallelBatchMap``). When two such calls run at once, from independent parts of one
computation or from two devices' computations in one process, their waits can take every
worker and the process hangs: observed here with ``zgetrf`` under two forced host devices
and with ``dgesdd`` (15 independent batched fits under ``vmap``); the same re-entrancy wedge
is reported for XLA's FFT. The routines below are plain XLA operations, so they cannot
wedge. ``solve`` uses LAPACK while this process has one device (it is 2–4× faster there
and a chain of solves never overlaps) and the plain LU otherwise; ``lstsq3`` (the
half-power fit's three columns) is always plain. Derivatives: ``solve`` goes through
``lax.custom_linear_solve`` (implicit differentiation; the factors are not differentiated,
as in ``jnp.linalg.solve``), ``lstsq3`` through its arithmetic.
"""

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
