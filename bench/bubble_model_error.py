"""How far the linear membrane model is from the MuJoCo bubble simulator, phase by phase.

Run: ``.venv/bin/python bench/bubble_model_error.py`` (a few seconds; the shipped
``data/recordings/sim-*``).

The simulator's own vertex displacements and air pressure go into the direct estimate
(``F = K U - dp a n``: no camera, no sparsity), whose net force over the non-rim vertices is
compared with the simulator's net contact force, split along the true contact normal (the
force-weighted mean vertex normal). Three models:

- simulator's parameters: the E*t and Poisson ratio the simulation ran with;
- shipped calibration: the E*t and Poisson ratio of ``data/calibrations/sim-bubble.json``
  (fitted through the RGB-D front end by ``tars demo``'s calibration), still direct;
- fitted: the E*t and Poisson ratio minimising the squared net-force error over every frame
  of every press (a grid; the best the linear model can do on these presses);
- fitted + prestress: the same search with the linearised pre-tension of the inflated
  membrane added, i.e. the geometric stiffness of the membrane stress the simulator's
  inflation put in (from its rest and reference shapes) minus the stiffness of the
  follower pressure load ``p0 d(a n)/dx``.

RMSE is printed as % of the peak normal or shear force over all frames, per press phase.

Last, the mesh: the net force of the linear membrane is the negative of the rim reactions
(and ``dp a n``), so it depends on how the mesh resolves the strain next to the rim. The
fitted model is applied to the same displacements interpolated (linearly) onto the
project's elliptic domes of ``DOME_SIZES`` vertices, their heights put on the simulator's
reference surface so that only the triangulation differs; printed is the least-squares
gain (estimated / true) of the normal and of the shear force. A calibrated E*t therefore
belongs to the mesh it was fitted with.
"""

import json
import sys
from pathlib import Path

import common  # noqa: F401  (sets single-threaded BLAS before numpy loads)
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from scipy.interpolate import LinearNDInterpolator  # noqa: E402

from calibration.errors import split_normal_shear  # noqa: E402
from fem import BubbleModel, elliptic_dome, geometry  # noqa: E402
from fem.assembly import assemble  # noqa: E402
from fem.element import shape_function_gradients  # noqa: E402
from fem.estimate import direct_forces  # noqa: E402
from tactile.sim.bubble_recording import read_ground_truth  # noqa: E402

POISSON_GRID = (0.0, 0.15, 0.3, 0.45, 0.5)
STIFFNESS_GRID = np.geomspace(100.0, 4000.0, 60)  # N/m
DOME_SIZES = (390, 800)  # vertices of the re-meshed domes of the mesh comparison


def surface_gradients(vertices, triangles):
    """(T, 3, 3) gradients in 3D of each triangle's three hat functions, (T,) areas, (T, 3) unit normals."""
    cross = geometry.triangle_crosses(vertices, triangles)
    areas = geometry.triangle_areas(cross)
    normals = cross / (2.0 * areas[:, None])
    return shape_function_gradients(vertices, triangles, normals, areas), areas, normals


def assemble_blocks(blocks, triangles, n_vertices):
    """CSR (3M, 3M) from per-triangle (T, 3, 3, 3, 3) vertex-pair blocks [t, a, b, i, j]."""
    return assemble(np.ascontiguousarray(blocks.transpose(0, 1, 3, 2, 4)).reshape(len(triangles), 9, 9),
                    triangles, n_vertices)


def prestress_stiffness(rest, reference, triangles, stiffness, poisson, gauge, outward):
    """Linearised pre-tension about the reference shape: geometric stiffness of the CST membrane
    stress of the rest -> reference inflation, minus ``gauge`` times the follower-load stiffness."""
    gradients, areas, normals = surface_gradients(rest, triangles)
    strain_3d = np.einsum("tai,taj->tij", (reference - rest)[triangles], gradients)
    tangent = np.eye(3) - normals[:, :, None] * normals[:, None, :]
    strain = tangent @ (0.5 * (strain_3d + strain_3d.transpose(0, 2, 1))) @ tangent
    trace = np.trace(strain, axis1=1, axis2=2)
    stress = stiffness / (1 - poisson**2) * ((1 - poisson) * strain + poisson * trace[:, None, None] * tangent)
    gradients, areas, _ = surface_gradients(reference, triangles)
    scalar = np.einsum("t,tai,tij,tbj->tab", areas, gradients, stress, gradients)
    geometric = assemble_blocks(scalar[:, :, :, None, None] * np.eye(3), triangles, len(reference))

    def skew(v):
        s = np.zeros(v.shape[:-1] + (3, 3))
        s[..., 0, 1], s[..., 0, 2], s[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
        return s - s.transpose(0, 2, 1)

    # d/dx_b of the lumped area vector (1/6) (x1 - x0) x (x2 - x0) seen by each corner a
    a, b, c = (reference[triangles[:, k]] for k in range(3))
    d_area = np.stack([skew(c) - skew(b), skew(a) - skew(c), skew(b) - skew(a)], axis=1) / 2  # (T, 3, 3, 3)
    load = assemble_blocks(np.broadcast_to(d_area[:, None] / 3, (len(triangles), 3, 3, 3, 3)), triangles,
                           len(reference))
    lumped = np.zeros_like(reference)
    for k in range(3):
        np.add.at(lumped, triangles[:, k], np.cross(b - a, c - a) / 6)
    sign = np.sign(np.sum(lumped * outward))  # orient the area vectors out of the bubble
    return geometric - gauge * sign * load


def press_data(directory):
    """One recording: its reference mesh, displacements, pressure change, true net force and normal."""
    truth = read_ground_truth(directory)
    parameters = truth.parameters["config"]
    model = BubbleModel(truth.reference_vertices, truth.triangles, truth.rim, 1.0, 0.3)
    weights = np.linalg.norm(truth.vertex_forces, axis=2)
    normal = weights @ model.vertex_normals
    in_contact = np.linalg.norm(normal, axis=1) > 0
    normal[in_contact] /= np.linalg.norm(normal[in_contact], axis=1, keepdims=True)
    return {"truth": truth, "model": model, "in_contact": in_contact, "normal": normal,
            "force": truth.vertex_forces[:, model.interior].sum(axis=1),
            "delta_p": truth.pressure_pa - truth.reference_pressure_pa,
            "stiffness": parameters["young"] * parameters["thickness"], "poisson": parameters["poisson"],
            "gauge": truth.reference_pressure_pa - parameters["atmospheric"]}


def net_forces(press, K):
    """(F, 3) N, direct-estimate net force of every frame for stiffness matrix ``K``."""
    model, truth = press["model"], press["truth"]
    load = press["delta_p"][:, None, None] * model.pressure_load(1.0)
    return direct_forces(K, truth.displacements, load)[:, model.interior].sum(axis=1)


def fit(presses, extra=None):
    """Grid search of (E*t, nu) for the least squared net-force error; returns (loss, E*t, nu, estimates)."""
    best = None
    for poisson in POISSON_GRID:
        unit = [p["model"].with_parameters(1.0, poisson).K for p in presses]
        for stiffness in STIFFNESS_GRID:
            estimates = [net_forces(p, stiffness * k + (0 if extra is None else e))
                         for p, k, e in zip(presses, unit, extra or [None] * len(presses))]
            loss = sum(float(np.sum((e - p["force"])[p["in_contact"]] ** 2)) for e, p in zip(estimates, presses))
            if best is None or loss < best[0]:
                best = (loss, stiffness, poisson, estimates)
    return best


def split(estimated, truth, normal):
    """Normal and shear errors (F,), (F, 3) N, and the true normal and shear parts."""
    (e_n, e_s), (t_n, t_s) = split_normal_shear(estimated, normal), split_normal_shear(truth, normal)
    return e_n - t_n, e_s - t_s, t_n, t_s


def remeshed_forces(press, n_vertices, stiffness, poisson, sparsity=0.0):
    """(F, 3) N: net forces of the press (direct estimate, or group-sparse with ``sparsity`` > 0,
    warm-started) on the simulator's mesh (``n_vertices`` None) or on the project's
    ``n_vertices`` dome, its heights and the displacements interpolated from the simulator's."""
    truth, parameters = press["truth"], press["truth"].parameters["config"]
    if n_vertices is None:
        vertices, triangles, rim = truth.reference_vertices, truth.triangles, truth.rim
    else:
        vertices, triangles, rim = elliptic_dome(n_vertices, semi_axes=tuple(parameters["semi_axes"]),
                                                 height=parameters["dome_height"], bulge=parameters["bulge"],
                                                 rim_z=parameters["rim_z"], centre=tuple(parameters["centre"]))
    plan = truth.reference_vertices[:, :2]
    interior = np.ones(len(vertices), bool)
    interior[rim] = False
    if n_vertices is not None:
        vertices[interior, 2] = LinearNDInterpolator(plan, truth.reference_vertices[:, 2])(vertices[interior, :2])
    model = BubbleModel(vertices, triangles, rim, stiffness, poisson)
    forces, previous = [], None
    for k in range(len(truth.displacements)):
        U = np.zeros_like(vertices)
        U[interior] = LinearNDInterpolator(plan, truth.displacements[k])(vertices[interior, :2])
        previous = model.estimate(U, press["delta_p"][k], sparsity=sparsity, initial=previous)
        forces.append(previous.net_force)
    return np.array(forces)


def gains(estimates, truth, normal):
    """Least-squares gains (estimated / true) of the normal and of the shear force."""
    (e_n, e_s), (t_n, t_s) = split_normal_shear(estimates, normal), split_normal_shear(truth, normal)
    return float(e_n @ t_n / (t_n @ t_n)), float(np.sum(e_s * t_s) / np.sum(t_s * t_s))


def main() -> int:
    directories = sorted(p for p in (ROOT / "data" / "recordings").glob("sim-*") if p.is_dir())
    presses = [press_data(d) for d in directories]
    own = [net_forces(p, p["model"].with_parameters(p["stiffness"], p["poisson"]).K) for p in presses]
    shipped = json.loads((ROOT / "data" / "calibrations" / "sim-bubble.json").read_text())["parameters"]
    calibrated = [net_forces(p, p["model"].with_parameters(shipped["stiffness_n_per_m"], shipped["poisson"]).K)
                  for p in presses]
    _, stiffness, poisson, fitted = fit(presses)
    extra = [prestress_stiffness(p["truth"].rest_vertices, p["truth"].reference_vertices, p["truth"].triangles,
                                 p["stiffness"], p["poisson"], p["gauge"],
                                 p["model"].vertex_normals * p["model"].vertex_areas[:, None]) for p in presses]
    _, stiffness_p, poisson_p, prestressed = fit(presses, extra)
    names = presses[0]["truth"].phase_names
    phase = np.concatenate([p["truth"].phase[p["in_contact"]] for p in presses])
    truth = np.concatenate([p["force"][p["in_contact"]] for p in presses])
    normal = np.concatenate([p["normal"][p["in_contact"]] for p in presses])
    _, _, t_normal, t_shear = split(truth, truth, normal)
    peak_normal, peak_shear = np.abs(t_normal).max(), np.linalg.norm(t_shear, axis=1).max()
    print(f"{len(presses)} simulated presses, {len(truth)} frames in contact; peak normal {peak_normal:.2f} N, "
          f"peak shear {peak_shear:.2f} N")
    print(f"simulator's parameters: E*t {presses[0]['stiffness']:.0f} N/m, nu {presses[0]['poisson']:.2f}; "
          f"shipped calibration: E*t {shipped['stiffness_n_per_m']:.0f} N/m, nu {shipped['poisson']:.2f}; "
          f"fitted: E*t {stiffness:.0f} N/m, nu {poisson:.2f}; fitted + prestress: E*t {stiffness_p:.0f} N/m, "
          f"nu {poisson_p:.2f}")
    columns = {"simulator's parameters": own, "shipped calibration": calibrated, "fitted": fitted,
               "fitted + prestress": prestressed}
    print(f"{'phase':>9s} {'frames':>6s}" + "".join(f" | {name:>24s}" for name in columns))
    print(f"{'':>16s}" + " | normal % / shear % of peak" * len(columns))
    rows = [(name, phase == k) for k, name in enumerate(names) if np.any(phase == k)] + [("all", phase >= 0)]
    for name, rows_of in rows:
        cells = []
        for estimates in columns.values():
            e = np.concatenate([x[p["in_contact"]] for x, p in zip(estimates, presses)])
            normal_error, shear_error, _, _ = split(e[rows_of], truth[rows_of], normal[rows_of])
            cells.append(f"{100 * np.sqrt(np.mean(normal_error**2)) / peak_normal:11.1f} / "
                         f"{100 * np.sqrt(np.mean(np.sum(shear_error**2, axis=1))) / peak_shear:9.1f}")
        print(f"{name:>9s} {int(rows_of.sum()):6d}" + "".join(f" | {cell:>24s}" for cell in cells))
    print("hold frames, fitted model, estimated / true normal force by indenter:")
    for directory, press, estimates in zip(directories, presses, fitted):
        hold = press["truth"].phase == names.index("hold")
        e_n = split_normal_shear(estimates[hold], press["normal"][hold])[0]
        t_n = split_normal_shear(press["force"][hold], press["normal"][hold])[0]
        print(f"  {directory.name:>18s}: {np.mean(e_n / t_n):.2f}")
    print(f"mesh comparison, all frames in contact, gain of the normal / shear force: direct estimate of the "
          f"fitted model (E*t {stiffness:.0f} N/m, nu {poisson:.2f}); group-sparse estimate with the shipped "
          f"calibration (E*t {shipped['stiffness_n_per_m']:.0f} N/m, nu {shipped['poisson']:.2f}, "
          f"lambda {shipped['sparsity_m2_per_n']:.2e} m^2/N)")
    for n in (None, *DOME_SIZES):
        name = "simulator's mesh" if n is None else f"dome, {n} vertices"
        cells = []
        for parameters in ((stiffness, poisson), (shipped["stiffness_n_per_m"], shipped["poisson"],
                                                  shipped["sparsity_m2_per_n"])):
            estimates = [remeshed_forces(p, n, *parameters) for p in presses]
            e = np.concatenate([x[p["in_contact"]] for x, p in zip(estimates, presses)])
            cells.append("%.2f / %.2f" % gains(e, truth, normal))
        print(f"  {name:>20s}: direct {cells[0]}   group-sparse {cells[1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
