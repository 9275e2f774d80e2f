"""The one way this package builds its CasADi Functions."""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

__all__ = ["sx_function"]


def sx_function(name: str, inputs: Sequence[ca.SX], outputs: Sequence[ca.SX], input_names: Sequence[str],
                output_names: Sequence[str]) -> ca.Function:
    """A named SX Function with common-subexpression elimination (halves the instruction count here)."""
    return ca.Function(name, list(inputs), list(outputs), list(input_names), list(output_names), {"cse": True})
