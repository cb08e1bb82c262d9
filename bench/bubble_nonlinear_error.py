"""Does the geometrically nonlinear membrane lower the linear model's error floor on the simulator?

Run: ``.venv/bin/python bench/bubble_nonlinear_error.py`` (about ten seconds; the shipped
``data/recordings/sim-*``); ``--sparse`` adds the group-sparse estimate (about 4 minutes).

As ``bench/bubble_model_error.py``: the simulator's own vertex displacements and air
pressure go into the direct estimate (no camera, no sparsity), whose net force over the
non-rim vertices is compared with the simulator's net contact force, split along the true
contact normal; RMSE in % of the peak normal or shear force, per press phase. Models:

- linear: ``F = K U - dp a n`` (`fem.model`, the floor quoted in the README);
- nonlinear: the total-Lagrangian membrane of `fem.nonlinear` about the reference (inflated)
  shape taken as stress-free, pressure change on the deformed areas and normals;
- nonlinear + pretension: the same membrane with an isotropic pre-tension N0 of the reference
  and the reference gauge pressure on the deformed shape (what a real sensor, whose
  stress-free shape is unknown, can use); N0 is fitted from ``PRETENSION_GRID`` in both
  columns (the simulator has no such parameter);
- nonlinear + inflation: the same membrane measured from the simulator's stress-free rest
  shape, so the reference carries the inflation's pre-stress, with the reference gauge
  pressure acting on the deformed shape (the simulator's own physics, up to the lumping of
  the pressure load and MuJoCo's flex discretisation).

Each model is shown with the simulator's E*t and Poisson ratio and with both fitted to every
frame of every press (grid search, least squared net-force error over the frames in contact:
the best each model can do). The net force is linear in E*t for every model (the gauge
terms do not scale with it), so the search over E*t is done in closed form per grid point.

``--sparse``: the group-sparse estimate (warm-started frame to frame) from the same exact
displacements, with and without the refit of `fem.debias`, for the fitted linear model, the
fitted unstressed nonlinear one and the fitted pre-tensioned one (its forces' higher-order part
expanded at a first linearised estimate, the default, and at the observation), at sparsity
scales ``lambda * E*t`` of ``SPARSE_SCALES``.
Both models' parameters were fitted on these same presses (direct estimate), so the figures
are the best these models allow, not what a calibration on other presses gets.
"""

import argparse
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bubble_model_error import POISSON_GRID, STIFFNESS_GRID, press_data, split  # noqa: E402

from fem import BubbleModel  # noqa: E402
from fem.nonlinear import NonlinearMembrane, area_normals  # noqa: E402

MODELS = ("linear", "nonlinear", "nonlinear + pretension", "nonlinear + inflation")
PRETENSION_GRID = (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0)  # N/m, isotropic reference tension
SPARSE_SCALES = (0.003, 0.01, 0.03)  # m, lambda * E*t of the group-sparse rows


def net_parts(press, model_name: str, poisson: float):
    """(elastic per unit E*t (F, 3) N/(N/m), load (F, 3) N, pre-tension part per unit N0 (F, 3) m):
    net force = E*t * elastic + N0 * tension - load."""
    model, truth = press["model"], press["truth"]
    interior = model.interior
    U, dp = truth.displacements, press["delta_p"]
    if model_name == "linear":
        K = model.with_parameters(1.0, poisson).K
        elastic = np.array([(K @ u.ravel()).reshape(-1, 3)[interior].sum(axis=0) for u in U])
        load = dp[:, None] * model.pressure_load(1.0)[interior].sum(axis=0)
        return elastic, load, np.zeros_like(load)
    rest = truth.rest_vertices if model_name == "nonlinear + inflation" else None
    gauge = press["gauge"] if model_name != "nonlinear" else 0.0
    unit = NonlinearMembrane.build(model.vertices, model.triangles, model.rim, 1.0, poisson, rest=rest)
    tension = NonlinearMembrane.build(model.vertices, model.triangles, model.rim, 0.0, poisson, tension=1.0)
    reference_load = gauge * area_normals(model.vertices, model.triangles, unit.sign)[interior].sum(axis=0)
    elastic, load, pretension = [], [], []
    for u, p in zip(U, dp):
        elastic.append(unit.residual(u, 0.0)[interior].sum(axis=0))  # f_int(X + U) - f_int(X), E*t = 1
        pretension.append(tension.residual(u, 0.0)[interior].sum(axis=0))  # the same of N0 = 1 N/m alone
        load.append((gauge + p) * area_normals(model.vertices + u, model.triangles, unit.sign)[interior].sum(axis=0)
                    - reference_load)
    return np.array(elastic), np.array(load), np.array(pretension)


def sparse_net_forces(press, stiffness: float, poisson: float, scale: float, debias: bool,
                      expand_at: str = "estimate", **membrane) -> np.ndarray:
    """(F, 3) N: group-sparse net forces of a press's frames, warm-started, the refit when ``debias``."""
    truth = press["truth"]
    model = BubbleModel(truth.reference_vertices, truth.triangles, truth.rim, stiffness, poisson, **membrane)
    previous, forces = None, []
    options = {"sparsity": scale / stiffness, "expand_at": expand_at}
    for U, dp in zip(truth.displacements, press["delta_p"]):
        previous = model.estimate(U, float(dp), initial=previous, **options)
        estimate = (model.estimate(U, float(dp), initial=previous, debias="support+ring", **options) if debias
                    else previous)
        forces.append(estimate.net_force)
    return np.array(forces)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sparse", action="store_true", help="also the group-sparse estimate (minutes)")
    args = parser.parse_args()
    directories = sorted(p for p in (ROOT / "data" / "recordings").glob("sim-*") if p.is_dir())
    presses = [press_data(d) for d in directories]
    contact = [p["in_contact"] for p in presses]
    truth = np.concatenate([p["force"][c] for p, c in zip(presses, contact)])
    normal = np.concatenate([p["normal"][c] for p, c in zip(presses, contact)])
    phase = np.concatenate([p["truth"].phase[c] for p, c in zip(presses, contact)])
    _, _, t_normal, t_shear = split(truth, truth, normal)
    peak_normal, peak_shear = np.abs(t_normal).max(), np.linalg.norm(t_shear, axis=1).max()
    own_stiffness, own_poisson = presses[0]["stiffness"], presses[0]["poisson"]
    poissons = sorted(set(POISSON_GRID) | {own_poisson})
    columns, fits = {}, {}
    for name in MODELS:
        best = None
        for poisson in poissons:
            parts = [net_parts(p, name, poisson) for p in presses]
            elastic, load, pretension = (np.concatenate([part[j][c] for part, c in zip(parts, contact)])
                                         for j in range(3))
            tensions = PRETENSION_GRID if name == "nonlinear + pretension" else (0.0,)
            if poisson == own_poisson:  # the simulator's E*t and nu; N0 (if any) fitted
                losses = [np.sum((own_stiffness * elastic + t * pretension - load - truth) ** 2) for t in tensions]
                t = tensions[int(np.argmin(losses))]
                columns[f"{name}, simulator's"] = own_stiffness * elastic + t * pretension - load
            if poisson in POISSON_GRID:
                for t in tensions:
                    losses = [np.sum((s * elastic + t * pretension - load - truth) ** 2) for s in STIFFNESS_GRID]
                    k = int(np.argmin(losses))
                    if best is None or losses[k] < best[0]:
                        best = (losses[k], STIFFNESS_GRID[k], poisson, t,
                                STIFFNESS_GRID[k] * elastic + t * pretension - load)
        columns[f"{name}, fitted"] = best[4]
        fits[name] = best[1:4]
    print(f"{len(presses)} simulated presses, {len(truth)} frames in contact; peak normal {peak_normal:.2f} N, "
          f"peak shear {peak_shear:.2f} N; simulator's E*t {own_stiffness:.0f} N/m, nu {own_poisson:.2f}")
    print("fitted: " + "; ".join(f"{name} E*t {s:.0f} N/m, nu {nu:.2f}" + (f", N0 {t:.0f} N/m" if t else "")
                                 for name, (s, nu, t) in fits.items()))
    print("normal % / shear % of peak")
    print(f"{'phase':>9s} {'frames':>6s}" + "".join(f" | {name:>34s}" for name in columns))
    names = presses[0]["truth"].phase_names
    rows = [(name, phase == k) for k, name in enumerate(names) if np.any(phase == k)] + [("all", phase >= 0)]
    for name, rows_of in rows:
        cells = []
        for estimates in columns.values():
            normal_error, shear_error, _, _ = split(estimates[rows_of], truth[rows_of], normal[rows_of])
            cells.append(f"{100 * np.sqrt(np.mean(normal_error**2)) / peak_normal:5.1f} / "
                         f"{100 * np.sqrt(np.mean(np.sum(shear_error**2, axis=1))) / peak_shear:5.1f}")
        print(f"{name:>9s} {int(rows_of.sum()):6d}" + "".join(f" | {cell:>34s}" for cell in cells))
    if not args.sparse:
        return 0
    print("group-sparse estimate, all frames in contact, normal % / shear % of peak (sparse | with the refit):")
    stiffness, poisson, _ = fits["linear"]
    unstressed = fits["nonlinear"]
    tensioned = fits["nonlinear + pretension"]
    for scale in SPARSE_SCALES:
        cells = []
        for label, parameters, membrane in (
                (f"linear E*t {stiffness:.0f}", (stiffness, poisson), lambda p: {}),
                (f"nonlinear E*t {unstressed[0]:.0f}", unstressed[:2], lambda p: {"membrane": "nonlinear"}),
                (f"nonlinear E*t {tensioned[0]:.0f} N0 {tensioned[2]:.0f}", tensioned[:2],
                 lambda p: {"membrane": "nonlinear", "pretension": tensioned[2], "reference_gauge": p["gauge"]}),
                ("the same, expand_at='observation'", tensioned[:2],
                 lambda p: {"membrane": "nonlinear", "pretension": tensioned[2], "reference_gauge": p["gauge"],
                            "expand_at": "observation"})):
            parts = []
            for debias in (False, True):
                estimates = np.concatenate([sparse_net_forces(p, *parameters, scale, debias, **membrane(p))[c]
                                            for p, c in zip(presses, contact)])
                normal_error, shear_error, _, _ = split(estimates, truth, normal)
                parts.append(f"{100 * np.sqrt(np.mean(normal_error**2)) / peak_normal:.1f} / "
                             f"{100 * np.sqrt(np.mean(np.sum(shear_error**2, axis=1))) / peak_shear:.1f}")
            cells.append(f"{label}: {parts[0]} | {parts[1]}")
        print(f"  scale {1000 * scale:4.0f} mm:\n    " + "\n    ".join(cells), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
