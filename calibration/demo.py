"""``tars demo``: the main job on shipped data, no arguments needed.

Part 1 checks the membrane model itself: a generated bubble, a simulated indentation
(forces put on the membrane, displacements from a forward solve plus camera-like noise),
and the direct and group-sparse estimates recovering the net force.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

DEFAULT_OUT = Path("out/demo")
NOISE = 1e-4  # m, displacement noise added to the forward solve (a depth camera's, roughly)
SPARSITY = 3e-5  # m^2/N


def add_demo_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output folder (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulated noise")


def run_model_check(out: Path, rng: np.random.Generator) -> dict:
    """Simulated indentation of a 390-vertex dome; prints recovered vs true net force, writes a PNG."""
    from fem import BubbleModel, elliptic_dome
    from fem.synthetic import gaussian_press_forces
    from tactile.plots import plot_pressure_map

    vertices, triangles, rim = elliptic_dome(390)
    model = BubbleModel(vertices, triangles, rim, stiffness=800.0, poisson=0.5)
    contact_point = vertices[np.argmax(vertices[:, 2])] + [0.01, 0.005, 0.0]
    forces = gaussian_press_forces(model, contact_point, peak_pressure=8000.0, radius=0.009,
                                   shear=(0.15, -0.05, 0.0))
    delta_p = 350.0
    displacements = model.displacements_under(forces, delta_p)
    observed = displacements + rng.normal(0.0, NOISE, displacements.shape)
    observed[model.rim] = 0.0
    true_force = forces.sum(axis=0)
    rows = [("true (forward solve)", true_force, 0.0)]
    exact = model.estimate(displacements, delta_p)
    rows.append(("direct, exact displacements", exact.net_force, 0.0))
    start = time.perf_counter()
    direct = model.estimate(observed, delta_p)
    rows.append((f"direct, {NOISE * 1e3:.1f} mm noise", direct.net_force, time.perf_counter() - start))
    start = time.perf_counter()
    sparse = model.estimate(observed, delta_p, sparsity=SPARSITY)
    rows.append((f"group-sparse, lambda {SPARSITY:g}", sparse.net_force, time.perf_counter() - start))
    print(f"Membrane model check: {model.n_vertices}-vertex dome, E*t {model.stiffness:g} N/m, "
          f"nu {model.poisson:g}, dp {delta_p:g} Pa")
    print(f"  {'estimate':32s} {'Fx (N)':>8s} {'Fy (N)':>8s} {'Fz (N)':>8s} {'time':>9s}")
    for name, force, seconds in rows:
        timing = f"{seconds * 1e3:7.2f}ms" if seconds else ""
        print(f"  {name:32s} {force[0]:8.3f} {force[1]:8.3f} {force[2]:8.3f} {timing:>9s}")
    picture = out / "model_check_pressure.png"
    plot_pressure_map(sparse, picture, title="group-sparse estimate of a simulated press",
                      true_net_force=true_force)
    print(f"  pressure map: {picture}")
    return {"true": true_force, "direct": direct.net_force, "sparse": sparse.net_force}


def run_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    run_model_check(out, np.random.default_rng(args.seed))
    return 0
