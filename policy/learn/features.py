"""What a teacher's networks read: the flattened privileged state, optionally with relative vectors.

``state``: the state as it is (`policy.envs.base.STATE_LAYOUT`). ``relative``: the state and two
differences it already holds, written out, goal - object and object - TCP (m): a placing
policy must act on where the object is relative to the goal to the centimetre, which a network
would otherwise have to learn to subtract from two absolute positions.
"""

from __future__ import annotations

import numpy as np

from policy.envs.base import STATE, STATE_DIM

FEATURES = ("state", "relative")


def feature_dim(features: str) -> int:
    """Width of the teacher's input for ``features``."""
    if features not in FEATURES:
        raise ValueError(f"features: expected one of {FEATURES}, got {features!r}")
    return STATE_DIM + (6 if features == "relative" else 0)


def teacher_features(state: np.ndarray, features: str) -> np.ndarray:
    """(..., feature_dim(features)) float32 from privileged states (..., STATE_DIM)."""
    state = np.asarray(state, dtype=np.float32)
    if state.shape[-1] != STATE_DIM:
        raise ValueError(f"state: expected (..., {STATE_DIM}) privileged states, got {state.shape}")
    feature_dim(features)
    if features == "state":
        return state
    obj, goal, tcp = state[..., STATE["object_pos"]], state[..., STATE["goal"]], state[..., STATE["tcp_pos"]]
    return np.concatenate([state, goal - obj, obj - tcp], axis=-1)
