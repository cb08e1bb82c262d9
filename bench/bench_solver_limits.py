"""What bounds the group-sparse solver's speed at small sparsity weights (issue #15's measurements).

Run: ``.venv/bin/python bench/bench_solver_limits.py`` (``--quick``: the growing press only).
Elliptic domes at E*t 800 N/m, 30 um noise, one core (BLAS limited to one thread). Three parts:

1. Linear-algebra costs, 400 and 2,500 vertices: the complex solve of one ADMM sweep, one solve
   with K, and one sparse factorisation of a per-vertex weighted u-step matrix ``I + K R K`` (R
   block diagonal, N^-2 m^2), which every step of a Newton method (a semismooth Newton
   augmented Lagrangian, a Newton polish of ADMM's support), of an interior-point method or of
   ADMM with per-vertex penalties needs anew, since R follows the frame's forces; beside them
   the median of cvxpy + Clarabel on one frame, so "20x Clarabel" reads as a number of solves.
   Also the same matrix refactorised by QDLDL (an LDL^T, installed with cvxpy's OSQP) reusing
   its symbolic analysis, as a per-frame refactorisation would: the sparse-Cholesky route; and
   by CHOLMOD's supernodal Cholesky when scikit-sparse is installed (not a project dependency:
   it builds from source against SuiteSparse, e.g. ``scikit-sparse==0.4.16`` on Debian 12's
   ``libsuitesparse-dev``, and its speed follows the BLAS CHOLMOD links, e.g. OpenBLAS).
   ``--costs`` runs this part alone.
2. The ADMM floor, 400 vertices: for each class and sparsity weight the cold sweeps at every
   fixed penalty level of the ladder on four frames, the best level's median, and warm starts
   held at that level over the 16 frames (method "admm", in-solve balancing off): the warm
   start's iterates carry the previous frame's noise, so they save nothing at small weights.
3. Per-vertex penalties, 400 vertices: ADMM whose penalty at vertex i is
   ``2**level sqrt(D_i / median D)``, ``D_i = lam / |f_i|`` (capped at 100x the median), with f
   the frame's own optimum ("oracle") or the previous frame's, best level of a scan, sweeps
   per frame (``weighted_admm``).
"""

import argparse
import time

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np
import qdldl
import scipy.sparse as sp

from fem import BubbleModel, elliptic_dome
from fem.sparse_solver import AndersonAcceleration, DualBound, SolverState, feasible_multiplier, spd_factor
from fem.synthetic import press_sequence

STIFFNESS = 800.0  # N/m, E * t
NOISE = 30e-6  # m
FRAMES = 16
SPARSITIES = (1e-7, 1e-6, 1e-5, 1e-4)  # m^2/N
LEVEL_CAP = 250  # sweeps a fixed-level scan runs before it counts a level as too slow
D_CAP = 100.0  # largest D_i / median D a per-vertex penalty takes (zero-force vertices have D = inf)


def frame_data(model, frame):
    """(observed (n,) m, load (n,) N) of one synthetic frame on the free dofs."""
    free = model.free_dofs
    return frame.observed.ravel()[free], model.pressure_load(frame.delta_p).ravel()[free]


def milliseconds(function, repeats):
    """Median wall ms of ``function()`` over ``repeats`` calls, after one warm-up call."""
    return 1e3 * common.median_seconds(function, repeats)


def clarabel_ms(model, observed, load, sparsity):
    """Median wall ms of cvxpy + Clarabel on one problem (built once, solved three times)."""
    import cvxpy as cp

    free = model.free_dofs
    K = model.K[free][:, free]
    u = cp.Variable(len(free))
    forces = cp.reshape(K @ u - load, (len(free) // 3, 3), order="C")
    problem = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(u - observed)
                                     + sparsity * cp.sum(cp.norm(forces, 2, axis=1))))
    return milliseconds(lambda: problem.solve(solver="CLARABEL"), 3)


def costs(n_vertices, rng):
    """Part 1 for one mesh."""
    vertices, triangles, rim = elliptic_dome(n_vertices)
    model = BubbleModel(vertices, triangles, rim, stiffness=STIFFNESS)
    solver = model._sparse_solver
    K = solver.K
    observed, load = frame_data(model, press_sequence(model, "growing", 3, NOISE, rng)[1])
    complex_lu = solver._factor(solver.cold_level)
    rhs = observed + 1j * observed
    sweep = milliseconds(lambda: complex_lu.solve(rhs), 51)
    forward = milliseconds(lambda: model._forward_lu.solve(observed), 51)
    weights = sp.diags(np.repeat(2.0 ** rng.uniform(-16, -8, K.shape[0] // 3), 3))
    weighted = (sp.identity(K.shape[0]) + K @ weights @ K).tocsc()
    factor = milliseconds(lambda: spd_factor(weighted), 3)
    ldl = qdldl.Solver(sp.triu(weighted, format="csc"))
    reweighted = (sp.identity(K.shape[0]) + K @ sp.diags(np.repeat(2.0 ** rng.uniform(-16, -8, K.shape[0] // 3), 3))
                  @ K).tocsc()
    upper = sp.triu(reweighted, format="csc")
    refactor = milliseconds(lambda: ldl.update(upper), 5)
    cholmod = cholmod_refactor_ms(weighted, reweighted)
    clarabel = clarabel_ms(model, observed, load, 1e-6)
    print(f"{model.n_vertices:5d} vertices ({K.shape[0]} dofs): ADMM sweep's complex solve {sweep:6.2f} ms, "
          f"solve with K {forward:6.2f} ms, factorisation of I + K R K {factor:7.1f} ms "
          f"(= {factor / sweep:4.0f} sweeps' solves), QDLDL refactorisation {refactor:7.1f} ms "
          f"(= {refactor / sweep:4.0f}), CHOLMOD refactorisation "
          f"{'(scikit-sparse not installed)' if cholmod is None else f'{cholmod:7.1f} ms (= {cholmod / sweep:4.0f})'}, "
          f"cvxpy + Clarabel {clarabel:7.1f} ms "
          f"(= {clarabel / sweep:5.0f} sweeps' solves; 1/20 of it: {clarabel / 20:5.1f} ms)", flush=True)


def cholmod_refactor_ms(weighted, reweighted):
    """Median wall ms of CHOLMOD's supernodal numeric refactorisation of ``reweighted`` reusing
    the symbolic analysis of ``weighted`` (same pattern), or None without scikit-sparse."""
    try:
        from sksparse.cholmod import analyze
    except ImportError:
        return None
    symbolic = analyze(weighted)
    return milliseconds(lambda: symbolic.cholesky(reweighted), 11)


def fixed_level_sweeps(solver, data, sparsity, level, warm):
    """ADMM sweeps per frame at a penalty level held fixed (cold or warm-started frames)."""
    held = SolverState.next_level
    SolverState.next_level = lambda self, clamp: level
    cold_level, solver.cold_level = solver.cold_level, level
    try:
        state, sweeps = None, []
        for observed, load in data:
            result = solver.solve(observed, load, sparsity, state if warm else None, max_iterations=LEVEL_CAP)
            sweeps.append(result.iterations)
            state = result.state
        return sweeps
    finally:
        SolverState.next_level = held
        solver.cold_level = cold_level


def weighted_admm(solver, observed, load, sparsity, penalties, max_sweeps=LEVEL_CAP):
    """Sweeps ADMM with a per-vertex penalty ``penalties`` (M,) N^-2 m^2 takes, cold, to the
    relative duality gap 1e-4 (the certificate of `fem.sparse_solver`; over-relaxation 1.8 and
    Anderson acceleration as there); ``max_sweeps`` if it does not get there."""
    K, n = solver.K, len(observed)
    rho = np.repeat(penalties, 3)
    lu = spd_factor(sp.identity(n) + K @ sp.diags(rho) @ K)
    dual = DualBound(K, K @ observed - load)
    point, acceleration, best = np.zeros(2 * n), AndersonAcceleration(5), np.inf
    threshold = sparsity / penalties
    for sweep in range(1, max_sweeps + 1):
        z, w = point[:n], point[n:]
        u = lu.solve(observed + K @ (rho * (z - w + load)))
        mixed = 1.8 * (K @ u - load) - 0.8 * z
        groups = (mixed + w).reshape(-1, 3)
        sizes = np.maximum(np.linalg.norm(groups, axis=1), 1e-300)
        z_next = (groups * np.maximum(0.0, 1.0 - threshold / sizes)[:, None]).ravel()
        w_next = w + mixed - z_next
        support = np.any(z_next.reshape(-1, 3) != 0.0, axis=1)
        bound = dual.offer(feasible_multiplier(rho * w_next, sparsity, support))
        if bound > 0.0 and (sweep % 4 == 0 or best == np.inf):
            primal_u = solver._forward.solve(z_next + load)
            best = min(best, solver.objective(primal_u, observed, load, sparsity))
        if best < np.inf and best - bound <= 1e-4 * best:
            return sweep
        point = acceleration.extrapolate(point, np.concatenate([z_next, w_next]))
    return max_sweeps


def vertex_penalties(forces, sparsity, level):
    """(M,) N^-2 m^2: ``2**level sqrt(D_i / median D)`` with ``D_i = lam / |f_i|`` of the forces (M, 3) N
    (the median over their support: magnitudes above 1e-9 of the largest, the rest round-off)."""
    magnitudes = np.linalg.norm(forces.reshape(-1, 3), axis=1)
    curvature = sparsity / np.maximum(magnitudes, 1e-300)
    median = np.median(curvature[magnitudes > 1e-9 * magnitudes.max()])
    return 2.0**level * np.sqrt(np.minimum(curvature, D_CAP * median) / median)


def floors(model, kinds, rng):
    """Parts 2 and 3 on one mesh."""
    solver = model._sparse_solver
    low, high = solver.level_range
    print("class    lambda  | fixed level, cold on frames 3/6/9/12: best level and sweeps | warm at that "
          "level (16 frames): median / max | 'auto' warm median | per-vertex penalty (frames 1-4), "
          "best level: oracle / previous frame's optimum")
    for kind in kinds:
        frames = press_sequence(model, kind, FRAMES, NOISE, rng)
        data = [frame_data(model, frame) for frame in frames]
        for sparsity in SPARSITIES:
            scan = {level: fixed_level_sweeps(solver, data[3::3][:4], sparsity, level, warm=False)
                    for level in range(max(low, -17), min(high, -3) + 1)}
            best = min(scan, key=lambda level: np.median(scan[level]))
            warm = fixed_level_sweeps(solver, data, sparsity, best, warm=True)[1:]
            state, auto = None, []
            for observed, load in data:
                result = solver.solve(observed, load, sparsity, state, method="auto")
                auto.append(result.iterations)
                state = result.state
            line = (f"{kind:8s} {sparsity:7.0e} | L{best:3d} {np.median(scan[best]):4.0f} | "
                    f"{np.median(warm):4.0f} / {max(warm):4d} | {np.median(auto[1:]):4.0f} |")
            if sparsity < 1e-4:
                optima = [solver.solve(observed, load, sparsity, tolerance=1e-8, max_iterations=20000, method="auto")
                          for observed, load in data[:5]]
                forces = [solver.K @ result.u - load for result, (_, load) in zip(optima, data[:5])]
                for label, source in (("oracle", 0), ("previous", -1)):
                    per_level = {level: [weighted_admm(solver, *data[k], sparsity,
                                                       vertex_penalties(forces[k + source], sparsity, level))
                                         for k in range(1, 5)]
                                 for level in range(-16, -1, 2)}
                    chosen = min(per_level, key=lambda level: np.median(per_level[level]))
                    line += f" {label} L{chosen} {per_level[chosen]}"
            print(line, flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the growing press only")
    parser.add_argument("--costs", action="store_true", help="part 1 only (the linear-algebra costs)")
    args = parser.parse_args()
    print(common.machine_line())
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for n_vertices in (400, 2500):
        costs(n_vertices, rng)
    if args.costs:
        return
    vertices, triangles, rim = elliptic_dome(400)
    model = BubbleModel(vertices, triangles, rim, stiffness=STIFFNESS)
    floors(model, ("growing",) if args.quick else ("growing", "jumping", "two"), rng)
    print(f"({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
