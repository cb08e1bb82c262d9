"""Membrane finite-element model of an air-filled soft bubble: linear, or geometrically
nonlinear (`fem.nonlinear`, ``BubbleModel(..., membrane="nonlinear")``).

``from fem import BubbleModel`` is the entry point. Only numpy, scipy and trimesh are needed.
"""

from fem.estimate import Estimate
from fem.meshes import elliptic_dome, icosphere
from fem.model import BubbleModel
from fem.sparse_solver import UnconvergedSolveWarning

__all__ = ["BubbleModel", "Estimate", "UnconvergedSolveWarning", "elliptic_dome", "icosphere"]
