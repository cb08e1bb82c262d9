"""PointNet++ segmenter (policy.networks.pointnet2): sampling, grouping and interpolation against
brute-force references, the symmetries of the network (point order, translation), empty slots
that cannot leak, batch-independent outputs, and a small segmentation it must learn."""

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from policy.networks.pointnet2 import (  # noqa: E402
    PointNet2Config, PointNet2Segmenter, ball_query, farthest_point_sample, squared_distances,
    three_nn_interpolate)

# A config small enough for a few hundred training steps in seconds on one thread.
TINY = PointNet2Config(centroids=(64, 16), radii=(0.2, 0.5), neighbours=(16, 16),
                       widths=((16, 16, 32), (32, 32, 64)), fp_widths=((32, 32), (32, 32)), head=(16,))


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def reference_fps(xyz, count, real):
    """Farthest-point sampling written out in numpy: (N, 3) float64, (N,) bool -> list of indices."""
    candidates = np.flatnonzero(real)
    picks = [int(candidates[0])]
    nearest = np.where(real, np.inf, -1.0)
    while len(picks) < min(count, len(candidates)):
        nearest = np.where(real, np.minimum(nearest, ((xyz - xyz[picks[-1]]) ** 2).sum(axis=1)), -1.0)
        picks.append(int(np.argmax(nearest)))
    return [picks[j % len(picks)] for j in range(count)]


def reference_ball(xyz, centre, radius, count, real):
    """The `count` nearest real points within `radius` of `centre`, padded with the nearest real point."""
    distance = np.linalg.norm(xyz - centre, axis=1)
    order = [int(i) for i in np.lexsort((np.arange(len(xyz)), distance)) if real[i]]
    inside = [i for i in order if distance[i] <= radius][:count]
    return inside + [order[0]] * (count - len(inside))


def covering_radius(xyz, picks):
    """Largest distance from a point of the cloud to its nearest pick."""
    return np.linalg.norm(xyz[:, None] - xyz[picks][None], axis=2).min(axis=1).max()


def random_masks(rng, batch, n, real_counts):
    masks = np.zeros((batch, n), bool)
    for b, k in enumerate(real_counts):
        masks[b, rng.choice(n, k, replace=False)] = True
    return masks


# The three loops: one cloud over its distance table; a batch over its tables; a batch, one row per pick.
@pytest.mark.parametrize("batch, n, count", [(1, 300, 50), (3, 60, 24), (4, 600, 64)])
def test_farthest_point_sample_matches_brute_force(batch, n, count):
    rng = np.random.default_rng(1)
    xyz = rng.uniform(-1, 1, (batch, n, 3))
    masks = random_masks(rng, batch, n, [n // 2, n, 10, n - 1][:batch])  # 10 real points < count: repeats
    got = farthest_point_sample(torch.tensor(xyz), count, torch.tensor(masks)).numpy()
    for b in range(batch):
        assert got[b].tolist() == reference_fps(xyz[b], count, masks[b])
    unmasked = farthest_point_sample(torch.tensor(xyz), count).numpy()
    for b in range(batch):
        assert unmasked[b].tolist() == reference_fps(xyz[b], count, np.ones(n, bool))


def test_farthest_point_sample_never_picks_empty_slots():
    rng = np.random.default_rng(2)
    xyz = rng.uniform(-1, 1, (2, 200, 3)).astype(np.float32)
    masks = random_masks(rng, 2, 200, [150, 40])
    xyz[0][~masks[0]] = 100.0  # far away: an unmasked sample would take them first
    xyz[1][~masks[1]] = np.nan
    picks = farthest_point_sample(torch.tensor(xyz), 64, torch.tensor(masks)).numpy()
    assert all(masks[b, picks[b]].all() for b in range(2))
    assert len(set(picks[1])) == 40  # the 40 real points of cloud 1, each taken before any repeat
    assert picks[0][0] == np.flatnonzero(masks[0])[0]


def test_farthest_point_sample_covers_better_than_random_subsets():
    # FPS is a 2-approximation of the best covering; a random subset is no better than the best,
    # and on a uniform cloud typically far worse, so every random subset must cover worse.
    rng = np.random.default_rng(3)
    xyz = rng.uniform(-1, 1, (500, 3))
    picks = farthest_point_sample(torch.tensor(xyz[None]), 32)[0].numpy()
    assert len(set(picks)) == 32
    fps_radius = covering_radius(xyz, picks)
    random_radii = [covering_radius(xyz, rng.choice(500, 32, replace=False)) for _ in range(20)]
    assert fps_radius < min(random_radii)
    # The greedy invariant: the covering radius of the first k picks is pick k+1's distance to them.
    for k in (4, 16, 31):
        assert covering_radius(xyz, picks[:k]) == pytest.approx(
            np.linalg.norm(xyz[picks[:k]] - xyz[picks[k]], axis=1).min(), rel=1e-12)


def test_farthest_point_sample_is_the_same_for_one_cloud_and_a_batch():
    # One 1000-point cloud alone uses the distance table; two of them in a batch, one row per pick.
    xyz = torch.rand(2, 1000, 3, generator=torch.Generator().manual_seed(4))
    batched = farthest_point_sample(xyz, 200)
    for b in range(2):
        assert torch.equal(batched[b], farthest_point_sample(xyz[b:b + 1], 200)[0])


def test_squared_distances_are_exact_and_independent_of_the_batch():
    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(2, 40, 3)), rng.normal(size=(2, 70, 3))
    table = squared_distances(torch.tensor(a), torch.tensor(b)).numpy()
    np.testing.assert_allclose(table, ((a[:, :, None] - b[:, None]) ** 2).sum(axis=3), rtol=1e-14)
    row = squared_distances(torch.tensor(a[1:, 7:8]), torch.tensor(b[1:]))
    assert torch.equal(row[0, 0], torch.tensor(table[1, 7]))  # the one-row form adds in the same order


@pytest.mark.parametrize("radius", [0.15, 0.9])  # sparse balls (sorted pairs); crowded balls (top-k)
def test_ball_query_matches_brute_force(radius):
    rng = np.random.default_rng(6)
    xyz = rng.uniform(-1, 1, (3, 300, 3))
    masks = random_masks(rng, 3, 300, [300, 200, 120])
    centres = np.concatenate([xyz[:, :40], rng.uniform(-1.5, 1.5, (3, 20, 3))], axis=1)  # some balls empty
    got = ball_query(torch.tensor(xyz), torch.tensor(centres), radius, 12, torch.tensor(masks)).numpy()
    for b in range(3):
        for m in range(60):
            assert got[b, m].tolist() == reference_ball(xyz[b], centres[b, m], radius, 12, masks[b])
    assert all(masks[b, got[b]].all() for b in range(3))


def test_ball_query_never_groups_empty_slots_on_top_of_a_centroid():
    rng = np.random.default_rng(7)
    xyz = rng.uniform(-1, 1, (1, 100, 3))
    mask = np.ones((1, 100), bool)
    mask[0, 50:] = False
    xyz[0, 50:] = xyz[0, :50]  # each empty slot sits exactly on a real point
    groups = ball_query(torch.tensor(xyz), torch.tensor(xyz[:, :50]), 0.3, 8, torch.tensor(mask)).numpy()
    assert (groups < 50).all()
    assert (groups[0, :, 0] == np.arange(50)).all()  # each centroid is its own nearest point


def test_three_nn_interpolate_reproduces_fields():
    rng = np.random.default_rng(8)
    src = rng.uniform(-1, 1, (2, 50, 3))
    slope, offset = rng.normal(size=(3, 4)), rng.normal(size=4)
    linear = src @ slope + offset  # (2, 50, 4)
    dst = np.concatenate([src[:, ::5], rng.uniform(-1, 1, (2, 30, 3))], axis=1)  # first 10 on src points
    got = three_nn_interpolate(torch.tensor(dst), torch.tensor(src), torch.tensor(linear)).numpy()
    np.testing.assert_allclose(got[:, :10], linear[:, ::5], rtol=0, atol=1e-9)
    # Elsewhere: inverse-distance weights over the three nearest, written out.
    for b in range(2):
        for i in range(10, 40):
            distance = np.linalg.norm(src[b] - dst[b, i], axis=1)
            nearest = np.argsort(distance)[:3]
            weights = 1 / distance[nearest]
            np.testing.assert_allclose(got[b, i], weights @ linear[b, nearest] / weights.sum(), rtol=1e-10)
    constant = np.broadcast_to(offset, (2, 50, 4))
    kept = three_nn_interpolate(torch.tensor(dst), torch.tensor(src), torch.tensor(constant.copy())).numpy()
    np.testing.assert_allclose(kept, np.broadcast_to(offset, kept.shape), rtol=1e-13)  # weights sum to 1


def clouds(seed, batch=1, n=640, in_features=0):
    generator = torch.Generator().manual_seed(seed)
    xyz = torch.rand(batch, n, 3, generator=generator) * 2 - 1
    features = torch.randn(batch, n, in_features, generator=generator) if in_features else None
    return xyz, features


def segmenter(in_features=0, config=None, seed=0):
    torch.manual_seed(seed)
    return PointNet2Segmenter(in_features, config or PointNet2Config()).eval()


def test_segmenter_is_permutation_equivariant_with_the_first_point_held():
    # Sampling starts at the first real point, so that point must stay first; any order of the
    # others permutes the logits the same way (ball groups are the nearest points, not the first).
    model = segmenter(2)
    xyz, features = clouds(9, in_features=2)
    others = 1 + torch.randperm(639, generator=torch.Generator().manual_seed(1))
    order = torch.cat([torch.zeros(1, dtype=torch.long), others])
    with torch.no_grad():
        logits = model(xyz, features)
        permuted = model(xyz[:, order], features[:, order])
    torch.testing.assert_close(permuted, logits[:, order], rtol=0, atol=1e-5)
    assert logits.std() > 1e-2  # the outputs do differ from point to point


def test_segmenter_is_translation_invariant():
    # Only relative positions enter the network (and a shifted cloud has the same FPS and balls).
    model = segmenter().double()
    xyz, _ = clouds(10)
    xyz = xyz.double()
    with torch.no_grad():
        torch.testing.assert_close(model(xyz + torch.tensor([0.7, -2.0, 5.0], dtype=torch.float64)), model(xyz),
                                   rtol=0, atol=1e-9)


def padded(xyz, features, real, n, seed):
    """The cloud's points scattered over n slots (its first point first); the rest garbage."""
    generator = torch.Generator().manual_seed(seed)
    slots = torch.cat([torch.zeros(1, dtype=torch.long), 1 + torch.randperm(n - 1, generator=generator)[:real - 1]])
    mask = torch.zeros(1, n, dtype=torch.bool)
    mask[0, slots] = True
    slots = mask[0].nonzero().flatten()  # in slot order, so the real points keep their order
    big_xyz = torch.full((1, n, 3), float("nan"))
    big_xyz[0, slots] = xyz[0]
    big_features = torch.full((1, n, features.shape[-1]), float("nan"))
    big_features[0, slots] = features[0]
    return big_xyz, big_features, mask


def test_empty_slots_get_zero_and_cannot_leak():
    model = segmenter(3)
    xyz, features = clouds(11, n=500, in_features=3)
    big_xyz, big_features, mask = padded(xyz, features, 500, 640, seed=2)
    with torch.no_grad():
        alone = model(xyz, features)
        logits = model(big_xyz, big_features, mask)
        assert torch.equal(logits[~mask], torch.zeros(140))
        torch.testing.assert_close(logits[mask], alone[0], rtol=0, atol=1e-5)
        # Empty slots put exactly on real points (where they would be grouped) change nothing.
        moved_xyz, moved_features = big_xyz.clone(), big_features.clone()
        moved_xyz[~mask] = big_xyz[mask][:140]
        moved_features[~mask] = 1e3
        assert torch.equal(model(moved_xyz, moved_features, mask), logits)


def test_a_cloud_alone_gives_its_row_of_a_batch():
    # No batch statistics (LayerNorm): three clouds of different sizes padded into one batch give
    # each cloud the logits it gets alone.
    model = segmenter(1)
    sizes = (640, 500, 90)  # the last has fewer points than centroids: its samples repeat
    rows, alone = [], []
    for seed, size in enumerate(sizes):
        xyz, features = clouds(20 + seed, n=size, in_features=1)
        rows.append(padded(xyz, features, size, 640, seed))
        with torch.no_grad():
            alone.append(model(xyz, features)[0])
    batch_xyz, batch_features, mask = (torch.cat(parts) for parts in zip(*rows))
    with torch.no_grad():
        logits = model(batch_xyz, batch_features, mask)
        for b, size in enumerate(sizes):
            torch.testing.assert_close(logits[b, mask[b]], alone[b], rtol=0, atol=1e-5)
            row = model(batch_xyz[b:b + 1], batch_features[b:b + 1], mask[b:b + 1])[0]  # padded, alone
            torch.testing.assert_close(row, logits[b], rtol=0, atol=1e-5)


def plane_and_ball(rng, n=256, radius=0.35, gap=0.1):
    """A square table top (z = random height, 2 m x 2 m) and a ball floating ``gap`` above it, both
    sampled at the same density (so only shape tells them apart); label 1 on the ball."""
    on_plane = round(n * 4 / (4 + 4 * np.pi * radius ** 2))
    height = rng.uniform(-0.5, 0.5)
    plane = np.column_stack([rng.uniform(-1, 1, (on_plane, 2)), np.full(on_plane, height)])
    centre = np.array([*rng.uniform(-0.6, 0.6, 2), height + radius + gap])
    directions = rng.normal(size=(n - on_plane, 3))
    ball = centre + radius * directions / np.linalg.norm(directions, axis=1, keepdims=True)
    order = rng.permutation(n)
    return np.vstack([plane, ball])[order], np.r_[np.zeros(on_plane), np.ones(n - on_plane)][order]


def test_segmenter_learns_to_find_the_ball_on_the_table():
    # ~72% of the points are table, so accuracy > 0.9 needs the shape; a fresh set of scenes checks
    # that it is the shape (not the training scenes) that was learnt.
    rng = np.random.default_rng(12)
    scenes = [plane_and_ball(rng) for _ in range(32)]
    xyz = torch.tensor(np.stack([s[0] for s in scenes]), dtype=torch.float32)
    labels = torch.tensor(np.stack([s[1] for s in scenes]), dtype=torch.float32)
    train, fresh = slice(0, 16), slice(16, 32)
    model = segmenter(0, TINY).train()
    optimiser = torch.optim.Adam(model.parameters(), lr=3e-3)
    for step in range(300):
        logits = model(xyz[train])
        loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, labels[train])
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        if step % 10 == 9 and ((logits > 0) == (labels[train] > 0.5)).float().mean() > 0.97:
            break
    with torch.no_grad():
        accuracy = {name: ((model(xyz[part]) > 0) == (labels[part] > 0.5)).float().mean().item()
                    for name, part in (("train", train), ("fresh", fresh))}
    assert accuracy["train"] > 0.9 and accuracy["fresh"] > 0.9, accuracy


def test_config_round_trips_through_json():
    restored = PointNet2Config.from_dict(json.loads(json.dumps(TINY.to_dict())))
    assert restored == TINY
    model = PointNet2Segmenter(0, restored)
    assert [m.radius for m in model.abstractions] == [0.2, 0.5]


@pytest.mark.parametrize("changes, name", [
    ({"radii": (0.1,)}, "radii"),
    ({"radii": (0.1, 0.0)}, "radii"),
    ({"centroids": (64, 256)}, "centroids"),
    ({"neighbours": (16, 0)}, "neighbours"),
    ({"widths": ((32,), ())}, r"widths\[1\]"),
    ({"fp_widths": ((64,),)}, "fp_widths"),
    ({"head": (32, -1)}, "head"),
    ({"centroids": ()}, "centroids"),
])
def test_config_rejects_bad_sizes(changes, name):
    with pytest.raises(ValueError, match=f"^{name}"):
        PointNet2Config(**{**PointNet2Config().to_dict(), **changes})


def test_forward_rejects_bad_input():
    model = segmenter(2, TINY)
    xyz, features = clouds(13, batch=2, n=100, in_features=2)
    mask = torch.ones(2, 100, dtype=torch.bool)
    with pytest.raises(ValueError, match="^xyz"):
        model(xyz[..., :2], features)
    with pytest.raises(ValueError, match="^features"):
        model(xyz)
    with pytest.raises(ValueError, match="^features"):
        model(xyz, features[..., :1])
    with pytest.raises(ValueError, match="^mask"):
        model(xyz, features, mask.float())
    mask[1] = False
    with pytest.raises(ValueError, match="^mask"):
        model(xyz, features, mask)
    xyz[0, 3, 1] = float("nan")
    with pytest.raises(ValueError, match="^xyz"):
        model(xyz, features)
    with pytest.raises(ValueError, match="^count"):
        farthest_point_sample(xyz, 0)
    with pytest.raises(ValueError, match="^radius"):
        ball_query(xyz, xyz, -1.0, 4)
