"""The one way this package builds its CasADi Functions, and the helpers that take numpy and CasADi alike."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["exp", "spd_solve", "sx_function"]


def exp(x: Any) -> Any:
    """e^x for numpy values and CasADi symbols alike (the closed forms of (22) and (T1) take both)."""
    return ca.exp(x) if isinstance(x, (ca.SX, ca.MX)) else np.exp(x)


def sx_function(name: str, inputs: Sequence[ca.SX], outputs: Sequence[ca.SX], input_names: Sequence[str],
                output_names: Sequence[str]) -> ca.Function:
    """A named SX Function with common-subexpression elimination (halves the instruction count here)."""
    return ca.Function(name, list(inputs), list(outputs), list(input_names), list(output_names), {"cse": True})


def spd_solve(A: ca.SX, B: ca.SX) -> ca.SX:
    """A^-1 B for a symmetric positive definite SX matrix A, by a symbolic Cholesky factorisation.

    CasADi's generic symbolic ``solve`` (unpivoted QR) loses about 1e-8 here; Cholesky is backward stable
    for SPD matrices without pivoting, which is what a symbolic factorisation can offer.
    """
    n = A.shape[0]
    L = [[ca.SX(0.0)] * n for _ in range(n)]
    for j in range(n):
        d = A[j, j] - sum((L[j][k] ** 2 for k in range(j)), ca.SX(0.0))
        L[j][j] = ca.sqrt(d)
        for i in range(j + 1, n):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0.0))) / L[j][j]
    cols = []
    for c in range(B.shape[1]):
        y: list[ca.SX] = []
        for i in range(n):  # L y = b
            y.append((B[i, c] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0.0))) / L[i][i])
        x = [ca.SX(0.0)] * n
        for i in reversed(range(n)):  # L^T x = y
            x[i] = (y[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0.0))) / L[i][i]
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)
