"""stable-baselines3's SAC policy with LayerNorm critics (as RLPD uses them).

A LayerNorm after every hidden linear layer of the Q networks keeps their values bounded when
the replay holds off-policy demonstrations next to online data, which is what lets SAC learn
from the scripted episodes without the critic over-estimating actions it never saw.
"""

from __future__ import annotations

from torch import nn
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.torch_layers import create_mlp
from stable_baselines3.sac.policies import SACPolicy


class LayerNormCritic(ContinuousCritic):
    """SB3's twin Q networks, each ``Linear -> LayerNorm -> activation`` per hidden layer."""

    def __init__(self, observation_space, action_space, net_arch, features_extractor, features_dim,
                 activation_fn=nn.ReLU, normalize_images=True, n_critics=2, share_features_extractor=True):
        super().__init__(observation_space, action_space, net_arch, features_extractor, features_dim,
                         activation_fn, normalize_images, n_critics, share_features_extractor)
        action_dim = get_action_dim(self.action_space)
        self.q_networks = []
        for index in range(n_critics):
            q_net = nn.Sequential(*create_mlp(features_dim + action_dim, 1, net_arch, activation_fn,
                                              post_linear_modules=[nn.LayerNorm]))
            self.add_module(f"qf{index}", q_net)  # replaces the plain network registered under this name
            self.q_networks.append(q_net)


class LayerNormSACPolicy(SACPolicy):
    """`SACPolicy` whose critics (and target critics) are `LayerNormCritic`s."""

    def make_critic(self, features_extractor=None) -> LayerNormCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return LayerNormCritic(**critic_kwargs).to(self.device)
