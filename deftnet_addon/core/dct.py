"""Orthonormal DCT-II matrices (method.md B.1)."""
import numpy as np


def dct_matrix(length: int) -> np.ndarray:
    """(L, L) orthonormal DCT-II: C[k, i] = w_k cos(pi (i + 1/2) k / L); inverse = C.T."""
    k = np.arange(length)[:, None]
    i = np.arange(length)[None, :]
    c = np.cos(np.pi * (i + 0.5) * k / length) * np.sqrt(2.0 / length)
    c[0] = np.sqrt(1.0 / length)
    return c


def idct_matrix(length: int) -> np.ndarray:
    """(L, L) inverse of :func:`dct_matrix` (its transpose)."""
    return dct_matrix(length).T
