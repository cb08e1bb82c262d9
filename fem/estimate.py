"""The force estimate of one frame and the quantities derived from it."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from fem.sparse_solver import SolveResult

if TYPE_CHECKING:
    from fem.model import BubbleModel


def pressure_load(delta_p: float, vertex_areas: np.ndarray, vertex_normals: np.ndarray) -> np.ndarray:
    """(M, 3) N: the air-pressure load ``dp a n`` at every vertex."""
    return delta_p * vertex_areas[:, None] * vertex_normals


def direct_forces(stiffness, displacements: np.ndarray, load: np.ndarray) -> np.ndarray:
    """(M, 3) N: force on the membrane ``F = K U - dp a n``; ``stiffness`` the (3M, 3M) sparse K, N/m,
    ``displacements`` (M, 3) m, ``load`` the (M, 3) N pressure load.

    Also for F frames at once: ``displacements`` (F, M, 3) and ``load`` (F, M, 3) or (M, 3)
    give (F, M, 3)."""
    if displacements.ndim == 2:
        return (stiffness @ displacements.ravel()).reshape(-1, 3) - load
    frames = displacements.reshape(len(displacements), -1)
    return (stiffness @ frames.T).T.reshape(displacements.shape) - load


@dataclass(frozen=True, eq=False)
class Estimate:
    """Forces on a membrane for one frame, with the pressure and net wrench derived from them.

    Attributes:
        model: the `BubbleModel` that produced it.
        forces: (M, 3) float64, N, force the environment applies at each vertex; on rim
            vertices these are the clamp reactions.
        displacements: (M, 3) float64, m, the displacements used (the solver's u when sparse).
        delta_p: Pa, air pressure change used.
        sparsity: lambda, m^2/N, that produced it (0 for the direct estimate).
        solve: the group-sparse solver's result (iterations, duality gap), None when direct.
        linearised: nonlinear membrane, group-sparse estimate expanded at a first estimate:
            that first (linearised) solve's result, whose state warm-starts the next frame's
            first solve; None otherwise.
    """

    model: "BubbleModel"
    forces: np.ndarray
    displacements: np.ndarray
    delta_p: float
    sparsity: float = 0.0
    solve: SolveResult | None = field(default=None, repr=False)
    linearised: SolveResult | None = field(default=None, repr=False)

    @property
    def converged(self) -> bool:
        """False when the sparse solver stopped at its sweep bound before certifying its duality gap
        (the forces are then its best point, not certified; the nonlinear membrane's first,
        linearised solve counts too); always True for the direct estimate. `BubbleModel.estimate`
        warns (`fem.UnconvergedSolveWarning`) when it returns one that is False."""
        return self.solve is None or (bool(self.solve.converged)
                                      and (self.linearised is None or bool(self.linearised.converged)))

    @property
    def iterations(self) -> int:
        """Iterations the sparse solve took (0 for the direct estimate): ADMM sweeps, Newton steps
        or small-sparsity-limit steps, as ``solve.method`` says."""
        return 0 if self.solve is None else int(self.solve.iterations)

    @cached_property
    def pressure(self) -> np.ndarray:
        """(M, 3) float64, Pa: traction, forces / vertex areas."""
        return self.forces / self.model.vertex_areas[:, None]

    @cached_property
    def normal_pressure(self) -> np.ndarray:
        """(M,) float64, Pa: normal traction, positive when pushing into the bubble."""
        return -np.einsum("ij,ij->i", self.pressure, self.model.vertex_normals)

    @cached_property
    def net_force(self) -> np.ndarray:
        """(3,) float64, N: sum of the forces over non-rim vertices."""
        return self.forces[self.model.interior].sum(axis=0)

    @cached_property
    def net_torque(self) -> np.ndarray:
        """(3,) float64, N*m: sum of ``p x f`` over non-rim vertices, p the reference positions
        (linear membrane) or the deformed ones, reference plus displacements (nonlinear).

        Each keeps the torque consistent with its model: the linear stiffness is exactly
        torque-free about the reference shape, the nonlinear internal forces about the deformed one.
        """
        model = self.model
        interior = model.interior
        positions = model.vertices + self.displacements if getattr(model, "membrane", "linear") == "nonlinear" \
            else model.vertices
        return np.cross(positions[interior], self.forces[interior]).sum(axis=0)

    @cached_property
    def contact_mask(self) -> np.ndarray:
        """(M,) bool: non-rim vertices whose normal pressure exceeds the model's threshold."""
        mask = self.normal_pressure > self.model.contact_threshold
        mask[self.model.rim] = False
        return mask

    @cached_property
    def contact_normal(self) -> np.ndarray:
        """(3,) unit: the mean outward normal of the contact, weighted by positive normal
        pressure times area over non-rim vertices (the model's z axis when nothing pushes)."""
        model = self.model
        weights = np.clip(self.normal_pressure, 0.0, None) * model.vertex_areas * model.interior
        if weights.sum() <= 0:
            return np.array([0.0, 0.0, 1.0])
        normal = weights @ model.vertex_normals
        return normal / np.linalg.norm(normal)

    @property
    def contact_area(self) -> float:
        """m^2: total lumped area of the vertices in contact."""
        return float(self.model.vertex_areas[self.contact_mask].sum())

    @property
    def wrench(self) -> np.ndarray:
        """(6,) float64: ``[net_force, net_torque]`` in N and N*m."""
        return np.concatenate([self.net_force, self.net_torque])

    def pressure_at(self, triangle_ids, barycentric) -> np.ndarray:
        """(P,) Pa: normal pressure interpolated inside triangles (see `BubbleModel.pressure_at`)."""
        return self.model.pressure_at(triangle_ids, barycentric, self.normal_pressure)
