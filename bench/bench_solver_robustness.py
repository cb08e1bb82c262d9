"""Robustness of the group-sparse solver: sequences a user's recordings would give, not only the benchmark press.

Run: ``.venv/bin/python bench/bench_solver_robustness.py`` (``--quick`` for a short version;
``--vertices 2500`` for one mesh, method "auto" and Clarabel only).
Classes of 16-frame sequences on elliptic domes (E*t 800 N/m): a growing, sliding press; a
contact that jumps to a new place each frame; two contacts at once; across sparsity weights,
noise levels and meshes. For each: the warm-started and cold medians (ms per frame, wall
clock and process CPU time), the worst warm frame, the largest certified relative duality
gap, the methods that solved the frames (`fem.sparse_solver.METHODS`: d direct-limit,
n active-set Newton, a ADMM), unconverged solves, and cvxpy + Clarabel on the same frames
in the same run with the ratio of its median to the warm median; then the warm and cold
medians of the methods "admm" and "active-set" on the same frames. One core (BLAS limited
to one thread).
"""

import argparse
import time

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

from fem import BubbleModel, elliptic_dome
from fem.synthetic import press_sequence

FRAMES = 16
STIFFNESS = 800.0  # N/m, E * t
CODES = {"none": "0", "direct-limit": "d", "active-set": "n", "admm": "a"}


def timed_run(model, frames, sparsity, warm, method):
    """Solve the frames in order (warm: each from the previous); returns (wall s, cpu s, results)."""
    solver, free = model._sparse_solver, model.free_dofs
    walls, cpus, results, state = [], [], [], None
    for frame in frames:
        observed = frame.observed.ravel()[free]
        load = model.pressure_load(frame.delta_p).ravel()[free]
        wall, cpu = time.perf_counter(), time.process_time()
        result = solver.solve(observed, load, sparsity, state if warm else None, method=method)
        walls.append(time.perf_counter() - wall)
        cpus.append(time.process_time() - cpu)
        results.append(result)
        state = result.state
    return np.array(walls), np.array(cpus), results


def clarabel_seconds(model, frames, sparsity):
    """Median wall time of cvxpy + Clarabel on every 5th frame, the problem built once."""
    import cvxpy as cp

    free = model.free_dofs
    K = model.K[free][:, free]
    u, observed, load = cp.Variable(len(free)), cp.Parameter(len(free)), cp.Parameter(len(free))
    forces = cp.reshape(K @ u - load, (len(free) // 3, 3), order="C")
    problem = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(u - observed) + sparsity * cp.sum(cp.norm(forces, 2, axis=1))))
    times = []
    for frame in frames[2::5]:
        observed.value = frame.observed.ravel()[free]
        load.value = model.pressure_load(frame.delta_p).ravel()[free]
        start = time.perf_counter()
        problem.solve(solver="CLARABEL")
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def report(model, kind, noise, sparsity, rng, others=True):
    """One line: method "auto" warm and cold, Clarabel, and (``others``) "admm" and "active-set"."""
    frames = press_sequence(model, kind, FRAMES, noise, rng)
    for method in ("auto", "active-set") if others else ("auto",):
        timed_run(model, frames, sparsity, True, method)  # factorisations and cached columns, once
    wall, cpu, results = timed_run(model, frames, sparsity, True, "auto")
    cold_wall, cold_cpu, _ = timed_run(model, frames, sparsity, False, "auto")
    clarabel = clarabel_seconds(model, frames, sparsity)
    gap = max(r.gap / r.objective for r in results if r.objective > 0)
    unconverged = sum(not r.converged for r in results)
    methods = "".join(CODES[r.method] for r in results)
    warm_median = float(np.median(wall[1:]))
    line = (f"{model.n_vertices:5d} {kind:8s} {sparsity:7.0e} {noise * 1e6:4.0f}  "
            f"{warm_median * 1e3:7.2f} {np.median(cpu[1:]) * 1e3:7.2f}  {np.median(cold_wall) * 1e3:7.2f} "
            f"{np.median(cold_cpu) * 1e3:7.2f}  {wall[1:].max() * 1e3:7.2f}  {gap:7.1e} {unconverged:3d}  "
            f"{clarabel * 1e3:8.1f} {clarabel / warm_median:6.0f}x  {methods}")
    for method in ("admm", "active-set") if others else ():
        warm, _, solved = timed_run(model, frames, sparsity, True, method)
        cold, _, _ = timed_run(model, frames, sparsity, False, method)
        line += (f"  {np.median(warm[1:]) * 1e3:6.2f} {np.median(cold) * 1e3:6.2f} "
                 f"{''.join(CODES[r.method] for r in solved)}")
    print(line, flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer sparsity weights, noise levels and meshes")
    parser.add_argument("--vertices", type=int, default=None,
                        help="only this mesh: the three classes at 30 um and the --quick sparsity weights, "
                             "method 'auto' and Clarabel (no 'admm' / 'active-set' columns, no extremes)")
    args = parser.parse_args()
    print(common.machine_line())
    print(f"E*t {STIFFNESS:g} N/m, {FRAMES} frames a sequence, tolerance 1e-4; times in ms per frame "
          "(wall and process CPU), ratio = Clarabel median / warm wall median")
    print("method 'auto' (the first columns): the small-sparsity limit, else ADMM with its penalty balanced "
          "within the solve; then warm and cold wall medians and methods of 'admm' (the default) and of "
          "'active-set'")
    print("    n class    lambda   um  warm:wall     cpu  cold:wall    cpu    worst      gap unc  clarabel  "
          "ratio  methods           admm:warm  cold            active-set:warm cold")
    rng = np.random.default_rng(0)
    if args.vertices is not None:
        vertices, triangles, rim = elliptic_dome(args.vertices)
        model = BubbleModel(vertices, triangles, rim, stiffness=STIFFNESS)
        for kind in ("growing", "jumping", "two"):
            for sparsity in (1e-7, 1e-6, 1e-5, 1e-4):
                report(model, kind, 30e-6, sparsity, rng, others=False)
        return
    sparsities = (1e-7, 1e-6, 1e-5, 1e-4) if args.quick else (1e-7, 3e-7, 1e-6, 3e-6, 1e-5, 3e-5, 1e-4)
    meshes = (400,) if args.quick else (400, 2500)
    for n_vertices in meshes:
        vertices, triangles, rim = elliptic_dome(n_vertices)
        model = BubbleModel(vertices, triangles, rim, stiffness=STIFFNESS)
        for kind in ("growing", "jumping", "two"):
            for sparsity in sparsities:
                report(model, kind, 30e-6, sparsity, rng)
    extremes = [(400, "growing", noise, sparsity) for noise in (5e-6, 100e-6) for sparsity in (1e-7, 1e-5)]
    extremes += [(400, "growing", 20e-6, sparsity) for sparsity in (2e-8, 1e-12)]
    if not args.quick:
        extremes += [(n, kind, 30e-6, 1e-5) for n in (100, 5000) for kind in ("growing", "jumping")]
    for n_vertices, kind, noise, sparsity in extremes:
        vertices, triangles, rim = elliptic_dome(n_vertices)
        model = BubbleModel(vertices, triangles, rim, stiffness=STIFFNESS)
        report(model, kind, noise, sparsity, rng)


if __name__ == "__main__":
    main()
