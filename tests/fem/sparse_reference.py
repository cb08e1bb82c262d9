"""An independent solve of the group-sparse estimate (cvxpy + Clarabel, an interior-point
method) and the estimate's objective, shared by the sparse-solver tests."""

import numpy as np


def clarabel_solution(model, observed, delta_p, sparsity):
    """The optimum of the same problem by cvxpy/Clarabel: (objective m^2, rim terms included;
    forces (M, 3) N of its displacements)."""
    import cvxpy as cp

    free = model.free_dofs
    K = model.K[free][:, free]
    load = model.pressure_load(delta_p).ravel()[free]
    u = cp.Variable(len(free))
    forces = cp.reshape(K @ u - load, (len(free) // 3, 3), order="C")
    objective = 0.5 * cp.sum_squares(u - observed.ravel()[free]) + sparsity * cp.sum(cp.norm(forces, 2, axis=1))
    problem = cp.Problem(cp.Minimize(objective))
    problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-14, tol_gap_rel=1e-11, tol_feas=1e-11)
    full = np.zeros(3 * model.n_vertices)
    full[free] = u.value
    constant = 0.5 * np.sum(observed[model.rim] ** 2)
    return problem.value + constant, model.estimate(full.reshape(-1, 3), delta_p).forces


def estimate_objective(model, estimate, observed):
    """``1/2 |u - U|^2 + lambda sum |f_i|`` over the interior, m^2, of a sparse estimate."""
    forces = np.linalg.norm(estimate.forces[model.interior], axis=1).sum()
    return 0.5 * np.sum((estimate.displacements - observed) ** 2) + estimate.sparsity * forces
