"""How firmly a recording's reference depth chooses the stress-free dome's E*t.

Run: ``.venv/bin/python bench/bubble_rest_dome_scan.py ../shared/datasets/punyo-press
[--sensor data/sensors/punyo-press.json] [--gauge-offsets 0 1.4 2] [--poisson 0.45]`` (about
half a minute per offset on one core).

`tars calibrate --lift-equilibrium-reference` chooses the stress-free dome's E*t by the depth
misfit of its inflation (`tactile.bubble.mesh_fit.preferred_rest_stiffness`, over
`REST_STIFFNESS_GRID`), at the reference gauge pressure: the mean of the reference frames'
pressures less the ambient pressure. This bench repeats that scan with the gauge moved by a few
pascals (an offset of +1.4 Pa on the punyo press is the median of its five reference frames
instead of their mean), printing per E*t the dome found and its inflation's misfit. A choice that
moves under such an offset is the optimiser's, not the depth's.

It also prints the misfit, by the same measure (`mesh_fit.surface_height_residual`), of the dome
fitted to the depth directly (`fit_dome`, the linear model's reference mesh), overall and inside
a normalised radius of 0.6: the floor of that measure on this depth.
"""

import argparse
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    from scipy.spatial import cKDTree

    from calibration.bubble import reference_inflation
    from tactile.bubble import load_sensor, open_recording
    from tactile.bubble.lifting import LiftConfig
    from tactile.bubble.mesh_fit import (REST_STIFFNESS_GRID, _rho, dome_mesh, fit_equilibrium_mesh,
                                         surface_height_residual)

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("recording", type=Path, help="a bubble recording folder (e.g. ../shared/datasets/punyo-press)")
    parser.add_argument("--sensor", type=Path, default=ROOT / "data" / "sensors" / "punyo-press.json")
    parser.add_argument("--reference-frames", type=int, nargs="+", default=[0, 1, 2, 3, 4],
                        help="rows of frames.csv forming the reference (the shipped calibrations' 0:5)")
    parser.add_argument("--gauge-offsets", type=float, nargs="+", default=[0.0, 1.4, 2.0],
                        help="Pa added to the reference gauge pressure, one scan each")
    parser.add_argument("--poisson", type=float, default=LiftConfig().rest_poisson,
                        help="the Poisson ratio of the stress-free dome's inflation")
    args = parser.parse_args()
    description, recording = load_sensor(args.sensor), open_recording(args.recording)
    rows = args.reference_frames
    points, dome, gauge = reference_inflation(recording, description, rows, LiftConfig())
    pressures = description.pressure_pa(recording.column(description.pressure_column))[rows]
    tree = cKDTree(points[:, :2])

    vertices, _, rim = dome_mesh(description, dome.height, dome.bulge)
    interior = np.ones(len(vertices), dtype=bool)
    interior[rim] = False
    residual = surface_height_residual(vertices, interior, points, tree, description)
    compared = residual != 0.0
    inner = compared & (_rho(vertices, description) < 0.6)
    print(common.machine_line())
    print(f"{args.recording.name}: reference gauge {gauge:.1f} Pa (mean of rows {rows}; their median "
          f"{np.median(pressures) - np.mean(pressures):+.1f} Pa from it)")
    print(f"the dome fitted to the depth (height {dome.height * 1e3:.2f} mm, bulge {dome.bulge:.3f}): misfit "
          f"{np.sqrt(np.mean(residual[compared] ** 2)) * 1e3:.3f} mm RMS over {compared.sum()} vertices, "
          f"{np.sqrt(np.mean(residual[inner] ** 2)) * 1e3:.3f} mm inside radius 0.6")
    print(f"stress-free dome fitted through its inflation (Poisson {args.poisson:g}); per E*t: misfit mm (bulge)")
    for offset in args.gauge_offsets:
        scan = {}
        for stiffness in REST_STIFFNESS_GRID:
            fit = fit_equilibrium_mesh(description, points, dome, gauge + offset, stiffness, args.poisson)[4]
            scan[stiffness] = fit
        chosen = min(scan, key=lambda e: scan[e].depth_rms)
        print(f"gauge {offset:+.1f} Pa: chooses {chosen:g} N/m; " + ", ".join(
            f"{e:g}: {f.depth_rms * 1e3:.3f} ({f.bulge:.2f})" for e, f in scan.items()), flush=True)


if __name__ == "__main__":
    main()
