"""`BubbleModel`: the linear membrane FEM of an air-filled bubble, and its force estimates."""

from __future__ import annotations

import warnings
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from fem import assembly, debias as debiasing, geometry, nonlinear, rest_shape, validation
from fem.estimate import Estimate, direct_forces, pressure_load
from fem.sparse_solver import (DEFAULT_TOLERANCE, MAX_SWEEPS, SOLVE_METHODS, GroupSparseSolver,
                               UnconvergedSolveWarning, spd_factor)

DEFAULT_CONTACT_THRESHOLD = 2000.0  # Pa, normal pressure above which a vertex is in contact
MEMBRANES = ("linear", "nonlinear")  # the membrane models `BubbleModel` can estimate with
EXPANSION_POINTS = ("estimate", "observation")  # where the nonlinear sparse estimate takes its forces' rest


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


class BubbleModel:
    """Membrane model of a soft bubble about its reference (inflated, no contact) shape: linear
    (the default) or geometrically nonlinear (``membrane="nonlinear"``, `fem.nonlinear`).

    Args:
        vertices: (M, 3) float64, m, reference shape.
        triangles: (T, 3) int, consistently wound (either way; normals are oriented out of
            the bubble automatically).
        boundary: rim vertex indices held fixed; default, the vertices of the open edges.
        stiffness: E * t, N/m, > 0.
        poisson: Poisson ratio nu in [0, 0.5].
        contact_threshold: Pa, normal pressure above which a vertex counts as in contact.
        membrane: "linear" (``F = K U - dp a n``, the default) or "nonlinear" (the
            total-Lagrangian membrane of `fem.nonlinear`: internal forces from the deformed
            shape, the pressure on the deformed areas and normals; the group-sparse estimate
            on those forces' expansion about the reference, its higher-order part taken at a
            first, linearised estimate).
        rest_vertices: (M, 3) m, nonlinear only: the stress-free shape the reference was
            inflated from (the reference is then pre-stressed by that inflation); None takes
            the reference itself as the material state.
        reference_gauge: Pa, nonlinear only: the gauge pressure p0 of the reference state,
            whose follower load stiffens with the deformed shape.
        pretension: N/m, nonlinear only and without ``rest_vertices``: an isotropic membrane
            tension of the reference.
        rest_height_ratio: nonlinear only, in (0, 1], instead of ``rest_vertices``: the rest
            shape is the reference dome lowered to this share of its height above the rim
            plane (`fem.geometry.lowered_dome`; the inflation's stretch then pre-stresses
            the reference), for a bubble whose stress-free shape is not measured. None or 1:
            the reference is unstressed.
        inflated_rest: nonlinear only, with ``reference_gauge`` > 0 and instead of the two
            above: the rest shape is the one the reference gauge pressure inflates to the
            reference at these E*t and Poisson ratio (`fem.rest_shape`), the physics' own answer
            for a bubble whose stress-free shape is not measured.

    Raises:
        ValueError: naming the argument, on any malformed input (see `fem.validation`).
    """

    def __init__(self, vertices, triangles, boundary=None, stiffness: float = 800.0,
                 poisson: float = 0.5, contact_threshold: float = DEFAULT_CONTACT_THRESHOLD, *,
                 membrane: str = "linear", rest_vertices=None, reference_gauge: float = 0.0,
                 pretension: float = 0.0, rest_height_ratio: float | None = None, inflated_rest: bool = False):
        vertices, triangles, rim = validation.membrane_mesh(vertices, triangles, boundary)
        if membrane not in MEMBRANES:
            raise ValueError(f"membrane: expected one of {MEMBRANES}, got {membrane!r}")
        self.membrane = membrane
        self.reference_gauge = validation.finite_scalar("reference_gauge", reference_gauge, "Pa (gauge)")
        self.pretension = validation.finite_scalar("pretension", pretension, "N/m")
        if rest_height_ratio is not None:
            rest_height_ratio = validation.finite_scalar("rest_height_ratio", rest_height_ratio,
                                                         "(share of the reference's height)", 0.0, 1.0,
                                                         strict_minimum=True)
            if rest_vertices is not None:
                raise ValueError("rest_height_ratio: expected None with rest_vertices (each sets the rest shape), "
                                 f"got {rest_height_ratio}")
        self.rest_height_ratio = rest_height_ratio
        if not isinstance(inflated_rest, (bool, np.bool_)):
            raise ValueError(f"inflated_rest: expected a bool, got {inflated_rest!r}")
        self.inflated_rest = bool(inflated_rest)
        if self.inflated_rest and (membrane != "nonlinear" or rest_vertices is not None or rest_height_ratio is not None
                                   or self.pretension or not self.reference_gauge > 0):
            raise ValueError("inflated_rest: expected the nonlinear membrane with a reference_gauge > 0 Pa and no "
                             f"rest_vertices, rest_height_ratio or pretension; got membrane {membrane!r}, "
                             f"reference_gauge {self.reference_gauge}, rest_height_ratio {rest_height_ratio}, "
                             f"pretension {self.pretension}" + (", rest_vertices" if rest_vertices is not None else ""))
        if rest_vertices is not None:
            rest_vertices = validation.finite_array("rest_vertices", rest_vertices, vertices.shape, "m")
        elif rest_height_ratio is not None and rest_height_ratio < 1.0:
            rest_vertices = geometry.lowered_dome(vertices, rim, rest_height_ratio)
        if rest_vertices is not None:
            rest_vertices.flags.writeable = False
        self.rest_vertices = rest_vertices
        if membrane == "linear" and (rest_vertices is not None or self.reference_gauge or self.pretension
                                     or rest_height_ratio is not None):
            raise ValueError("membrane: rest_vertices, rest_height_ratio, reference_gauge and pretension belong "
                             "to the nonlinear membrane; pass membrane='nonlinear'")
        if rest_vertices is not None and self.pretension:
            raise ValueError("pretension: expected 0 with rest_vertices (the inflation from the rest "
                             f"shape is the pre-stress), got {self.pretension}")
        self.stiffness = validation.finite_scalar("stiffness", stiffness, "N/m (E * thickness)",
                                                  minimum=0.0, strict_minimum=True)
        self.poisson = validation.finite_scalar("poisson", poisson, "(dimensionless)", 0.0, 0.5)
        if self.inflated_rest:
            rest = rest_shape.inflated_rest_shape(vertices, triangles, rim, self.stiffness, self.poisson,
                                                  self.reference_gauge)
            self.rest_vertices = _read_only(rest.vertices)
        self.contact_threshold = validation.finite_scalar("contact_threshold", contact_threshold, "Pa")
        n = len(vertices)
        crosses = geometry.triangle_crosses(vertices, triangles)
        sign = geometry.outward_sign(vertices, triangles, rim)
        self.vertices = _read_only(vertices)
        self.triangles = _read_only(triangles)
        self.rim = _read_only(rim)
        interior = np.ones(n, dtype=bool)
        interior[rim] = False
        self.interior = _read_only(interior)
        self.triangle_areas = _read_only(geometry.triangle_areas(crosses))
        self.vertex_areas = _read_only(geometry.vertex_areas(n, triangles, self.triangle_areas))
        self.vertex_normals = _read_only(sign * geometry.vertex_normals(n, triangles, crosses))
        self.frames = _read_only(geometry.local_frames(vertices, triangles, sign * crosses))
        self.K: sp.csr_matrix = assembly.membrane_stiffness(vertices, triangles, self.stiffness, self.poisson)

    @classmethod
    def from_trimesh(cls, mesh, boundary=None, **parameters) -> "BubbleModel":
        """Build from a ``trimesh.Trimesh`` (vertices in m); keyword parameters as the constructor."""
        return cls(np.asarray(mesh.vertices), np.asarray(mesh.faces), boundary=boundary, **parameters)

    def with_parameters(self, stiffness: float | None = None, poisson: float | None = None,
                        membrane: str | None = None, rest_height_ratio: float | None = None) -> "BubbleModel":
        """A new model on the same mesh with other material parameters (an ``inflated_rest``
        model finds its rest shape again), or another membrane model (``membrane``, one of
        ``MEMBRANES``; a change of model drops the nonlinear model's rest shape, gauge and
        pre-tension: the new one has an unstressed reference), or another ``rest_height_ratio``
        (which replaces the rest shape)."""
        options = self._membrane_options if membrane in (None, self.membrane) else {"membrane": membrane}
        if rest_height_ratio is not None:
            options = {**options, "rest_vertices": None, "rest_height_ratio": rest_height_ratio, "inflated_rest": False}
        return BubbleModel(self.vertices, self.triangles, self.rim,
                           stiffness=self.stiffness if stiffness is None else stiffness,
                           poisson=self.poisson if poisson is None else poisson,
                           contact_threshold=self.contact_threshold, **options)

    @property
    def _membrane_options(self) -> dict:
        if self.inflated_rest:  # found again for the new E*t and Poisson ratio
            shape = {"rest_vertices": None, "inflated_rest": True}
        elif self.rest_height_ratio is not None:
            shape = {"rest_vertices": None, "rest_height_ratio": self.rest_height_ratio}
        else:
            shape = {"rest_vertices": self.rest_vertices}
        return {"membrane": self.membrane, "reference_gauge": self.reference_gauge, "pretension": self.pretension,
                **shape}

    @cached_property
    def nonlinear(self) -> nonlinear.NonlinearMembrane:
        """The total-Lagrangian membrane of this mesh and these parameters (`fem.nonlinear`)."""
        return nonlinear.NonlinearMembrane.build(self.vertices, self.triangles, self.rim, self.stiffness,
                                                 self.poisson, rest=self.rest_vertices,
                                                 gauge=self.reference_gauge, tension=self.pretension)

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    def pressure_load(self, delta_p: float) -> np.ndarray:
        """(M, 3) N: the air-pressure load ``dp a n`` on every vertex for a change ``delta_p``, Pa."""
        return pressure_load(delta_p, self.vertex_areas, self.vertex_normals)

    @cached_property
    def free_dofs(self) -> np.ndarray:
        """(3 * interior count,) int: dof indices of the non-rim vertices."""
        return _read_only((3 * np.flatnonzero(self.interior)[:, None] + np.arange(3)).ravel())

    @cached_property
    def _slope(self) -> sp.csr_matrix:
        """(3M, 3M) CSR N/m: the stiffness the group-sparse estimate works with: K for the linear
        membrane; for the nonlinear one its tangent at the reference (the pre-stress's geometric
        stiffness and the gauge's load stiffness included), symmetrised (the follower load's
        asymmetry is ~1e-4 of it), so one factorisation serves every frame."""
        if self.membrane == "linear":
            return self.K
        tangent = self.nonlinear.tangent(np.zeros_like(self.vertices), 0.0)
        return (0.5 * (tangent + tangent.T)).tocsr()

    @cached_property
    def _stiffness_free(self) -> sp.csr_matrix:
        if len(self.rim) == 0:
            raise ValueError("boundary: the mesh has no fixed (rim) vertex, so the membrane is free "
                             "to move rigidly; give boundary indices or use sparsity=0")
        free = self.free_dofs
        return self._slope[free][:, free].tocsc()

    @cached_property
    def _free_adjacency(self) -> sp.csr_matrix:
        """(free, free) CSR of ones: which non-rim vertices share an edge."""
        edges = self.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        n = self.n_vertices
        graph = sp.csr_matrix((np.ones(2 * len(edges)), (edges.ravel(), edges[:, ::-1].ravel())), shape=(n, n))
        return graph[self.interior][:, self.interior].tocsr()

    @cached_property
    def _forward_lu(self):
        return spd_factor(self._stiffness_free)

    @cached_property
    def _sparse_solver(self) -> GroupSparseSolver:
        return GroupSparseSolver(self._stiffness_free, self._forward_lu)

    def displacements_under(self, forces, delta_p: float = 0.0) -> np.ndarray:
        """(M, 3) m: the forward problem, displacements under given forces with the rim fixed.

        Solves ``K_ff U_f = F_f + dp a_f n_f`` (the inverse of the direct estimate); for the
        nonlinear membrane ``F(U, dp) = forces`` on the free dofs by Newton's method.

        Args:
            forces: (M, 3) N, external forces on the membrane (rim entries are ignored).
            delta_p: Pa, pressure change.
        """
        forces = validation.finite_array("forces", forces, (self.n_vertices, 3), "N")
        delta_p = validation.pressure_change("delta_p", delta_p)
        if self.membrane == "nonlinear":
            self._stiffness_free  # noqa: B018  (raises the same error without a rim)
            solve = nonlinear.solve_equilibrium(self.nonlinear, forces, delta_p, self.free_dofs)
            if not solve.converged:
                raise RuntimeError(f"displacements_under: Newton stopped after {solve.iterations} steps "
                                   f"at an out-of-balance force of {solve.residual:.3g} N")
            return solve.displacements
        rhs = (forces + self.pressure_load(delta_p)).ravel()
        displacements = np.zeros(3 * self.n_vertices)
        displacements[self.free_dofs] = self._forward_lu.solve(rhs[self.free_dofs])
        return displacements.reshape(-1, 3)

    def estimate(self, displacements, delta_p: float, sparsity: float = 0.0,
                 initial: Estimate | None = None, tolerance: float = DEFAULT_TOLERANCE,
                 max_iterations: int = MAX_SWEEPS, method: str = "admm", debias: str | None = None,
                 expand_at: str = "estimate") -> Estimate:
        """Forces on the membrane from observed displacements and the pressure change.

        Args:
            displacements: (M, 3) m, from the reference shape.
            delta_p: Pa, current minus reference air pressure.
            sparsity: lambda >= 0, m^2/N. 0 gives the direct estimate ``F = K U - dp a n``
                (nonlinear membrane: ``F = f_int(X + U) - dp (a n)(X + U)``, see `fem.nonlinear`);
                > 0 the group-sparse estimate (see `fem.sparse_solver`), rim held fixed; for the
                nonlinear membrane two solves: the model linearised about the reference (its
                tangent K0), then ``f(u) = K0 u - dp a n + c(u1)`` with the forces' higher-order
                part c taken at the first solve's displacements u1 (same solver and
                factorisation; each solve warm-started from the same solve of ``initial``).
            initial: a previous estimate of this model to warm-start the sparse solver from.
            tolerance: relative duality gap at which the sparse solver stops.
            max_iterations: the most ADMM sweeps one sparse solve may take (the bound on its work);
                a solve that stops there is returned with ``converged`` False.
            method: how the sparse estimate is solved, one of ``fem.sparse_solver.SOLVE_METHODS``:
                "admm" (default), "auto" (the small-sparsity limit first, certified in a few
                products with K where lambda is small against the forces, else ADMM) or
                "active-set" (also active-set Newton for small contacts); every method stops at
                the same certified duality gap. ``estimate.solve.method`` says which one did.
            debias: with sparsity > 0, remove the sparse estimate's shrinkage by a low-rank refit
                of `fem.debias`, one of ``fem.debias.REFITS``: "support" (its size and uniform
                tractions over its support refitted to the displacements) or "support+ring" (and
                over the ring of vertices around it); None (default) keeps the sparse forces.
                ``displacements`` and ``forces`` are then the refit's, the warm-start state stays
                the sparse solve's.
            expand_at: nonlinear membrane, sparsity > 0: where the forces' higher-order part is
                taken: "estimate" (default; at a first, linearised group-sparse estimate, two
                solves) or "observation" (``f(u) = F(U) + K0 (u - U)``, one solve: best on
                exact displacements, but it turns measurement noise into forces).

        Raises:
            ValueError: naming the argument; ``delta_p`` beyond +-20 kPa (an absolute pressure
                where its change is wanted) included.
        """
        displacements = validation.finite_array("displacements", displacements, (self.n_vertices, 3), "m")
        delta_p = validation.pressure_change("delta_p", delta_p)
        sparsity = validation.finite_scalar("sparsity", sparsity, "m^2/N", minimum=0.0)
        if initial is not None and (not isinstance(initial, Estimate) or initial.model is not self):
            raise ValueError("initial: expected an Estimate produced by this same model")
        if debias is not None and debias not in debiasing.REFITS:
            raise ValueError(f"debias: expected None or one of {debiasing.REFITS}, got {debias!r}")
        load = self.pressure_load(delta_p)
        if sparsity == 0.0:
            if self.membrane == "nonlinear":
                return Estimate(self, self.nonlinear.residual(displacements, delta_p), displacements, delta_p)
            return Estimate(self, direct_forces(self.K, displacements, load), displacements, delta_p)
        tolerance = validation.finite_scalar("tolerance", tolerance, "(relative)", 0.0, strict_minimum=True)
        if isinstance(max_iterations, bool) or not isinstance(max_iterations, (int, np.integer)) or max_iterations < 1:
            raise ValueError(f"max_iterations: expected a positive integer, got {max_iterations!r}")
        if method not in SOLVE_METHODS:
            raise ValueError(f"method: expected one of {SOLVE_METHODS}, got {method!r}")
        if expand_at not in EXPANSION_POINTS:
            raise ValueError(f"expand_at: expected one of {EXPANSION_POINTS}, got {expand_at!r}")
        solver = self._sparse_solver
        free = self.free_dofs
        state = initial.solve.state if initial is not None and initial.solve is not None else None
        two_solves = self.membrane == "nonlinear" and expand_at == "estimate"
        first_state = state
        if two_solves and initial is not None and initial.linearised is not None:
            # Each of the two solves warm-starts from the same solve of the previous frame: one
            # problem's state is a poor start for the other (their loads differ by c). On the
            # real punyo-press stream: 11 + 24 sweeps a frame, against 29 + 49 when the first
            # started from the previous second and the second from this frame's first.
            first_state = initial.linearised.state
        observed = displacements.ravel()[free]
        if self.membrane == "nonlinear" and expand_at == "observation":
            # f(u) = F(U) + K0 (u - U): exact at u = U, one solve.
            load = (self._slope @ displacements.ravel()).reshape(-1, 3) - self.nonlinear.residual(displacements,
                                                                                                  delta_p)
        result = solver.solve(observed, load.ravel()[free], sparsity, first_state, tolerance, int(max_iterations),
                              method)
        solved = np.zeros(3 * self.n_vertices)
        solved[free] = result.u
        linearised = None
        if two_solves:
            # The forces split as f(u) = K0 u - dp a n + c(u), K0 the reference tangent (`_slope`)
            # and c the higher-order rest. c is taken at the first solve's displacements u1 (the
            # group-sparse estimate of the model linearised about the reference) and the problem
            # solved again with f(u) = K0 u - (dp a n - c(u1)). c at the observation itself
            # would be exact for exact data but turns the noise's squared gradients into
            # unpenalised spurious forces: through the RGB-D front end on the simulated held-out
            # presses (0.2 mm RMS displacement error) that read 16-44% of the peak normal force
            # in scratch runs, against 6% here (bench/bubble_nonlinear_camera.py).
            smooth = solved.reshape(-1, 3)
            rest = self.nonlinear.residual(smooth, delta_p) - (self._slope @ solved).reshape(-1, 3) + load
            load = load - rest
            linearised = result
            second_state = state if state is not None else result.state
            result = solver.solve(observed, load.ravel()[free], sparsity, second_state, tolerance,
                                  int(max_iterations), method)
            solved = np.zeros(3 * self.n_vertices)
            solved[free] = result.u
        if debias is not None:
            load_free = load.ravel()[free]
            forces_free = self._stiffness_free @ result.u - load_free
            data_force = np.abs(self._stiffness_free @ observed - load_free).max(initial=0.0)
            solved[free], _ = debiasing.debiased_forces(self._forward_lu, observed, result.u, load_free,
                                                        forces_free, self.vertex_areas[self.interior],
                                                        self._free_adjacency, floor=1e-9 * data_force,
                                                        refit=debias)
        solved = solved.reshape(-1, 3)
        if not result.converged or (linearised is not None and not linearised.converged):
            # One text for every frame: Python shows it once per process, callers count the frames.
            warnings.warn("group-sparse solve stopped at its iteration bound (max_iterations) before "
                          "certifying its duality gap: Estimate.converged is False and the forces are "
                          "its best point, not the optimum (stiffness or sparsity far from the data's?)",
                          UnconvergedSolveWarning, stacklevel=2)
        return Estimate(self, direct_forces(self._slope, solved, load), solved, delta_p, sparsity, result, linearised)

    def pressure_at(self, triangle_ids, barycentric, pressure) -> np.ndarray:
        """Continuous field by barycentric interpolation of a per-vertex field.

        Args:
            triangle_ids: (P,) int, triangles containing the query points.
            barycentric: (P, 3) float, barycentric coordinates in those triangles (rows sum to 1).
            pressure: (M,) or (M, 3) Pa, per-vertex field, e.g. ``estimate.normal_pressure``.
        Returns:
            (P,) or (P, 3) Pa.
        """
        ids = np.asarray(triangle_ids)
        if ids.ndim != 1 or ids.dtype.kind not in "iu" or (ids.size and (ids.min() < 0 or ids.max() >= len(self.triangles))):
            raise ValueError(f"triangle_ids: expected (P,) integers in [0, {len(self.triangles)})")
        weights = validation.finite_array("barycentric", barycentric, (len(ids), 3), "(dimensionless)")
        if not np.allclose(weights.sum(axis=1), 1.0, atol=1e-9):
            raise ValueError("barycentric: rows must sum to 1")
        field = np.asarray(pressure, dtype=np.float64)
        if field.shape[0] != self.n_vertices or field.ndim not in (1, 2):
            raise ValueError(f"pressure: expected ({self.n_vertices},) or ({self.n_vertices}, 3) Pa, got {field.shape}")
        corners = field[self.triangles[ids]]  # (P, 3) or (P, 3, 3)
        return np.einsum("pk,pk...->p...", weights, corners)
