"""The student network: what empty slots and point order may not change, the mixture against
torch.distributions, the scale floor's bound, and that it learns a cloud-dependent action."""

import math

import numpy as np
import pytest
import torch
from torch import distributions

from policy.networks.vtp import Mixture, VTPConfig, VTPNetwork


def batch(b=3, n=40, seed=0):
    g = torch.Generator().manual_seed(seed)
    mask = torch.rand(b, n, generator=g) > 0.3
    return {"points": torch.randn(b, n, 3, generator=g), "features": torch.rand(b, n, 3, generator=g),
            "mask": mask, "proprio": torch.randn(b, 23, generator=g)}


def network(**overrides):
    torch.manual_seed(0)
    return VTPNetwork(VTPConfig(hidden=(32, 32), point_widths=(16, 32, 64), latent=32, **overrides)).eval()


def outputs(net, inputs):
    mixture = net(**inputs)
    return torch.cat([mixture.logits, mixture.means.flatten(1), mixture.scales.flatten(1)], dim=1)


def test_empty_slots_cannot_change_the_output():
    net, inputs = network(), batch()
    reference = outputs(net, inputs)
    noisy = dict(inputs)
    empty = ~inputs["mask"][..., None]
    noisy["points"] = torch.where(empty, 1e3 * torch.randn_like(inputs["points"]), inputs["points"])
    noisy["features"] = torch.where(empty, torch.rand_like(inputs["features"]), inputs["features"])
    torch.testing.assert_close(outputs(net, noisy), reference, rtol=0, atol=0)
    # a real point's change does change it (the test can fail)
    moved = dict(inputs, points=inputs["points"] + 0.5 * inputs["mask"][..., None])
    assert (outputs(net, moved) - reference).abs().max() > 1e-3


def test_encoder_is_invariant_to_point_order():
    net, inputs = network(), batch()
    order = torch.randperm(inputs["mask"].shape[1])
    shuffled = {key: value[:, order] if key != "proprio" else value for key, value in inputs.items()}
    torch.testing.assert_close(outputs(net, shuffled), outputs(net, inputs), rtol=1e-5, atol=1e-5)


def test_single_cloud_equals_its_row_of_a_batch():
    net, inputs = network(), batch()
    single = {key: value[1:2] for key, value in inputs.items()}
    torch.testing.assert_close(outputs(net, single), outputs(net, inputs)[1:2], rtol=1e-5, atol=1e-5)


def test_log_prob_matches_torch_distributions():
    g = torch.Generator().manual_seed(1)
    b, k, a = 6, 4, 5
    mixture = Mixture(torch.randn(b, k, generator=g), torch.rand(b, k, a, generator=g) * 2 - 1,
                      torch.rand(b, k, a, generator=g) + 0.05)
    reference = distributions.MixtureSameFamily(
        distributions.Categorical(logits=mixture.logits),
        distributions.Independent(distributions.Normal(mixture.means, mixture.scales), 1))
    actions = torch.rand(b, a, generator=g) * 2 - 1
    torch.testing.assert_close(mixture.log_prob(actions), reference.log_prob(actions), rtol=1e-5, atol=1e-5)


def test_scale_floor_bounds_the_likelihood():
    """Trained on one repeated action, the density can grow only to the floor's Gaussian peak."""
    floor = 0.05
    net = network(scale_floor=floor).train()
    inputs = batch(b=8)
    target = torch.full((8, 5), 0.3)
    optimiser = torch.optim.Adam(net.parameters(), lr=3e-3)
    for _ in range(300):
        loss = -net(**inputs).log_prob(target).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    bound = 5 * (math.log(floor) + 0.5 * math.log(2 * math.pi))  # NLL of a floor-width Gaussian at its mean
    assert loss.item() >= bound - 1e-4
    assert loss.item() < bound + 1.0  # it did go most of the way there
    assert net(**inputs).scales.min().item() >= floor


def test_mode_is_the_most_likely_components_mean_and_samples_stay_in_the_box():
    logits = torch.tensor([[0.0, 2.0, -1.0]])
    means = torch.tensor([[[0.1] * 5, [-0.4] * 5, [0.9] * 5]])
    mixture = Mixture(logits, means, torch.full((1, 3, 5), 0.5))
    torch.testing.assert_close(mixture.mode(), means[:, 1])
    many = Mixture(logits.repeat(4000, 1), means.repeat(4000, 1, 1), torch.full((4000, 3, 5), 0.01))
    draws = many.sample(torch.Generator().manual_seed(0))
    weights = torch.softmax(logits[0], 0)
    assert draws.abs().max() <= 1.0
    assert abs(float(draws.mean()) - float((weights * means[0, :, 0]).sum())) < 0.02


def test_it_learns_an_action_that_depends_on_the_cloud():
    """The action is the direction to a marked point (feature 'tactile'): only the cloud says where."""
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(2)
    n, b = 32, 256
    points = torch.randn(b, n, 3, generator=g) * 0.5
    features = torch.zeros(b, n, 3)
    features[:, :, 2] = 1.0
    features[:, 0] = torch.tensor([1.0, 1.0, 0.0])  # the marked point is row 0
    mask = torch.ones(b, n, dtype=torch.bool)
    target = torch.zeros(b, 5)
    target[:, :3] = torch.tanh(2 * points[:, 0])
    proprio = torch.zeros(b, 23)
    net = network().train()
    optimiser = torch.optim.Adam(net.parameters(), lr=2e-3)
    for _ in range(400):
        rows = torch.randint(0, 192, (64,), generator=g)
        loss = -net(points[rows], features[rows], mask[rows], proprio[rows]).log_prob(target[rows]).mean()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    net.eval()
    with torch.no_grad():
        predicted = net(points[192:], features[192:], mask[192:], proprio[192:]).mode()
    error = (predicted[:, :3] - target[192:, :3]).abs().mean()
    baseline = (target[192:, :3] - target[:192, :3].mean(0)).abs().mean()  # the best constant
    assert error < 0.5 * baseline


def test_the_estimate_reaches_the_action_only_when_asked():
    """With ``auxiliary_input`` the auxiliary head's output is an input of the MLP: changing the
    head changes the mixture; without it the head cannot, whatever its weights."""
    inputs = batch()
    for feeds in (False, True):
        net = network(auxiliary_outputs=6, auxiliary_input=feeds)
        before = outputs(net, inputs)
        with torch.no_grad():
            net.auxiliary_head.bias.add_(1.0)
        changed = (outputs(net, inputs) - before).abs().max()
        assert (changed > 1e-3) if feeds else (changed == 0)


@pytest.mark.parametrize("field, value", [("components", 0), ("hidden", ()), ("scale_floor", 0.0),
                                          ("point_widths", (64, -1)), ("auxiliary_input", True)])
def test_bad_settings_are_refused(field, value):
    with pytest.raises(ValueError, match=field):
        VTPConfig(**{field: value})


def test_normalisation_is_stored_with_the_weights():
    net = network()
    net.set_normalisation(torch.tensor(np.random.default_rng(0).normal(3.0, 2.0, (500, 23)), dtype=torch.float32))
    state = net.state_dict()
    assert abs(float(state["proprio_mean"].mean()) - 3.0) < 0.2 and abs(float(state["proprio_std"].mean()) - 2.0) < 0.2
