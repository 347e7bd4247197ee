"""The Jensen-Shannon distance between histograms, shared by sample metrics and occupancy maps."""

from __future__ import annotations

import numpy as np

__all__ = ["js_from_counts"]


def js_from_counts(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Jensen-Shannon distance (base 2, in [0, 1]) between rows of two count or weight arrays.

    Parameters
    ----------
    p, q : ndarray, shape (B, K)
        Non-negative counts or weights per bin; each row is normalised here.

    Returns
    -------
    ndarray, shape (B,)
        ``sqrt(JSD)``; exactly 0 where a row of ``p`` equals that of ``q``.
    """
    p = p / np.sum(p, axis=-1, keepdims=True)
    q = q / np.sum(q, axis=-1, keepdims=True)
    m = 0.5 * (p + q)
    with np.errstate(divide="ignore", invalid="ignore"):
        kl_p = np.where(p > 0, p * np.log2(p / m), 0.0)
        kl_q = np.where(q > 0, q * np.log2(q / m), 0.0)
    div = 0.5 * np.sum(kl_p, axis=-1) + 0.5 * np.sum(kl_q, axis=-1)
    # Round-off can leave -1e-17 where p == q; the distance is the root of a non-negative number.
    return np.sqrt(np.maximum(div, 0.0))
