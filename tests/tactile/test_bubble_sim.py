"""The simulated soft bubble against physics: gas law, equilibrium, force balance, camera geometry."""

import json

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from tactile.sim.bubble import (BubbleSimConfig, BubbleSimulation, Indenter, PressPlan,  # noqa: E402
                                approach_pose, enclosed_volume, parked_pose, pressure_forces,
                                simulate_press)
from tactile.sim.bubble_camera import (BubbleCamera, membrane_texcoords, pattern_texture,  # noqa: E402
                                       render_rgbd)
from tactile.bubble.recording import RecordingError, open_recording  # noqa: E402
from tactile.sim.bubble_recording import (CSV_COLUMNS, DEPTH_UNIT_M, read_ground_truth,  # noqa: E402
                                          sensor_description, write_recording)

# A short press: settle, press, long hold (to reach equilibrium), small slide and twist, hold, release.
SHORT_STEPS = (20, 150, 120, 80, 60, 80, 120)


@pytest.fixture(scope="module")
def config():
    return BubbleSimConfig()


@pytest.fixture(scope="module")
def reference(config):
    return BubbleSimulation(config, Indenter("sphere", 0.008), parked_pose(config)).inflate()


@pytest.fixture(scope="module")
def press(config, reference):
    top = int(np.argmax(reference.vertices[:, 2]))
    plan = PressPlan(vertex=top, depth=0.006, slide=(0.002, 0.001), twist=0.1, steps=SHORT_STEPS,
                     frame_every=10)
    _, result = simulate_press(config, Indenter("sphere", 0.008), plan, reference)
    return plan, result


def test_reference_dome_is_in_equilibrium_with_its_gauge_pressure(config, reference):
    """At the inflated reference the rim carries the whole air load: gauge * base area, along z.

    The pressure force summed over an open dome equals gauge times its rim's area vector; the
    membrane is in equilibrium when MuJoCo's elastic forces cancel it on every free vertex.
    """
    gauge = reference.pressure - config.atmospheric
    assert gauge == pytest.approx(config.reference_gauge)
    sim = BubbleSimulation(config, Indenter("sphere", 0.008), parked_pose(config))
    sim.inflate(reference)
    mujoco.mj_forward(sim.model, sim.data)
    _, triangles, rim = config.mesh()
    forces = pressure_forces(reference.vertices, triangles, gauge)
    elastic = sim.data.qfrc_passive[sim.free_dofs].reshape(-1, 3)
    residual = np.abs(forces[sim.free] + elastic).max()
    assert residual < 0.02 * np.abs(forces[sim.free]).max()  # settled to 2 % of a vertex load
    rim_xy = reference.vertices[rim, :2]
    x, y = rim_xy[:, 0], rim_xy[:, 1]
    base_area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    rim_reaction = -forces.sum(axis=0)  # the rest of the membrane is in equilibrium
    np.testing.assert_allclose(rim_reaction, [0.0, 0.0, -gauge * base_area], atol=1e-9 + 1e-9 * gauge)
    # ... and close to the analytic ellipse area pi a b (the rim polygon is inscribed).
    assert base_area == pytest.approx(np.pi * np.prod(config.semi_axes), rel=0.01)


def test_pressure_follows_the_isothermal_gas_law(config, reference, press):
    """p (V + V_dead) stays the sealed constant; V is checked against a closed trimesh's volume."""
    import trimesh

    _, result = press
    _, triangles, rim = config.mesh()
    peak = int(np.argmax(result.pressure))
    vertices = result.vertices[peak]
    # Close the dome with a fan over the rim (centroid on the rim plane) for an independent volume.
    rim_loop = rim[np.argsort(np.arctan2(*(vertices[rim, :2] - vertices[rim, :2].mean(0)).T[::-1]))]
    centre = np.append(vertices[rim, :2].mean(0), config.rim_z)
    cap = np.column_stack([np.full(len(rim_loop), len(vertices)), np.roll(rim_loop, -1), rim_loop])
    closed = trimesh.Trimesh(np.vstack([vertices, centre]), np.vstack([triangles, cap]), process=False)
    volume = abs(closed.volume)
    origin = np.array([*config.centre, config.rim_z])
    assert enclosed_volume(vertices, triangles, origin) == pytest.approx(volume, rel=1e-9)
    assert result.pressure[peak] * (volume + config.dead_volume) == pytest.approx(reference.gas_constant, rel=1e-9)
    assert result.pressure[peak] - reference.pressure > 20.0  # the press compresses the air, Pa


def test_no_contact_means_zero_contact_force(press, reference):
    _, result = press
    free = result.n_contacts == 0
    assert free[0] and free[-1]  # before touching and after the release
    np.testing.assert_array_equal(result.vertex_forces[free], 0.0)
    np.testing.assert_array_equal(result.net_wrench[free], 0.0)
    np.testing.assert_allclose(result.pressure[0], reference.pressure, rtol=1e-9)


def test_contact_force_balances_the_servo_at_equilibrium(press):
    """With the indenter at rest, the force it exerts on the membrane equals the servo force."""
    plan, result = press
    hold = np.flatnonzero(result.phase == 2)[-1]  # end of the hold after pressing in
    assert result.max_speed[hold] < 1e-3
    force = result.net_wrench[hold, :3]
    assert np.linalg.norm(force) > 0.3  # N: a real press
    assert force @ result.indenter_pose[hold, :3, 2] > 0  # along the pressing direction
    np.testing.assert_allclose(force, result.servo_force[hold], atol=0.01 * np.linalg.norm(force))
    # Vertex forces carry the same total.
    np.testing.assert_allclose(result.vertex_forces[hold].sum(0), force, atol=1e-12)


def test_vertex_forces_match_mujoco_constraint_forces(config, reference):
    """The barycentric split of mj_contactForce equals qfrc_constraint on each free vertex's dofs."""
    top = int(np.argmax(reference.vertices[:, 2]))
    _, triangles, _ = config.mesh()
    sim = BubbleSimulation(config, Indenter("box_edge", 0.015),
                           approach_pose(reference.vertices, triangles, top, 0.003))
    sim.inflate(reference)
    for k in range(150):
        sim.step(np.array([0.0, 0.0, 0.008 * min(1.0, (k + 1) / 100), 0.0]))
    mujoco.mj_forward(sim.model, sim.data)
    forces, _, _, count = sim.contact_forces()
    assert count > 2
    constraint = sim.data.qfrc_constraint[sim.free_dofs].reshape(-1, 3)
    scale = np.abs(forces).max()
    np.testing.assert_allclose(forces[sim.free], constraint, atol=1e-6 * scale + 1e-12)


def test_penetration_stays_well_below_deflection(press, reference):
    _, result = press
    deflection = np.linalg.norm(result.vertices - reference.vertices, axis=2).max(axis=1)
    loaded = result.n_contacts > 0
    assert deflection[loaded].max() > 0.004  # m
    assert result.penetration.max() < 0.05 * deflection[loaded].max()


def test_depth_images_reproduce_the_vertices(tmp_path, config, reference, press):
    """Points from the written depth PNG and camera.npz rays land on the simulated vertices."""
    from scipy.ndimage import map_coordinates

    plan, result = press
    rest, triangles, rim = config.mesh()
    camera = BubbleCamera.like_real_sensor(160, 120)
    texcoords = membrane_texcoords(rest, rim)
    texture = pattern_texture(np.random.default_rng(1), size=128, dots=200)
    images = [render_rgbd(camera, x, triangles, texcoords, texture) for x in result.vertices]
    directory = write_recording(tmp_path / "sim-sphere-0", [c for c, _ in images], [d for _, d in images],
                                result, reference, camera, sensor_description(config, camera, rim),
                                {"triangles": triangles, "rim": rim, "texcoords": texcoords}, {"seed": 1})
    recording = open_recording(directory)
    frame = int(np.argmax(np.linalg.norm(result.net_wrench[:, :3], axis=1)))
    points = recording.points(frame, DEPTH_UNIT_M)  # (H, W, 3) camera frame
    vertices = result.vertices[frame] @ camera.rotation.T
    u = camera.fx * vertices[:, 0] / vertices[:, 2] + camera.cx
    v = camera.fy * vertices[:, 1] / vertices[:, 2] + camera.cy
    inside = (u > 1) & (u < camera.width - 2) & (v > 1) & (v < camera.height - 2)
    depth = recording.depth(frame, DEPTH_UNIT_M)
    valid = np.ones(len(u), bool)
    for di in (0, 1):
        for dj in (0, 1):
            valid &= depth[np.clip(np.floor(v).astype(int) + di, 0, camera.height - 1),
                           np.clip(np.floor(u).astype(int) + dj, 0, camera.width - 1)] > 0
    use = inside & valid
    assert use.sum() > 100
    sampled = np.column_stack([map_coordinates(points[..., k], [v[use], u[use]], order=1) for k in range(3)])
    error = np.linalg.norm(sampled - vertices[use], axis=1)
    # 0.05 mm depth quantisation plus bilinear interpolation across a curved, faceted surface.
    assert np.median(error) < 1e-4 and np.percentile(error, 95) < 3e-4

    # The rest of the written recording is consistent with the simulation.
    table = recording.table
    assert tuple(table) == CSV_COLUMNS and len(table["frame"]) == len(result.t)
    np.testing.assert_allclose(table["pressure_hpa"], result.pressure / 100.0, atol=1e-6)
    ft = np.column_stack([table[name] for name in CSV_COLUMNS[9:]])
    np.testing.assert_allclose(ft, result.net_wrench, atol=1e-8)
    colour = recording.color(frame)
    assert colour.dtype == np.uint8 and colour.shape == (120, 160, 3)
    truth = read_ground_truth(directory)
    np.testing.assert_allclose(truth.vertex_forces, result.vertex_forces)
    np.testing.assert_allclose(truth.displacements[0], 0.0, atol=1e-6)
    sensor = json.loads((directory / "sensor.json").read_text())
    np.testing.assert_allclose(np.array(sensor["camera"]["camera_from_mesh"])[:3, :3], camera.rotation)


def test_printed_pattern_moves_with_the_membrane(config, reference, press):
    """A rendered pixel's texture coordinate is the one of the material point it sees."""
    _, result = press
    rest, triangles, rim = config.mesh()
    camera = BubbleCamera.like_real_sensor(160, 120)
    frame = int(np.argmax(np.linalg.norm(result.net_wrench[:, :3], axis=1)))
    depth, triangle, weights = camera.render(result.vertices[frame], triangles)
    hit = triangle >= 0
    texcoords = membrane_texcoords(rest, rim)
    material = np.einsum("pk,pkc->pc", weights[hit], rest[triangles[triangle[hit]]])  # rest-shape point
    uv = np.einsum("pk,pkc->pc", weights[hit], texcoords[triangles[triangle[hit]]])
    low, high = rest[rim, :2].min(0), rest[rim, :2].max(0)
    np.testing.assert_allclose(uv, (material[:, :2] - low) / (high - low), atol=1e-12)
    assert np.all(depth[hit] > 0)


def test_rejects_bad_input():
    with pytest.raises(ValueError, match="poisson"):
        BubbleSimConfig(poisson=0.6)
    with pytest.raises(ValueError, match="solref"):
        BubbleSimConfig(solref=(0.001, 1.0))
    with pytest.raises(ValueError, match="kind"):
        Indenter("cone", 0.01)
    with pytest.raises(ValueError, match="size"):
        Indenter("sphere", float("nan"))
    with pytest.raises(ValueError, match="depth"):
        PressPlan(vertex=0, depth=-0.001)
    with pytest.raises(ValueError, match="steps"):
        PressPlan(vertex=0, steps=(10, 10))
    with pytest.raises(ValueError, match="width"):
        BubbleCamera(width=0, height=120, fx=100, fy=100, cx=80, cy=60, rotation=np.eye(3))
    with pytest.raises(ValueError, match="rotation"):
        BubbleCamera(width=160, height=120, fx=100, fy=100, cx=80, cy=60, rotation=2 * np.eye(3))


def test_reader_rejects_missing_and_corrupt_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="ground_truth.npz"):
        read_ground_truth(tmp_path)
    (tmp_path / "ground_truth.npz").write_bytes(b"not an archive")
    with pytest.raises(ValueError, match="ground_truth.npz"):
        read_ground_truth(tmp_path)
    (tmp_path / "frames.csv").write_text("frame,t_s\n")
    with pytest.raises(RecordingError, match="frames.csv"):
        open_recording(tmp_path)


def test_fem_estimate_with_the_true_parameters_agrees_with_the_simulator(config, reference, press):
    """The linear FEM (independent code, small-strain) recovers the simulated net force.

    Not exact: MuJoCo's membrane is geometrically nonlinear and pre-stressed by the
    inflation, which the linear model around the inflated shape ignores; measured on this
    press the normal force agrees to about 15 %, so the bound is 30 %.
    """
    from fem import BubbleModel

    _, result = press
    _, triangles, rim = config.mesh()
    model = BubbleModel(reference.vertices, triangles, boundary=rim, stiffness=config.stiffness,
                        poisson=config.poisson)
    hold = np.flatnonzero(result.phase == 2)[-1]
    estimate = model.estimate(result.vertices[hold] - reference.vertices,
                              result.pressure[hold] - reference.pressure)
    truth = result.net_wrench[hold, :3]
    cosine = estimate.net_force @ truth / (np.linalg.norm(estimate.net_force) * np.linalg.norm(truth))
    assert cosine > 0.98
    assert np.linalg.norm(estimate.net_force) == pytest.approx(np.linalg.norm(truth), rel=0.3)


def test_simulate_bubble_command_writes_a_recording(tmp_path, capsys):
    import argparse

    from tactile.sim.bubble_commands import add_simulate_bubble_arguments, run_simulate_bubble

    parser = add_simulate_bubble_arguments(argparse.ArgumentParser())
    assert parser.parse_args([]).out == "out/sim-bubble"
    args = parser.parse_args(["--out", str(tmp_path), "--presses", "1", "--indenters", "sphere",
                              "--width", "40", "--height", "30", "--frame-every", "100"])
    assert run_simulate_bubble(args) == 0
    assert "sim-sphere-0" in capsys.readouterr().out
    recording = open_recording(tmp_path / "sim-sphere-0")
    assert recording.n_frames == 8 and recording.color(0).shape == (30, 40, 3)
    assert (tmp_path / "sim-bubble.json").is_file()
    with pytest.raises(ValueError, match="presses"):
        run_simulate_bubble(parser.parse_args(["--out", str(tmp_path), "--presses", "0"]))


def test_shipped_recordings_are_consistent():
    """Every shipped press reads back, starts and ends without contact, and balances at rest."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "data" / "recordings"
    directories = sorted(root.glob("sim-*"))
    kinds = {d.name.rsplit("-", 1)[0] for d in directories}
    assert kinds == {f"sim-{kind}" for kind in ("sphere", "cylinder", "box_edge", "plate", "irregular")}
    for directory in directories:
        recording, truth = open_recording(directory), read_ground_truth(directory)
        assert recording.n_frames == len(truth.t_s)
        np.testing.assert_array_equal(truth.net_wrench[[0, -1]], 0.0)
        rest = (truth.phase == 2) & (truth.max_speed < 0.01) & (truth.n_contacts > 0)  # m/s
        assert rest.any(), directory.name
        force = truth.net_wrench[rest, :3]
        np.testing.assert_allclose(force, truth.servo_force[rest], atol=0.02 * np.abs(force).max())
        assert truth.penetration_m.max() < 0.1 * np.abs(truth.displacements).max()
