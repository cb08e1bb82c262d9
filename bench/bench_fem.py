"""Speed of the membrane FEM: assembly, direct estimate, group-sparse estimate, versus cvxpy.

Run: ``.venv/bin/python bench/bench_fem.py`` (add ``--quick`` for fewer repeats).
Prints medians on one core (BLAS limited to one thread), and the optimality of the sparse
solves: their certified duality gap and, on three frames, the excess over a tight solve.
"""

import argparse

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

from fem import BubbleModel, elliptic_dome, icosphere
from fem.assembly import membrane_stiffness
from fem.synthetic import moving_press

SPARSITY = 3e-5  # m^2/N, lambda of the benchmark presses
NOISE = 1e-4  # m, displacement noise (about a depth camera's at 5-10 cm)
FRAMES = 30


def bench_assembly(repeats):
    for n in (390, 10_000):
        vertices, triangles, _ = elliptic_dome(n)
        t = common.median_seconds(lambda: membrane_stiffness(vertices, triangles, 800.0, 0.5), repeats)
        print(f"assemble K, {n:>6} vertices: {t * 1e3:8.2f} ms")


def check_laplace():
    """Mean normal pressure of a shrunk 2,562-vertex sphere against Laplace's law."""
    radius, shrink, stiffness, poisson = 0.05, 1e-4, 800.0, 0.3
    vertices, triangles, _ = icosphere(radius, 4)
    model = BubbleModel(vertices, triangles, stiffness=stiffness, poisson=poisson)
    mean = model.estimate(-shrink * vertices / radius, 0.0).normal_pressure.mean()
    exact = 2.0 * stiffness * shrink / ((1.0 - poisson) * radius**2)
    print(f"Laplace's law, 2562-vertex sphere: mean normal pressure {mean:.2f} Pa vs {exact:.2f} Pa "
          f"({100 * (mean / exact - 1):+.3f}%)")


def bench_direct(repeats):
    vertices, triangles, rim = elliptic_dome(2500)
    model = BubbleModel(vertices, triangles, rim)
    frame = moving_press(model, 3, NOISE, np.random.default_rng(0))[1]
    t = common.median_seconds(lambda: model.estimate(frame.observed, frame.delta_p), 20 * repeats)
    print(f"direct estimate, 2500 vertices: {t * 1e3:8.3f} ms")


def bench_sparse_sequence(n_vertices, rng, passes):
    """Warm-started 30-frame press, run ``passes`` times from a cold first frame; returns
    (median s per warm frame over all passes, model, frames).

    Optimality: every solve stops at a duality gap <= 1e-4 of its objective, which bounds its
    excess over the optimum; three frames are also checked against a solve to gap 1e-8.
    """
    vertices, triangles, rim = elliptic_dome(n_vertices)
    model = BubbleModel(vertices, triangles, rim)
    frames = moving_press(model, FRAMES, NOISE, rng)
    model.estimate(frames[0].observed, frames[0].delta_p, sparsity=SPARSITY)  # factorise once
    times, certified, iterations, pass_medians = [], [], [], []
    for _ in range(passes):
        previous, estimates, pass_times = None, [], []
        for frame in frames:
            start = common.time.perf_counter()
            estimate = model.estimate(frame.observed, frame.delta_p, sparsity=SPARSITY, initial=previous)
            elapsed = common.time.perf_counter() - start
            if previous is not None:  # the first frame of a pass is a cold start
                pass_times.append(elapsed)
                iterations.append(estimate.solve.iterations)
            certified.append(estimate.solve.gap / estimate.solve.objective)
            estimates.append(estimate)
            previous = estimate
        times += pass_times
        pass_medians.append(np.median(pass_times))
    checked = []
    for k in (0, FRAMES // 2, FRAMES - 1):
        best = model.estimate(frames[k].observed, frames[k].delta_p, sparsity=SPARSITY, tolerance=1e-8,
                              initial=estimates[k]).solve.objective
        checked.append(estimates[k].solve.objective / best - 1.0)
    per_sweep = np.median(np.array(times) / np.array(iterations))
    print(f"sparse estimate, {n_vertices:>5} vertices, {FRAMES} warm-started frames x {passes} passes: "
          f"{np.median(times) * 1e3:7.2f} ms/frame median (pass medians {min(pass_medians) * 1e3:.1f}-"
          f"{max(pass_medians) * 1e3:.1f}), {np.median(iterations):.0f} iterations median "
          f"({per_sweep * 1e3:.2f} ms each); relative duality gap max {max(certified):.1e}, "
          f"excess over a 1e-8 solve on 3 frames max {max(checked):.1e}")
    return float(np.median(times)), model, frames


def bench_cold(model, frames, repeats):
    frame = frames[FRAMES // 2]
    fresh = BubbleModel(model.vertices, model.triangles, model.rim)
    start = common.time.perf_counter()
    fresh.estimate(frame.observed, frame.delta_p, sparsity=SPARSITY)
    first = common.time.perf_counter() - start
    t = common.median_seconds(lambda: model.estimate(frame.observed, frame.delta_p, sparsity=SPARSITY), repeats)
    print(f"sparse estimate, {model.n_vertices} vertices, cold start: {t * 1e3:.2f} ms "
          f"(first call on a new model, factorisation included: {first * 1e3:.2f} ms)")
    return t


def bench_cvxpy(model, frames, our_time):
    import cvxpy as cp

    free = model.free_dofs
    K = model.K[free][:, free]
    u = cp.Variable(len(free))
    observed = cp.Parameter(len(free))
    load = cp.Parameter(len(free))
    forces = cp.reshape(K @ u - load, (len(free) // 3, 3), order="C")
    problem = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(u - observed)
                                     + SPARSITY * cp.sum(cp.norm(forces, 2, axis=1))))
    for solver in ("CLARABEL", "SCS"):
        times = []
        for frame in frames[5:25:5]:
            observed.value = frame.observed.ravel()[free]
            load.value = (frame.delta_p * model.vertex_areas[:, None] * model.vertex_normals).ravel()[free]
            start = common.time.perf_counter()
            problem.solve(solver=solver)
            times.append(common.time.perf_counter() - start)
        t = float(np.median(times))
        print(f"cvxpy + {solver:8s}, {model.n_vertices} vertices: {t * 1e3:8.1f} ms/frame "
              f"-> ours is {t / our_time:6.0f}x faster")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    args = parser.parse_args()
    repeats = 5 if args.quick else 21
    print(common.machine_line())
    print(f"sparse problems: dome press, noise {NOISE * 1e3:.2f} mm, lambda {SPARSITY:g} m^2/N, tolerance 1e-4")
    check_laplace()
    bench_assembly(repeats)
    bench_direct(repeats)
    rng = np.random.default_rng(0)
    small_time, small_model, small_frames = bench_sparse_sequence(400, rng, passes=repeats // 2)
    bench_sparse_sequence(2500, rng, passes=max(1, repeats // 7))
    bench_cold(small_model, small_frames, repeats)
    bench_cvxpy(small_model, small_frames, small_time)


if __name__ == "__main__":
    main()
