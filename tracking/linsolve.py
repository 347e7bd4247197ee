"""Small dense linear solves inside the numba fit kernels.

The per-ball, per-pair and per-heap Levenberg-Marquardt fits of chamber mode
solve a handful of normal equations per pixel pass; a library call per solve
would cost more than the solve.  One kernel does the elimination for all of
them; :func:`damp` builds the damped system and :func:`take_trial` accepts a
step, as every one of those fits does.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def eliminate(m, n, tiny, out):
    """Solve the augmented system ``m`` (n x (n + 1)) in place by Gaussian
    elimination with partial (row) pivoting and back substitution.

    Parameters
    ----------
    m : ndarray, shape (>= n, >= n + 1)
        Augmented matrix [A | b]; overwritten.
    n : int
        Number of unknowns.
    tiny : float
        A pivot of magnitude at most ``tiny`` means the system does not
        determine that unknown.
    out : ndarray, shape (>= n,)
        The solution x, written in ``out[:n]``.

    Returns
    -------
    bool
        False when a pivot vanishes (``out`` is then not written completely).
    """
    for col in range(n):
        piv = col
        for row in range(col + 1, n):
            if abs(m[row, col]) > abs(m[piv, col]):
                piv = row
        if abs(m[piv, col]) <= tiny:
            return False
        if piv != col:
            for k in range(n + 1):
                tmp = m[col, k]
                m[col, k] = m[piv, k]
                m[piv, k] = tmp
        inv = 1.0 / m[col, col]
        for row in range(col + 1, n):
            f = m[row, col] * inv
            if f != 0.0:
                for k in range(col, n + 1):
                    m[row, k] -= f * m[col, k]
    for row in range(n - 1, -1, -1):
        acc = m[row, n]
        for k in range(row + 1, n):
            acc -= m[row, k] * out[k]
        out[row] = acc / m[row, row]
    return True


@njit(cache=True)
def damp(a, b, lam, n, m):
    """Write the Levenberg-Marquardt system ``[A + lam diag(A) | b]`` into ``m``.

    Parameters
    ----------
    a : ndarray, shape (>= n, >= n)
        Normal matrix A.
    b : ndarray, shape (>= n,)
        Right-hand side.
    lam : float
        Damping factor.
    n : int
        Number of unknowns.
    m : ndarray, shape (>= n, >= n + 1)
        Receives the augmented matrix in ``m[:n, :n + 1]``.

    Returns
    -------
    float
        The largest ``|A_ii|`` (the scale of the pivot threshold).
    """
    big = 0.0
    for i in range(n):
        for k in range(n):
            m[i, k] = a[i, k]
        m[i, i] += lam * a[i, i]
        m[i, n] = b[i]
        big = max(big, abs(a[i, i]))
    return big


@njit(cache=True)
def take_trial(p, trial, a, at, b, bt, res, rt, n_par, n_res):
    """Accept a trial step: parameters, normal equations and residuals become the trial's.

    ``p``, ``b`` (n_par,), ``a`` (n_par, n_par) and ``res`` (n_res,) are
    overwritten by ``trial``, ``bt``, ``at`` and ``rt``.
    """
    for t in range(n_res):
        res[t] = rt[t]
    for i in range(n_par):
        p[i] = trial[i]
        b[i] = bt[i]
        for j in range(n_par):
            a[i, j] = at[i, j]
