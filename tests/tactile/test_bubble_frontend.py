"""The soft-bubble front end: flow + lifting on synthetic images, fill, simulator recordings, bad input."""

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import LinearNDInterpolator
from scipy.spatial import ConvexHull, Delaunay

cv2 = pytest.importorskip("cv2")

from fem import BubbleModel, elliptic_dome  # noqa: E402
from tactile.bubble import (BubbleSensor, RecordingError, SensorDescription, SensorDescriptionError,  # noqa: E402
                            load_sensor, open_recording)
from tactile.bubble.flow import DenseFlow, FlowConfig  # noqa: E402
from tactile.bubble.lifting import LiftConfig, Observation, VertexTracker, ZeroForceFill  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SIM_SENSOR = ROOT / "data" / "sensors" / "sim-bubble.json"
SIM_RECORDING = ROOT / "data" / "recordings" / "sim-sphere-0"
W, H, F = 160, 120, 200.0  # px, px, px focal length of the synthetic camera
Z0 = 0.08  # m, depth of the synthetic plane


def texture(rng, shape=(H, W)):
    """A blurred random pattern with enough contrast for the flow, (H, W, 3) uint8."""
    noise = cv2.GaussianBlur(rng.random(shape).astype(np.float32), (0, 0), 1.5)
    gray = cv2.normalize(noise, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)


def camera_rays():
    u, v = np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float))
    return (u - (W - 1) / 2) / F, (v - (H - 1) / 2) / F


def plane_tracker(depth, config=LiftConfig()):
    """Vertices on the plane z = Z0 seen by the camera (mesh frame = camera frame)."""
    xs, ys = np.meshgrid(np.linspace(-0.025, 0.025, 9), np.linspace(-0.017, 0.017, 7))
    vertices = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, Z0)])
    triangles = Delaunay(vertices[:, :2]).simplices
    rim = ConvexHull(vertices[:, :2]).vertices
    ray_x, ray_y = camera_rays()
    pinhole = np.array([F, F, (W - 1) / 2, (H - 1) / 2])
    return VertexTracker(vertices, triangles, rim, depth, ray_x, ray_y, pinhole, np.eye(4), config), rim


@pytest.mark.parametrize("holes", [False, True])
def test_recovers_a_known_in_plane_displacement(holes):
    rng = np.random.default_rng(0)
    reference = texture(rng)
    shift = np.array([3.0, -2.0])  # px: the membrane slides by shift * Z0 / F in the plane
    moved = cv2.warpAffine(reference, np.array([[1, 0, shift[0]], [0, 1, shift[1]]]), (W, H),
                           flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    depth = np.full((H, W), Z0)
    current = depth.copy()
    if holes:
        # 25 % of 4x4 blocks without depth, and speckle 3 cm off the surface: the window
        # median must ignore both.
        blocks = rng.random((H // 4, W // 4)) < 0.25
        current[np.kron(blocks, np.ones((4, 4), dtype=bool))] = 0.0
        speckle = rng.random((H, W)) < 0.05
        current[speckle] = Z0 + 0.03
    tracker, rim = plane_tracker(depth)
    flow = DenseFlow(reference, FlowConfig(scale=1.0, preset="medium"))
    observation = tracker.observe(flow.sample(flow(moved), tracker.pixels), current)
    expected = np.array([shift[0] * Z0 / F, shift[1] * Z0 / F, 0.0])  # (1.2, -0.8, 0) mm
    seen = observation.observed
    assert seen.sum() >= 0.8 * (len(tracker.pixels) - len(rim))
    error = np.linalg.norm(observation.displacements[seen] - expected, axis=1)
    # DIS is accurate to ~0.1 px on a clean pattern: 0.1 px * Z0 / F = 0.04 mm.
    assert np.median(error) < 0.05e-3 and error.max() < 0.15e-3


def test_full_resolution_flow_reads_a_small_contact_at_its_size():
    """A 2 px slide of a patch 6 px across (a sphere's contact on the 160 x 120 simulated images):
    the medium preset stops at half resolution and reads it at about half its size; refined down
    to the image's own pixels the flow reads most of it."""
    rng = np.random.default_rng(3)
    reference = texture(rng)
    u, v = np.meshgrid(np.arange(W, dtype=np.float32), np.arange(H, dtype=np.float32))
    slide = 2.0 * np.exp(-((u - W / 2) ** 2 + (v - H / 2) ** 2) / (2 * 6.0 ** 2))  # px along x
    moved = cv2.remap(reference, u - slide, v, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    inside = slide > 1.0
    pixels = np.column_stack([u[inside], v[inside]])

    def gain(config):
        flow = DenseFlow(reference, config)
        read = flow.sample(flow(moved), pixels)[:, 0]
        return float(read @ slide[inside] / (slide[inside] @ slide[inside]))

    preset, full = gain(FlowConfig(scale=1.0)), gain(FlowConfig(scale=1.0, full_resolution=True))
    assert preset < 0.65
    assert full > 0.8 and full > preset + 0.2


def test_flow_settings_of_older_files_still_load():
    from tactile.bubble import FrontEndConfig

    config = FrontEndConfig.from_dict({"flow": {"scale": 1.0, "preset": "medium", "warm_start": True}})
    assert config.flow.full_resolution is False
    with pytest.raises(ValueError, match="front_end.flow: flow full_resolution: expected true or false, got 'yes'"):
        FrontEndConfig.from_dict({"flow": {"full_resolution": "yes"}})


def test_nan_median_is_numpys_to_the_bit():
    """`nan_median` (the depth windows' and the neighbour test's median) against np.nanmedian: the
    same bits on slices of every valid count from none to all, odd and even, along either axis."""
    import warnings

    from tactile.bubble.lifting import nan_median

    rng = np.random.default_rng(3)
    for shape, axis in (((400, 49), 1), ((390, 7, 3), 1), ((6, 50), 0)):
        values = rng.normal(0.07, 0.01, shape)
        rate = rng.random(np.delete(shape, axis))  # each slice's share of holes
        rate.flat[0] = 1.0  # one slice without a number
        holes = rng.random(shape) < np.expand_dims(rate, axis)
        values[holes] = np.nan
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            expected = np.nanmedian(values, axis=axis)
        counts = np.count_nonzero(~holes, axis=axis)
        assert counts.min() == 0 and (counts % 2 == 0).any() and (counts % 2 == 1).any()
        np.testing.assert_array_equal(nan_median(values, axis), expected)


def test_outlier_vertex_is_rejected():
    rng = np.random.default_rng(1)
    reference = texture(rng)
    depth = np.full((H, W), Z0)
    tracker, _ = plane_tracker(depth)
    pixel_flow = np.zeros((len(tracker.pixels), 2))
    victim = int(np.flatnonzero(tracker.visible)[10])
    pixel_flow[victim] = [25.0, 0.0]  # a wild flow vector: 10 mm sideways
    observation = tracker.observe(pixel_flow, depth)
    assert not observation.observed[victim]
    assert observation.observed.sum() == tracker.visible.sum() - 1
    assert reference.shape == (H, W, 3)


def test_zero_force_fill_leaves_hidden_vertices_unloaded():
    rng = np.random.default_rng(2)
    vertices, triangles, rim = elliptic_dome(n_vertices=150, rim_z=0.054, centre=(0.04, 0.0), height=0.03)
    model = BubbleModel(vertices, triangles, rim, stiffness=900.0, poisson=0.45)
    forces = np.zeros_like(vertices)
    forces[model.interior] = rng.normal(0.0, 0.02, (model.interior.sum(), 3))
    delta_p = 250.0
    truth = model.displacements_under(forces, delta_p)
    hidden = model.interior & (rng.random(len(vertices)) < 0.3)
    observed = Observation(np.where(hidden[:, None], 0.0, truth), model.interior & ~hidden)
    filled = ZeroForceFill(model.K, model.rim)(observed, model.pressure_load(delta_p))
    estimate = model.estimate(filled, delta_p)
    np.testing.assert_allclose(estimate.forces[hidden], 0.0, atol=1e-10)
    np.testing.assert_allclose(filled[~hidden], truth[~hidden], atol=1e-15)


@pytest.mark.skipif(not (SIM_RECORDING / "ground_truth.npz").is_file() or not SIM_SENSOR.is_file(),
                    reason="the shipped simulated recordings (data/recordings/sim-*) are not in this checkout")
@pytest.mark.parametrize("full_resolution, bound", [(False, 0.10), (True, 0.065)])
def test_front_end_recovers_simulated_displacements(full_resolution, bound):
    from tactile.sim.bubble_recording import read_ground_truth

    description = load_sensor(SIM_SENSOR)
    recording = open_recording(SIM_RECORDING)
    truth = read_ground_truth(SIM_RECORDING)
    from tactile.bubble import FrontEndConfig

    sensor = BubbleSensor.from_recording(recording, description, reference_frames=(0,),
                                         config=FrontEndConfig(flow=FlowConfig(scale=1.0,
                                                                               full_resolution=full_resolution)))
    # The ground truth's displacements interpolated at the fitted mesh's vertices.
    reference = truth.reference_vertices
    peak = int(np.argmax(np.abs(truth.displacements).max(axis=(1, 2))))
    observation = None
    for row in range(peak + 1):
        frame = recording.frames[row]
        observation = sensor.observe(recording.color(frame), recording.depth(frame, description.depth_unit_m))
    interpolate = LinearNDInterpolator(reference[:, :2], truth.displacements[peak])
    expected = interpolate(sensor.model.vertices[:, :2])
    seen = observation.observed & np.all(np.isfinite(expected), axis=1)
    error = np.linalg.norm(observation.displacements[seen] - expected[seen], axis=1)
    scale = np.linalg.norm(expected[seen], axis=1).max()
    assert seen.sum() > 0.5 * sensor.model.interior.sum()
    assert scale > 1e-3  # the press moves the membrane by millimetres
    # Measured on sim-sphere-0 at 160x120 px: RMS error 0.34 mm at a 5.9 mm peak (5.8 %) with the
    # preset's half-resolution flow, 0.29 mm (5.0 %) refined to full resolution; the bounds leave
    # room for the interpolation of the simulator's mesh onto the fitted one.
    assert np.sqrt(np.mean(error**2)) < bound * scale, (np.sqrt(np.mean(error**2)), scale)


@pytest.mark.skipif(not (SIM_RECORDING / "ground_truth.npz").is_file() or not SIM_SENSOR.is_file(),
                    reason="the shipped simulated recordings (data/recordings/sim-*) are not in this checkout")
def test_the_equilibrium_reference_is_the_inflation_of_a_fitted_stress_free_dome():
    # The simulator inflated a 40 mm dome of bulge 0.75 at 1500 Pa. Fitted through its inflation at 950 N/m
    # (where the depth prefers it), the stress-free dome lands 0.15 mm from the simulator's and its
    # inflation 0.16 mm from the true surface, where the plain dome fit is 0.76 mm off (measured).
    from tactile.bubble import FrontEndConfig
    from tactile.sim.bubble_recording import read_ground_truth

    description, recording = load_sensor(SIM_SENSOR), open_recording(SIM_RECORDING)
    truth = read_ground_truth(SIM_RECORDING)
    surface = LinearNDInterpolator(truth.reference_vertices[:, :2], truth.reference_vertices[:, 2])
    lift = LiftConfig(equilibrium_reference=True, rest_stiffness_n_per_m=950.0, rest_poisson=0.45)
    model = BubbleSensor.from_recording(recording, description, (0,), config=FrontEndConfig(lift=lift),
                                        membrane="nonlinear", stiffness=950.0, poisson=0.45).model
    plain = BubbleSensor.from_recording(recording, description, (0,)).model

    def surface_rms(vertices):
        error = vertices[:, 2] - surface(vertices[:, :2])
        kept = model.interior & np.isfinite(error)
        return np.sqrt(np.mean(error[kept] ** 2))

    assert surface_rms(model.vertices) < 0.25e-3 and surface_rms(plain.vertices) > 0.6e-3
    assert np.sqrt(np.mean(np.sum((model.rest_vertices - truth.rest_vertices) ** 2, axis=1))) < 0.3e-3
    assert model.reference_gauge == pytest.approx(1500.0)
    pressure_force = model.reference_gauge * model.vertex_areas[model.interior].max()
    assert np.abs(model.nonlinear.reference_forces[model.interior]).max() < 1e-6 * pressure_force  # an equilibrium
    np.testing.assert_array_equal(model.vertices[model.rim], plain.vertices[model.rim])


@pytest.mark.skipif(not (SIM_RECORDING / "ground_truth.npz").is_file() or not SIM_SENSOR.is_file(),
                    reason="the shipped simulated recordings (data/recordings/sim-*) are not in this checkout")
def test_the_reference_depth_prefers_the_simulators_stiffness_and_bad_settings_are_named():
    from tactile.bubble import FrontEndConfig
    from tactile.bubble.mesh_fit import median_depth, preferred_rest_stiffness, reference_surface

    description, recording = load_sensor(SIM_SENSOR), open_recording(SIM_RECORDING)
    depth = median_depth([recording.depth(recording.frames[0], description.depth_unit_m)])
    points, dome = reference_surface(description, depth, recording.ray_x, recording.ray_y)
    # The simulator's E*t is 780 N/m; the depth misfit is 0.40, 0.10 and 0.44 mm at these (measured).
    chosen, misfits = preferred_rest_stiffness(description, points, dome, 1500.0, 0.45, grid=(400.0, 950.0, 3000.0))
    assert chosen == 950.0 and min(misfits[400.0], misfits[3000.0]) > 2 * misfits[950.0], misfits
    unchosen = FrontEndConfig(lift=LiftConfig(equilibrium_reference=True))
    with pytest.raises(ValueError, match="rest_stiffness_n_per_m"):
        BubbleSensor.from_recording(recording, description, (0,), config=unchosen)
    deflated = FrontEndConfig(lift=LiftConfig(equilibrium_reference=True, rest_stiffness_n_per_m=950.0,
                                              ambient_pressure_pa=1.9e5))
    with pytest.raises(ValueError, match="gauge"):
        BubbleSensor.from_recording(recording, description, (0,), config=deflated)
    for bad in ({"equilibrium_reference": "yes"}, {"rest_poisson": 0.7}, {"ambient_pressure_pa": -1.0},
                {"rest_stiffness_n_per_m": -5.0}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            LiftConfig(**bad)


# Bad input: a tiny synthetic recording in the punyo-press layout.

def description_dict(width=W, height=H):
    return {"format_version": 1, "name": "tiny", "sensor": "bubble",
            "camera": {"width": width, "height": height, "pinhole_fx_fy_cx_cy": [F, F, (W - 1) / 2, (H - 1) / 2],
                       "camera_from_mesh": np.eye(4).tolist(), "depth_unit_m": 1e-4},
            "rim": {"plane_z_m": 0.05, "centre_xy_m": [0.0, 0.0], "semi_axes_m": [0.02, 0.015]},
            "mesh": {"n_vertices": 100, "height": 0.02, "bulge": 0.75},
            "pressure": {"column": "pressure_hpa", "to_pa": 100.0, "absolute": True}}


def write_tiny_recording(directory: Path, n_frames=3, pressure_hpa=1013.0):
    rng = np.random.default_rng(3)
    (directory / "frames").mkdir(parents=True)
    ray_x, ray_y = camera_rays()
    np.savez(directory / "camera.npz", ray_x=ray_x, ray_y=ray_y)
    with open(directory / "frames.csv", "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["frame", "t_s", "pressure_hpa"])
        for k in range(n_frames):
            writer.writerow([k, k / 30, pressure_hpa])
            cv2.imwrite(str(directory / "frames" / f"color_{k:03d}.png"), texture(rng))
            cv2.imwrite(str(directory / "frames" / f"depth_{k:03d}.png"), np.full((H, W), 600, np.uint16))
    return directory


def test_missing_frame_is_named(tmp_path):
    directory = write_tiny_recording(tmp_path / "rec")
    (directory / "frames" / "color_001.png").unlink()
    with pytest.raises(RecordingError, match="color_001.png"):
        open_recording(directory)


def test_corrupt_and_mismatched_frames_are_named(tmp_path):
    directory = write_tiny_recording(tmp_path / "rec")
    (directory / "frames" / "color_002.png").write_bytes(b"not a png")
    cv2.imwrite(str(directory / "frames" / "depth_001.png"), np.zeros((60, 80), np.uint16))
    recording = open_recording(directory)
    with pytest.raises(RecordingError, match="color_002.png: corrupt"):
        recording.color(2)
    with pytest.raises(RecordingError, match="depth_001.png: expected 160x120"):
        recording.depth(1, 1e-4)


def test_pressure_in_the_wrong_unit_is_rejected(tmp_path):
    recording = open_recording(write_tiny_recording(tmp_path / "rec", pressure_hpa=101300.0))  # Pa, not hPa
    description = SensorDescription.from_dict(description_dict(), source="tiny.json")
    with pytest.raises(SensorDescriptionError, match="frames.csv column 'pressure_hpa'.*wrong unit"):
        recording.check_fits(description)


def test_description_that_does_not_fit_is_rejected(tmp_path):
    recording = open_recording(write_tiny_recording(tmp_path / "rec"))
    wrong_size = SensorDescription.from_dict(description_dict(width=640, height=480), source="big.json")
    with pytest.raises(SensorDescriptionError, match="big.json: describes 640x480"):
        recording.check_fits(wrong_size)
    far_rim = description_dict()
    far_rim["rim"]["centre_xy_m"] = [1.0, 1.0]  # the rim nowhere near what the camera sees
    with pytest.raises(SensorDescriptionError, match="lie over the described rim; does camera.depth_unit_m"):
        BubbleSensor.from_recording(recording, SensorDescription.from_dict(far_rim, source="far.json"))
    broken = tmp_path / "broken.json"
    broken.write_text(json.dumps({"format_version": 1, "camera": {}}))
    with pytest.raises(SensorDescriptionError, match="broken.json: rim: missing"):
        load_sensor(broken)


def test_nan_depth_and_bad_images_are_rejected_by_the_sensor(tmp_path):
    rng = np.random.default_rng(4)
    description = SensorDescription.from_dict(description_dict(), source="tiny.json")
    ray_x, ray_y = camera_rays()
    # A flat membrane 6 cm away cannot be the described dome, but one at the dome's height fits.
    depth = np.full((H, W), 0.07)
    sensor = BubbleSensor.from_reference(description, [texture(rng)], [depth], [101300.0], ray_x, ray_y)
    bad = depth.copy()
    bad[5, 5] = np.nan
    with pytest.raises(ValueError, match="depth: contains NaN"):
        sensor.read(texture(rng), bad, 101300.0)
    with pytest.raises(ValueError, match="color: expected a 160x120"):
        sensor.read(texture(rng)[:60], depth, 101300.0)
    with pytest.raises(ValueError, match="pressure_pa.*wrong unit"):
        sensor.read(texture(rng), depth, 1013.0)  # hPa given where Pa is expected
    reading = sensor.read(texture(rng), depth, 101300.0, timestamp=0.5)
    assert reading.sensor == "bubble" and reading.timestamp == 0.5 and reading.wrench.shape == (6,)


def test_estimate_command_writes_nothing_on_a_corrupt_frame(tmp_path):
    from calibration.bubble import Calibration, CalibrationConfig
    from calibration.commands import add_estimate_arguments, run_estimate
    import argparse

    directory = write_tiny_recording(tmp_path / "rec")
    (directory / "frames" / "depth_002.png").write_bytes(b"garbage")
    sensor_path = tmp_path / "tiny.json"
    sensor_path.write_text(json.dumps(description_dict()))
    calibration_path = Calibration(sensor="tiny", stiffness=800.0, poisson=0.5, sparsity=0.0, mount=None,
                                   mount_fitted=False, config=CalibrationConfig(), front_end={}, data=[]
                                   ).save(tmp_path / "cal.json")
    parser = argparse.ArgumentParser()
    add_estimate_arguments(parser)
    out = tmp_path / "out"
    args = parser.parse_args([str(directory), "--sensor", str(sensor_path), "--calibration",
                              str(calibration_path), "--out", str(out)])
    with pytest.raises(RecordingError, match="depth_002.png"):
        run_estimate(args)
    assert not out.exists()
    shutil.rmtree(directory)


def test_reference_pressures_are_checked_in_pa_once(tmp_path):
    """`from_reference` takes absolute Pa and checks them as such: hPa values are refused by name,
    and the reference pressure is the Pa values' mean, untouched by a unit round trip."""
    rng = np.random.default_rng(5)
    description = SensorDescription.from_dict(description_dict(), source="tiny.json")
    ray_x, ray_y = camera_rays()
    depth = np.full((H, W), 0.07)
    with pytest.raises(SensorDescriptionError, match="pressures_pa: absolute pressure 1013 Pa"):
        BubbleSensor.from_reference(description, [texture(rng)], [depth], [1013.0], ray_x, ray_y)
    sensor = BubbleSensor.from_reference(description, [texture(rng)] * 2, [depth] * 2, [101300.0, 101301.0],
                                         ray_x, ray_y)
    assert sensor.reference_pressure_pa == 101300.5
    assert sensor.delta_p(101310.5) == 10.0


def test_front_end_config_is_validated():
    from tactile.bubble import FrontEndConfig

    for bad in (-1.0, float("nan"), "2000"):
        with pytest.raises(ValueError, match="contact_threshold_pa"):
            FrontEndConfig(contact_threshold_pa=bad)
    with pytest.raises(ValueError, match="flow: expected a FlowConfig"):
        FrontEndConfig(flow={"scale": 0.5})
    for bad in ("newton", None, ["admm"]):
        with pytest.raises(ValueError, match="solve_method: expected one of"):
            FrontEndConfig(solve_method=bad)
        with pytest.raises(ValueError, match="c.json: front_end.solve_method: expected one of"):
            FrontEndConfig.from_dict({"solve_method": bad}, "c.json")
    for bad in ("ring", True, ""):
        with pytest.raises(ValueError, match="refit: expected null or one of"):
            FrontEndConfig(refit=bad)
        with pytest.raises(ValueError, match="c.json: front_end.refit: expected null or one of"):
            FrontEndConfig.from_dict({"refit": bad}, "c.json")
    config = FrontEndConfig(flow=FlowConfig(scale=1.0), contact_threshold_pa=500.0, solve_method="active-set",
                            refit="support")
    assert FrontEndConfig.from_dict(config.to_dict()) == config
    assert FrontEndConfig.from_dict({}) == FrontEndConfig()


def test_a_nonlinear_calibration_builds_a_nonlinear_sensor(tmp_path):
    """The sensor takes its membrane model from the calibration file, as it takes E*t."""
    from calibration.bubble import Calibration, CalibrationConfig

    rng = np.random.default_rng(6)
    description = SensorDescription.from_dict(description_dict(), source="tiny.json")
    ray_x, ray_y = camera_rays()
    depth = np.full((H, W), 0.07)
    calibration = Calibration.load(Calibration(sensor="tiny", stiffness=900.0, poisson=0.45, sparsity=0.0, mount=None,
                                               mount_fitted=False, config=CalibrationConfig(membrane="nonlinear"),
                                               front_end={}, data=[], membrane="nonlinear").save(tmp_path / "c.json"))
    sensor = BubbleSensor.from_reference(description, [texture(rng)], [depth], [101300.0], ray_x, ray_y,
                                         **calibration.sensor_parameters())
    assert (sensor.model.membrane, sensor.model.stiffness, sensor.model.poisson) == ("nonlinear", 900.0, 0.45)
    assert sensor.with_parameters(stiffness=1000.0).model.membrane == "nonlinear"
    assert sensor.read(texture(rng), depth, 101300.0).wrench.shape == (6,)
    with pytest.raises(ValueError, match="membrane: expected one of"):
        BubbleSensor.from_reference(description, [texture(rng)], [depth], [101300.0], ray_x, ray_y,
                                    membrane="quadratic")


def test_force_scaled_sparsity_follows_the_previous_force():
    """lambda = calibrated lambda x |F_prev| / reference force, clipped to [floor, 1]; the full
    lambda on a stream's first frame, after a reset and without a reference force; `process`
    solves with it."""
    from fem.estimate import Estimate
    from tactile.bubble.sensor import SPARSITY_SHARE_FLOOR

    rng = np.random.default_rng(7)
    description = SensorDescription.from_dict(description_dict(), source="tiny.json")
    ray_x, ray_y = camera_rays()
    depth = np.full((H, W), 0.07)
    reference = texture(rng)
    scaled = BubbleSensor.from_reference(description, [reference], [depth], [101300.0], ray_x, ray_y,
                                         sparsity=2e-5, reference_force_n=2.0)
    fixed = BubbleSensor.from_reference(description, [texture(rng)], [depth], [101300.0], ray_x, ray_y,
                                        sparsity=2e-5)

    def after(sensor, net_force):
        forces = np.zeros((sensor.model.n_vertices, 3))
        forces[np.flatnonzero(sensor.model.interior)[0]] = net_force
        return sensor.sparsity_after(Estimate(sensor.model, forces, np.zeros_like(forces), 0.0))

    assert scaled.sparsity_after(None) == 2e-5
    assert after(scaled, (0.0, 0.6, -0.8)) == pytest.approx(1e-5)  # |F| = 1 N, half the reference
    assert after(scaled, (0.0, 0.0, -5.0)) == 2e-5
    assert after(scaled, (0.0, 0.0, 0.0)) == pytest.approx(SPARSITY_SHARE_FLOOR * 2e-5)
    assert after(fixed, (0.0, 0.6, -0.8)) == 2e-5
    assert scaled.with_parameters(stiffness=1000.0).reference_force_n == 2.0
    first = scaled.process(reference, depth, 101300.0).estimate  # no contact: |F| = 0 N
    second = scaled.process(reference, depth, 101300.0).estimate
    assert first.sparsity == 2e-5
    assert second.sparsity == pytest.approx(SPARSITY_SHARE_FLOOR * 2e-5)
    scaled.reset()
    assert scaled.process(reference, depth, 101300.0).estimate.sparsity == 2e-5
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="reference_force_n: expected a force > 0 N"):
            BubbleSensor.from_reference(description, [texture(rng)], [depth], [101300.0], ray_x, ray_y,
                                        reference_force_n=bad)
