"""Problem settings and solver options as frozen, validated, serialisable data."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from .errors import InvalidInputError

__all__ = ["GaitSettings", "SolverOptions"]


def _validate(obj: Any, positive: tuple[str, ...], ints: tuple[str, ...] = ()) -> None:
    for name in positive:
        value = getattr(obj, name)
        kind = "an integer" if name in ints else "a number"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InvalidInputError(f"{type(obj).__name__}.{name} must be {kind} > 0, got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise InvalidInputError(f"{type(obj).__name__}.{name} must be finite and > 0, got {value!r}")
        if name in ints and value != int(value):
            raise InvalidInputError(f"{type(obj).__name__}.{name} must be an integer, got {value!r}")
        object.__setattr__(obj, name, int(value) if name in ints else float(value))


class _Data:
    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Any:
        known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(data) - known)
        if unknown:
            raise InvalidInputError(f"unknown {cls.__name__} fields {unknown}; allowed: {sorted(known)}")
        return cls(**data)


@dataclasses.dataclass(frozen=True)
class GaitSettings(_Data):
    """The default gait problem (26) of DESIGN.md section 4.

    Attributes:
        epsilon: gain of (17) and (22) [1/s].
        n_nodes: nodes in time at which the path constraints are imposed (Chebyshev-Lobatto).
        clearance: h_max of the swing-foot clearance h(tau) = h_max sin(pi tau) [m].
        min_step_length: lower bound on d [m].
        max_landing_speed: bound on the landing sole's horizontal speed [m/s].
        n_quadrature: Gauss-Legendre nodes for J1 inside the optimiser.
    """

    epsilon: float = 8.0
    n_nodes: int = 41
    clearance: float = 0.02
    min_step_length: float = 0.20
    max_landing_speed: float = 0.10
    n_quadrature: int = 32

    def __post_init__(self) -> None:
        _validate(self, ("epsilon", "n_nodes", "clearance", "min_step_length", "max_landing_speed",
                         "n_quadrature"), ints=("n_nodes", "n_quadrature"))
        if self.n_nodes < 5:
            raise InvalidInputError(f"GaitSettings.n_nodes must be >= 5, got {self.n_nodes}")


@dataclasses.dataclass(frozen=True)
class SolverOptions(_Data):
    """IPOPT options (MUMPS or SPRAL only: ma97 crashes the process, DESIGN.md section 7).

    Attributes:
        hessian: ``"exact"`` (second derivatives of the whole NLP, quadratic convergence) or
            ``"gauss-newton"`` (2 Jr^T Jr of the least-squares objective J1 = r^T r: cheaper iterations,
            more of them).
        graph: ``"sx"`` (expanded scalar graph: slower to build, faster to evaluate) or ``"mx"``.
    """

    tol: float = 1e-8
    constr_viol_tol: float = 1e-9
    max_iter: int = 500
    max_cpu_time: float = 60.0
    linear_solver: str = "mumps"
    print_level: int = 0
    hessian: str = "exact"
    graph: str = "sx"

    def __post_init__(self) -> None:
        _validate(self, ("tol", "constr_viol_tol", "max_iter", "max_cpu_time"), ints=("max_iter",))
        if self.linear_solver not in ("mumps", "spral"):
            raise InvalidInputError(
                f"SolverOptions.linear_solver must be 'mumps' or 'spral', got {self.linear_solver!r}"
            )
        if self.hessian not in ("exact", "gauss-newton"):
            raise InvalidInputError(f"SolverOptions.hessian must be 'exact' or 'gauss-newton', got {self.hessian!r}")
        if self.graph not in ("sx", "mx"):
            raise InvalidInputError(f"SolverOptions.graph must be 'sx' or 'mx', got {self.graph!r}")
        if not (isinstance(self.print_level, int) and 0 <= self.print_level <= 12):
            raise InvalidInputError(f"SolverOptions.print_level must be an int in [0, 12], got {self.print_level!r}")
