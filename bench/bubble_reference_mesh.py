"""How far the front end's reference mesh is from the simulated membrane, and what an equilibrium
reference would find.

Run: ``.venv/bin/python bench/bubble_reference_mesh.py [--recording data/recordings/sim-sphere-0]
[--stiffness 400 600 780 1000 1500 3000] [--poisson 0.45]`` (about a minute on one core).

1. The reference mesh the front end builds (`tactile.bubble.mesh_fit.fit_reference_mesh`: the
   description's elliptic dome, height and bulge fitted to the reference depth) against the
   simulator's true reference surface: the RMS height error over the non-rim vertices, and by
   normalised elliptic radius.
2. The equilibrium reference (`tactile.bubble.mesh_fit.fit_equilibrium_mesh`, what
   ``LiftConfig.equilibrium_reference`` builds): the *stress-free* dome's height and bulge fitted
   so that its inflation at the recording's reference gauge pressure (the nonlinear membrane at
   each E*t given) matches the reference depth. Printed per E*t: the dome found, its inflation's
   misfit to the depth, the inflation against the true reference surface, and the dome against
   the simulator's stress-free mesh. The depth's misfit is smallest near the simulator's own E*t:
   the reference shape itself measures E*t against the pressure.

3. Timings, one core: `fem.rest_shape.inflated_rest_shape` on the simulator's own reference at its
   own E*t and Poisson ratio (Newton steps and seconds, and the RMS distance to its stress-free
   mesh), and one `fit_equilibrium_mesh` (what a sensor with ``LiftConfig.equilibrium_reference``
   does at start), medians of three.

The gauge pressure and the true surfaces come from the recording's ``ground_truth.npz``.
"""

import argparse
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RADIUS_BANDS = ((0.0, 0.6), (0.6, 0.8), (0.8, 0.9), (0.9, 1.01))


def main() -> None:
    from scipy.interpolate import LinearNDInterpolator

    from fem.rest_shape import inflated_rest_shape
    from tactile.bubble import load_sensor, open_recording
    from tactile.bubble.mesh_fit import _rho, fit_equilibrium_mesh, fit_reference_mesh, median_depth, surface_points
    from tactile.sim.bubble_recording import read_ground_truth

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--recording", type=Path, default=ROOT / "data" / "recordings" / "sim-sphere-0",
                        help="a simulated recording (with ground_truth.npz)")
    parser.add_argument("--sensor", type=Path, default=ROOT / "data" / "sensors" / "sim-bubble.json")
    parser.add_argument("--stiffness", type=float, nargs="+", default=[400, 600, 780, 1000, 1500, 3000],
                        help="E*t values, N/m, at which the stress-free dome is fitted")
    parser.add_argument("--poisson", type=float, default=0.45, help="the Poisson ratio of those fits")
    args = parser.parse_args()
    description, recording = load_sensor(args.sensor), open_recording(args.recording)
    truth = read_ground_truth(args.recording)
    gauge = truth.reference_pressure_pa - truth.parameters["config"]["atmospheric"]
    depth = median_depth([recording.depth(recording.frames[0], description.depth_unit_m)])
    points = surface_points(depth, recording.ray_x, recording.ray_y, description.mesh_from_camera)
    true_surface = LinearNDInterpolator(truth.reference_vertices[:, :2], truth.reference_vertices[:, 2])

    def surface_error(vertices: np.ndarray, interior: np.ndarray) -> tuple[float, list[float]]:
        error = vertices[:, 2] - true_surface(vertices[:, :2])
        kept = interior & np.isfinite(error)
        rho = _rho(vertices, description)
        bands = [np.sqrt(np.mean(error[kept & (rho >= low) & (rho < high)] ** 2)) for low, high in RADIUS_BANDS]
        return float(np.sqrt(np.mean(error[kept] ** 2))), bands

    vertices, triangles, rim, fit = fit_reference_mesh(description, depth, recording.ray_x, recording.ray_y)
    interior = np.ones(len(vertices), dtype=bool)
    interior[rim] = False
    total, bands = surface_error(vertices, interior)
    print(common.machine_line())
    print(f"{args.recording.name}: reference gauge {gauge:g} Pa; the simulator's stress-free dome: height "
          f"{truth.parameters['config']['dome_height'] * 1e3:.2f} mm, bulge {truth.parameters['config']['bulge']:g}")
    band_names = ", ".join(f"{low:g}-{min(high, 1):g}" for low, high in RADIUS_BANDS)
    print(f"fitted dome (height {fit.height * 1e3:.2f} mm, bulge {fit.bulge:.3f}) against the true reference surface: "
          f"{total * 1e3:.3f} mm RMS; by radius {band_names}: " + ", ".join(f"{b * 1e3:.3f}" for b in bands) + " mm")

    print(f"stress-free dome fitted through its inflation (Poisson {args.poisson:g}):")
    print(f"{'E*t N/m':>8} {'height mm':>9} {'bulge':>6} {'depth misfit mm':>15} {'to true surface mm':>18} "
          f"{'to simulator rest mm':>20}")
    for stiffness in args.stiffness:
        inflated, rest, _, _, dome = fit_equilibrium_mesh(description, points, fit, gauge, stiffness, args.poisson)
        to_rest = np.sqrt(np.mean(np.sum((rest - truth.rest_vertices) ** 2, axis=1)))
        print(f"{stiffness:8.0f} {dome.height * 1e3:9.2f} {dome.bulge:6.3f} {dome.depth_rms * 1e3:15.3f} "
              f"{surface_error(inflated, interior)[0] * 1e3:18.3f} {to_rest * 1e3:20.3f}", flush=True)

    simulator = truth.parameters["config"]
    own = (simulator["young"] * simulator["thickness"], simulator["poisson"])
    found = inflated_rest_shape(truth.reference_vertices, truth.triangles, truth.rim, *own, gauge)
    inverse_s = common.median_seconds(
        lambda: inflated_rest_shape(truth.reference_vertices, truth.triangles, truth.rim, *own, gauge), 3, warmup=0)
    to_rest = np.sqrt(np.mean(np.sum((found.vertices - truth.rest_vertices) ** 2, axis=1)))
    print(f"inflated_rest_shape on the simulator's reference at its own {own[0]:g} N/m, Poisson {own[1]:g}: "
          f"{found.steps} Newton steps, {inverse_s:.2f} s, {to_rest * 1e3:.3f} mm RMS from its stress-free mesh")
    stiffness = args.stiffness[len(args.stiffness) // 2]
    fit_s = common.median_seconds(
        lambda: fit_equilibrium_mesh(description, points, fit, gauge, stiffness, args.poisson), 3, warmup=0)
    print(f"fit_equilibrium_mesh at {stiffness:g} N/m: {fit_s:.2f} s")


if __name__ == "__main__":
    main()
