"""The geometrically nonlinear membrane: total-Lagrangian constant-strain triangles.

Beside the linear model of `fem.element` (strain linear in the displacements about the
reference shape), this kernel takes the internal forces from the deformed configuration
itself, so large rotations and changes of the bubble's curvature are carried exactly:

- kinematics: on every triangle the deformation gradient ``F = sum_a x_a (x) G_a`` (3 x 3,
  it maps the material triangle's tangent plane onto the deformed triangle), ``G_a`` the
  material gradient of corner a's linear shape function (`fem.element.shape_function_gradients`);
- strain: Green-Lagrange ``E = (F^T F - P) / 2``, ``P = I - N N^T`` the material triangle's
  tangent projector, so ``E`` lives in the material tangent plane and is exactly zero under
  any rigid motion;
- law: St. Venant-Kirchhoff plane stress with the linear model's E*t and Poisson ratio,
  ``S = lam tr(E) P + 2 mu E + S0``, ``lam = E t nu / (1 - nu^2)``, ``2 mu = E t / (1 + nu)``
  (second Piola-Kirchhoff stress resultant, N/m), plus an optional pre-stress ``S0``;
- internal force of corner a: ``f_a = A0 F S G_a`` (A0 the material area), the gradient of
  the strain energy ``A0 S:E / 2`` (for ``S0 = 0``);
- air pressure on the deformed shape: ``p a_i(x) n_i(x)``, the linear model's lumped vertex
  area times its area-weighted unit normal (`fem.geometry`), evaluated on the deformed
  vertices (a follower load; at ``x = X`` it is exactly the linear model's ``a n``);
- tangents: the consistent material + geometric stiffness of ``f_int`` and the load
  stiffness ``d(a n)/dx``, both assembled as (3M, 3M) CSR with the linear model's dof
  order (x0, y0, z0, x1, ...).

About an unstressed reference (no pre-stress, no gauge pressure) the internal-force tangent
at zero displacement is exactly the linear stiffness K, so the nonlinear direct estimate
agrees with ``F = K U - dp a n`` to first order in (U, dp).

All functions are vectorised over triangles (no per-element Python loop).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fem import geometry
from fem.assembly import assemble
from fem.element import shape_function_gradients
from fem.sparse_solver import spd_factor

STEP_RESIDUAL = 1e-8  # a Newton step's linear residual, relative, above which it is solved again with pivoting


@dataclass(frozen=True, eq=False)
class MaterialTriangles:
    """What the total-Lagrangian kernel needs from the material (stress-free or pre-stressed) mesh.

    Attributes:
        triangles: (T, 3) int.
        gradients: (T, 3, 3) 1/m, ``gradients[t, a]`` the material gradient G_a of corner a's
            shape function (a vector in the triangle's plane).
        areas: (T,) m^2, material areas A0.
        projectors: (T, 3, 3), tangent-plane projectors ``I - N N^T`` of the material triangles.
    """

    triangles: np.ndarray
    gradients: np.ndarray
    areas: np.ndarray
    projectors: np.ndarray

    @classmethod
    def from_mesh(cls, vertices: np.ndarray, triangles: np.ndarray) -> "MaterialTriangles":
        """From material vertices (M, 3) m and (T, 3) int triangles (already validated)."""
        crosses = geometry.triangle_crosses(vertices, triangles)
        areas = geometry.triangle_areas(crosses)
        normals = crosses / (2.0 * areas[:, None])  # (T, 3) unit
        gradients = shape_function_gradients(vertices, triangles, normals, areas)
        projectors = np.eye(3) - normals[:, :, None] * normals[:, None, :]
        for array in (gradients, areas, projectors):
            array.flags.writeable = False
        return cls(triangles, gradients, areas, projectors)


def lame_constants(stiffness: float, poisson: float) -> tuple[float, float]:
    """Plane-stress (lam, mu) times thickness, N/m, for E*t ``stiffness`` N/m and Poisson ``poisson``."""
    return stiffness * poisson / (1.0 - poisson**2), 0.5 * stiffness / (1.0 + poisson)


def deformation_gradients(positions: np.ndarray, material: MaterialTriangles) -> np.ndarray:
    """(T, 3, 3) dimensionless: ``F = sum_a x_a G_a^T`` of every triangle; ``positions`` (M, 3) m, deformed."""
    return np.einsum("tai,taj->tij", positions[material.triangles], material.gradients)


def green_strain(deformation: np.ndarray, material: MaterialTriangles) -> np.ndarray:
    """(T, 3, 3) dimensionless: Green-Lagrange strain ``(F^T F - P) / 2`` in the material tangent planes."""
    return 0.5 * (np.einsum("tki,tkj->tij", deformation, deformation) - material.projectors)


def svk_stress(strain: np.ndarray, material: MaterialTriangles, stiffness: float, poisson: float,
               prestress: np.ndarray | None = None) -> np.ndarray:
    """(T, 3, 3) N/m: St. Venant-Kirchhoff plane-stress resultant ``lam tr(E) P + 2 mu E (+ S0)``.

    Args:
        strain: (T, 3, 3) Green-Lagrange strain from `green_strain`.
        stiffness: E * t, N/m. poisson: nu in [0, 0.5].
        prestress: (T, 3, 3) N/m second Piola-Kirchhoff stress of the material state (in the
            tangent planes), or None.
    """
    lam, mu = lame_constants(stiffness, poisson)
    trace = np.trace(strain, axis1=1, axis2=2)
    stress = lam * trace[:, None, None] * material.projectors + 2.0 * mu * strain
    return stress if prestress is None else stress + prestress


def _scatter(per_corner: np.ndarray, triangles: np.ndarray, n_vertices: int) -> np.ndarray:
    """(M, 3): sum the (T, 3, 3) per-corner vectors [t, a, i] onto the vertices."""
    corners = triangles.ravel()
    values = per_corner.reshape(-1, 3)
    return np.stack([np.bincount(corners, weights=values[:, c], minlength=n_vertices) for c in range(3)], axis=1)


def _assemble_blocks(blocks: np.ndarray, triangles: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """(3M, 3M) CSR from per-triangle vertex-pair blocks (T, 3, 3, 3, 3) [t, a, b, i, j]."""
    element = np.ascontiguousarray(blocks.transpose(0, 1, 3, 2, 4)).reshape(len(triangles), 9, 9)
    return assemble(element, triangles, n_vertices)


def internal_forces(positions: np.ndarray, material: MaterialTriangles, stiffness: float, poisson: float,
                    prestress: np.ndarray | None = None) -> np.ndarray:
    """(M, 3) N: internal (elastic) force of the membrane at every vertex, ``f_a = A0 F S G_a`` summed.

    The force the membrane's stress exerts back on the outside; at equilibrium it equals the
    external load (contact plus air pressure). ``positions`` (M, 3) m, deformed vertices.
    """
    deformation = deformation_gradients(positions, material)
    stress = svk_stress(green_strain(deformation, material), material, stiffness, poisson, prestress)
    per_corner = material.areas[:, None, None] * np.einsum("tij,tjk,tak->tai", deformation, stress,
                                                            material.gradients, optimize=True)
    return _scatter(per_corner, material.triangles, len(positions))


def internal_stiffness(positions: np.ndarray, material: MaterialTriangles, stiffness: float, poisson: float,
                       prestress: np.ndarray | None = None) -> sp.csr_matrix:
    """(3M, 3M) CSR N/m, symmetric: the consistent tangent ``d f_int / d x`` (material + geometric).

    Block (a, b) of a triangle: ``A0 [ (G_a . S G_b) I + lam (F G_a)(F G_b)^T
    + mu ((G_a . G_b) F F^T + (F G_b)(F G_a)^T) ]``.
    """
    return _assemble_blocks(_internal_stiffness_blocks(positions, material, stiffness, poisson, prestress),
                            material.triangles, len(positions))


def _internal_stiffness_blocks(positions: np.ndarray, material: MaterialTriangles, stiffness: float, poisson: float,
                               prestress: np.ndarray | None) -> np.ndarray:
    """(T, 3, 3, 3, 3) N/m [t, a, b, i, j]: `internal_stiffness`'s per-triangle blocks."""
    lam, mu = lame_constants(stiffness, poisson)
    G = material.gradients  # (T, 3, 3) [t, a, k]
    deformation = deformation_gradients(positions, material)
    stress = svk_stress(green_strain(deformation, material), material, stiffness, poisson, prestress)
    pushed = np.einsum("tik,tak->tai", deformation, G)  # (T, 3, 3): F G_a
    metric = np.einsum("tak,tbk->tab", G, G)  # (T, 3, 3): G_a . G_b
    stressed = np.einsum("tak,tkl,tbl->tab", G, stress, G)  # (T, 3, 3): G_a . S G_b
    left_cauchy = np.einsum("tik,tjk->tij", deformation, deformation)  # (T, 3, 3): F F^T
    blocks = (lam * np.einsum("tai,tbj->tabij", pushed, pushed)
              + mu * (metric[:, :, :, None, None] * left_cauchy[:, None, None]
                      + np.einsum("tbi,taj->tabij", pushed, pushed))
              + stressed[:, :, :, None, None] * np.eye(3))
    return material.areas[:, None, None, None, None] * blocks


def area_normals(positions: np.ndarray, triangles: np.ndarray, sign: float) -> np.ndarray:
    """(M, 3) m^2: ``a_i n_i`` on the given vertices, lumped area times outward unit normal.

    The linear model's pressure-load vectors (`fem.geometry.vertex_areas`, `vertex_normals`)
    evaluated on ``positions``; ``sign`` is `fem.geometry.outward_sign` of the reference.
    """
    crosses = geometry.triangle_crosses(positions, triangles)
    n = len(positions)
    areas = geometry.vertex_areas(n, triangles, geometry.triangle_areas(crosses))
    return sign * areas[:, None] * geometry.vertex_normals(n, triangles, crosses)


def _skew(vectors: np.ndarray) -> np.ndarray:
    """(..., 3, 3): the cross-product matrices ``[v]x`` with ``[v]x w = v x w``."""
    matrix = np.zeros(vectors.shape[:-1] + (3, 3))
    matrix[..., 0, 1], matrix[..., 0, 2], matrix[..., 1, 2] = -vectors[..., 2], vectors[..., 1], -vectors[..., 0]
    return matrix - np.swapaxes(matrix, -1, -2)


def area_normal_stiffness(positions: np.ndarray, triangles: np.ndarray, sign: float) -> sp.csr_matrix:
    """(3M, 3M) CSR m: ``d(a_i n_i) / d x_j``, the derivative of `area_normals` (not symmetric).

    With ``c_t`` a triangle's doubled area vector, ``s_i = sum_t c_t`` and
    ``a_i = sum_t |c_t| / 6``: ``d(a n)_i = n_i sum_t (c_t/|c_t|) . dc_t / 6
    + sign a_i (I - n_i n_i^T) sum_t dc_t / |s_i|``, and ``dc_t / dx_b = [x_{b+2} - x_{b+1}]x``.
    """
    return _assemble_blocks(_area_normal_stiffness_blocks(positions, triangles, sign), triangles, len(positions))


def _area_normal_stiffness_blocks(positions: np.ndarray, triangles: np.ndarray, sign: float) -> np.ndarray:
    """(T, 3, 3, 3, 3) m [t, a, b, i, j]: `area_normal_stiffness`'s per-triangle blocks."""
    n = len(positions)
    crosses = geometry.triangle_crosses(positions, triangles)  # (T, 3)
    doubled = np.linalg.norm(crosses, axis=1)  # (T,) 2 A_t
    areas = geometry.vertex_areas(n, triangles, 0.5 * doubled)  # (M,)
    corners = triangles.ravel()
    summed = np.stack([np.bincount(corners, weights=np.repeat(crosses[:, c], 3), minlength=n)
                       for c in range(3)], axis=1)  # (M, 3) s_i
    length = np.linalg.norm(summed, axis=1)
    unit = summed / length[:, None]  # (M, 3) s_i / |s_i|
    normal = sign * unit
    tangent = np.eye(3) - unit[:, :, None] * unit[:, None, :]  # (M, 3, 3)
    i = triangles  # (T, 3) vertex of each corner
    along = np.einsum("tai,tk->taik", normal[i], crosses / doubled[:, None]) / 6.0
    turning = (sign * areas[i] / length[i])[:, :, None, None] * tangent[i]
    response = along + turning  # (T, 3, 3, 3) [t, a, i, k]: d(a n)_i / d c_t
    x = positions[triangles]  # (T, 3, 3)
    d_cross = _skew(np.stack([x[:, (b + 2) % 3] - x[:, (b + 1) % 3] for b in range(3)], axis=1))  # [t, b, k, j]
    return np.einsum("taik,tbkj->tabij", response, d_cross, optimize=True)


def isotropic_prestress(material: MaterialTriangles, tension: float) -> np.ndarray:
    """(T, 3, 3) N/m: a uniform isotropic membrane tension ``tension`` (N/m) in every tangent plane."""
    return tension * np.asarray(material.projectors)


@dataclass(frozen=True, eq=False)
class NonlinearMembrane:
    """A total-Lagrangian membrane about a reference (inflated, no contact) shape.

    The direct estimate of the force on the membrane is the equilibrium residual

        F(U, dp) = [f_int(X + U) - f_int(X)] - [(p0 + dp) (a n)(X + U) - p0 (a n)(X)],

    X the reference vertices, p0 the reference gauge pressure (Pa) and ``f_int`` measured
    from the material state: the stress-free rest shape when it is known (the reference is
    then pre-stressed by the inflation), else the reference itself with an optional
    isotropic pre-tension. Subtracting the reference terms makes ``F(0, 0) = 0`` exactly (the
    reference carries no contact by definition, whatever imbalance the model leaves there).

    Attributes:
        reference: (M, 3) m, reference vertices X.
        material: the material triangles (rest shape, or the reference).
        stiffness: E * t, N/m. poisson: nu.
        prestress: (T, 3, 3) N/m material pre-stress, or None.
        gauge: p0, Pa, reference gauge pressure (0 leaves only the change dp acting).
        sign: +-1, the reference's outward sign (`fem.geometry.outward_sign`).
    """

    reference: np.ndarray
    material: MaterialTriangles
    stiffness: float
    poisson: float
    prestress: np.ndarray | None
    gauge: float
    sign: float
    reference_forces: np.ndarray  # (M, 3) N: f_int(X) - p0 (a n)(X)

    @classmethod
    def build(cls, reference: np.ndarray, triangles: np.ndarray, rim: np.ndarray, stiffness: float,
              poisson: float, rest: np.ndarray | None = None, gauge: float = 0.0,
              tension: float = 0.0) -> "NonlinearMembrane":
        """From a validated reference mesh.

        Args:
            reference: (M, 3) m. triangles: (T, 3) int. rim: (R,) int.
            stiffness: E * t, N/m. poisson: nu.
            rest: (M, 3) m, the stress-free shape the reference was inflated from, or None.
            gauge: Pa, reference gauge pressure p0.
            tension: N/m, isotropic pre-tension of the reference (only without ``rest``).
        """
        if rest is not None and tension != 0.0:
            raise ValueError("tension: a pre-tension is only for a model without a rest shape "
                             "(with rest_vertices the inflation's own stress is the pre-stress)")
        material = MaterialTriangles.from_mesh(reference if rest is None else rest, triangles)
        prestress = isotropic_prestress(material, tension) if tension != 0.0 else None
        sign = geometry.outward_sign(reference, triangles, rim)
        imbalance = (internal_forces(reference, material, stiffness, poisson, prestress)
                     - gauge * area_normals(reference, triangles, sign))
        imbalance.flags.writeable = False
        return cls(reference, material, stiffness, poisson, prestress, gauge, sign, imbalance)

    def residual(self, displacements: np.ndarray, delta_p: float) -> np.ndarray:
        """(M, 3) N: the force on the membrane ``F(U, dp)`` at every vertex (rim: clamp reactions).

        ``displacements`` (M, 3) m from the reference; ``delta_p`` Pa."""
        positions = self.reference + displacements
        load = (self.gauge + delta_p) * area_normals(positions, self.material.triangles, self.sign)
        elastic = internal_forces(positions, self.material, self.stiffness, self.poisson, self.prestress)
        return elastic - load - self.reference_forces

    def tangent(self, displacements: np.ndarray, delta_p: float) -> sp.csr_matrix:
        """(3M, 3M) CSR N/m: ``dF/dU``, internal stiffness minus ``(p0 + dp)`` times the load stiffness."""
        positions = self.reference + displacements
        blocks = _internal_stiffness_blocks(positions, self.material, self.stiffness, self.poisson, self.prestress)
        pressure = self.gauge + delta_p
        if pressure != 0.0:
            blocks -= pressure * _area_normal_stiffness_blocks(positions, self.material.triangles, self.sign)
        return _assemble_blocks(blocks, self.material.triangles, len(positions))


@dataclass(frozen=True)
class EquilibriumResult:
    """A Newton solve of the nonlinear forward problem.

    Attributes:
        displacements: (M, 3) m, from the reference (zero on the fixed vertices).
        iterations: Newton steps taken.
        residual: N, the final norm of the free dofs' out-of-balance force.
        converged: whether ``residual`` fell below the requested tolerance.
    """

    displacements: np.ndarray
    iterations: int
    residual: float
    converged: bool


def _newton_step(tangent: sp.csc_matrix, remainder: np.ndarray) -> np.ndarray:
    """``-tangent^-1 remainder``: first an LU in a symmetric fill-reducing ordering without pivoting
    (`fem.sparse_solver.spd_factor`; a stable inflated membrane's tangent is near-symmetric and
    definite, and this is about twice as fast as partial pivoting), kept if it solves the system;
    else SuperLU with partial pivoting."""
    try:
        step = spd_factor(tangent).solve(-remainder)
        if (np.all(np.isfinite(step))
                and np.linalg.norm(tangent @ step + remainder) <= STEP_RESIDUAL * np.linalg.norm(remainder)):
            return step
    except RuntimeError:  # an exactly zero pivot
        pass
    return spla.spsolve(tangent, -remainder)


def _newton(membrane: NonlinearMembrane, target: np.ndarray, delta_p: float, free_dofs: np.ndarray,
            U: np.ndarray, threshold: float, max_iterations: int) -> tuple[np.ndarray, int, float]:
    """Newton on ``F(U, dp)[free] = target`` from ``U``; returns (U, steps, residual norm N)."""
    def out_of_balance(displacements):
        return membrane.residual(displacements, delta_p).ravel()[free_dofs] - target

    remainder = out_of_balance(U)
    norm = float(np.linalg.norm(remainder))
    iteration = 0
    while norm > threshold and iteration < max_iterations:
        iteration += 1
        tangent = membrane.tangent(U, delta_p)[free_dofs][:, free_dofs].tocsc()
        step = _newton_step(tangent, remainder)
        if not np.all(np.isfinite(step)):
            break
        alpha = 1.0
        while True:
            trial = U.copy()
            trial.reshape(-1)[free_dofs] += alpha * step
            trial_remainder = out_of_balance(trial)
            trial_norm = float(np.linalg.norm(trial_remainder))
            if trial_norm < norm or alpha < 1e-4:
                break
            alpha *= 0.5
        if not trial_norm < norm:
            break
        U, remainder, norm = trial, trial_remainder, trial_norm
    return U, iteration, norm


def solve_equilibrium(membrane: NonlinearMembrane, forces: np.ndarray, delta_p: float, free_dofs: np.ndarray,
                      initial: np.ndarray | None = None, tolerance: float = 1e-10,
                      max_iterations: int = 30, max_halvings: int = 8) -> EquilibriumResult:
    """Displacements under external ``forces`` (M, 3) N and a pressure change ``delta_p`` Pa.

    Solves ``F(U, dp) = forces`` on ``free_dofs`` (the others held at their ``initial`` value,
    zero by default) by Newton's method on the consistent tangent with a backtracking line
    search on the residual norm. Where Newton fails from the start, the load (forces and
    ``delta_p`` together) is applied in increments, halved up to ``max_halvings`` times
    (a load-controlled continuation; it cannot pass a limit point). ``tolerance`` is relative
    to the largest of the load's norm and the pressure times the reference area (N). A flat
    or slack start has no out-of-plane stiffness: give ``initial`` a shape that bulges then.
    """
    U = np.zeros_like(membrane.reference) if initial is None else np.array(initial, dtype=np.float64)
    target = np.asarray(forces, dtype=np.float64).ravel()[free_dofs]
    scale = max(np.linalg.norm(target),
                abs(membrane.gauge + delta_p) * float(membrane.material.areas.sum()), 1e-300)
    threshold = tolerance * scale
    done, increment, steps, halvings = 0.0, 1.0, 0, 0
    while True:
        level = min(1.0, done + increment)
        trial, taken, norm = _newton(membrane, level * target, level * delta_p, free_dofs, U,
                                     threshold, max_iterations)
        steps += taken
        if norm <= threshold:
            U, done = trial, level
            if done >= 1.0:
                return EquilibriumResult(U, steps, norm, True)
            increment *= 2.0
        elif halvings < max_halvings:
            halvings += 1
            increment *= 0.5
        else:
            return EquilibriumResult(trial, steps, norm, False)
