"""Where the nonlinear calibration's fresh-press error sits: the plate's shear, and why.

Run: ``.venv/bin/python bench/bubble_plate_shear.py [--seed 2027] [--calibration FILE]`` (about
2 minutes on one core; uses the fresh presses of ``bench/bubble_fresh_presses.py``, simulating
them if missing).

1. Each fresh press's share of the squared force-vector error, through the RGB-D front end with
   the shipped ``data/calibrations/sim-bubble-nonlinear.json`` (or ``--calibration``), and the
   plate's in-plane (x-y) force per phase, estimated against true.
2. The front end's displacements in the plate's contact against the simulator's own vertex
   motion (nearest simulator vertex to each sensor vertex): the least-squares gain of the
   measured tangential and normal components on the true ones, per frame.
3. The direct nonlinear estimate fed the simulator's exact displacements, at the simulator's
   own E*t and Poisson ratio, on the plate's sliding frames: its in-plane force with the
   reference taken as unstressed, with the simulator's rest shape (``rest_vertices``: the
   inflation's pre-stress), and with an isotropic pre-tension of Laplace's ``p0 R / 2``; the
   gain is the least-squares slope of estimated on true in-plane force.
"""

import argparse
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bubble_fresh_presses import fresh_recordings, streamed  # noqa: E402
from calibration.bubble import Calibration  # noqa: E402
from fem import BubbleModel  # noqa: E402
from tactile.sim.bubble_recording import read_ground_truth  # noqa: E402

PRETENSION_N_PER_M = 40.0  # Laplace's p0 R / 2 at the simulator's 1.5 kPa reference gauge, R ~ 5 cm


def in_plane(forces: np.ndarray) -> np.ndarray:
    """(F,) N: the x-y size of net forces (F, 3) in the mesh frame (the rim plane's)."""
    return np.linalg.norm(forces[..., :2], axis=-1)


def displacement_gains(sensor, frames, ground) -> list[tuple[int, float, float]]:
    """[(row, tangential gain, normal gain)] of the front end's displacements in the contact."""
    from scipy.spatial import cKDTree

    _, nearest = cKDTree(ground.reference_vertices).query(sensor.model.vertices)
    gains = []
    for row, (estimate, observation) in frames.items():
        contact = np.linalg.norm(ground.vertex_forces[row], axis=1)[nearest] > 1e-3
        if contact.sum() < 3:
            continue
        measured = sensor.displacements(observation, estimate.delta_p)[contact]
        true = ground.displacements[row][nearest][contact]
        normal = sensor.model.vertex_normals[contact]

        def split(u):
            along = np.einsum("ij,ij->i", u, normal)
            return u - along[:, None] * normal, along

        (mt, mn), (tt, tn) = split(measured), split(true)
        gains.append((row, float(np.sum(mt * tt) / np.sum(tt * tt)), float(mn @ tn / (tn @ tn))))
    return gains


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=2027, help="seed of the fresh presses")
    parser.add_argument("--out", default=str(ROOT / "out" / "bench" / "fresh-presses"), help="working folder")
    parser.add_argument("--calibration", default=str(ROOT / "data" / "calibrations" / "sim-bubble-nonlinear.json"),
                        help="the simulated bubble's calibration streamed in parts 1 and 2")
    args = parser.parse_args()
    directories = fresh_recordings(Path(args.out) / f"seed-{args.seed}", args.seed)
    calibration = Calibration.load(args.calibration)
    print(common.machine_line())

    runs = {d.name: streamed(d, calibration) for d in directories}
    errors = {name: sum(float(np.sum((e.net_force - truth[row]) ** 2)) for row, (e, _) in frames.items())
              for name, (_, frames, truth) in runs.items()}
    total = sum(errors.values())
    print("1. share of the squared force-vector error: "
          + ", ".join(f"{name.removeprefix('sim-').removesuffix('-0')} {errors[name] / total:.0%}" for name in errors))
    plate = next(d for d in directories if "plate" in d.name)
    sensor, frames, truth = runs[plate.name]
    ground = read_ground_truth(plate)
    for phase, phase_name in enumerate(ground.phase_names):
        rows = [row for row in frames if ground.phase[row] == phase]
        if rows and in_plane(truth[rows]).mean() > 0.05:
            estimated = in_plane(np.array([frames[row][0].net_force for row in rows])).mean()
            print(f"   plate, {phase_name}: in-plane force {estimated:.2f} N estimated, "
                  f"{in_plane(truth[rows]).mean():.2f} N true ({len(rows)} frames)")

    gains = displacement_gains(sensor, frames, ground)
    tangential, normal = [g[1] for g in gains], [g[2] for g in gains]
    print(f"2. front end in the plate's contact ({len(gains)} frames): tangential displacement gain "
          f"{min(tangential):.2f}-{max(tangential):.2f}, normal {min(normal):.2f}-{max(normal):.2f}")

    simulated = ground.parameters["config"]  # the membrane the press was simulated with
    stiffness, poisson = simulated["young"] * simulated["thickness"], simulated["poisson"]
    sliding = [row for row in range(len(ground.t_s)) if ground.phase_names[ground.phase[row]] == "slide"]
    true_shear = in_plane(ground.net_wrench[sliding, :3])
    print(f"3. direct estimate on the exact displacements, E*t {stiffness:.0f} N/m, Poisson "
          f"{poisson:.2f}, the plate's {len(sliding)} sliding frames (true in-plane force "
          f"{true_shear.min():.2f}-{true_shear.max():.2f} N):")
    references = {"unstressed reference": {},
                  "the simulator's rest shape": {"rest_vertices": ground.rest_vertices},
                  f"pre-tension {PRETENSION_N_PER_M:g} N/m": {"pretension": PRETENSION_N_PER_M}}
    for label, options in references.items():
        model = BubbleModel(ground.reference_vertices, ground.triangles, ground.rim, stiffness=stiffness,
                            poisson=poisson, membrane="nonlinear", **options)
        shear = in_plane(np.array([model.estimate(ground.displacements[row], float(
            ground.pressure_pa[row] - ground.reference_pressure_pa)).net_force for row in sliding]))
        gain = shear @ true_shear / (true_shear @ true_shear)
        print(f"   {label}: {shear.min():.2f}-{shear.max():.2f} N, gain {gain:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
