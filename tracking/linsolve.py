"""Small dense linear solves inside the numba fit kernels.

The per-ball and per-pair Levenberg-Marquardt fits of chamber mode solve
a handful of normal equations per pixel pass; a library call per solve
would cost more than the solve.  One kernel does the elimination for both.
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
