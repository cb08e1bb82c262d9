"""The paper's methods as named student configurations: one student code, different inputs.

Every method is the same DAgger-trained VTP (`policy.learn.dagger`); what differs is what its
points carry (`policy.student.inputs`):

============================  ===========  ===============  ==========================
method                        affordance   modality one-hot  tactile points and forces
============================  ===========  ===============  ==========================
``tars``  TARS                VTA           yes              yes
``rs``    Robot Synesthesia   1 (constant)  yes              yes
``va``    visual affordance   VTA           no (all visual)  yes
``pn-mlp`` PointNet + MLP     1 (constant)  no (all visual)  yes
``vision`` vision only        1 (constant)  no               no
``vision-affordance``         VTA           no               no
============================  ===========  ===============  ==========================

Without tactile points every real point is a camera point, so ``vision`` is also "PN+MLP
without tactile points" (Table II) and ``rs`` is "vision + tactile" (Table III). The VTA is the
task's hindsight-label affordance network (the label that made the better Lift student,
README), trained by the table's own pipeline (`policy.experiments.cells`). "DS" is not a method
but a test of the ``tars`` student on 4x fewer points (`Cell.downsample`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Method:
    """What a method's student reads.

    Attributes:
        name: the key in ``METHODS``. label: the name the tables print.
        affordance: the VTA's prediction fills the affordance channel (else 1 on every real point).
        modality_flags: points carry the [tactile, visual] one-hot (else every real point reads as visual).
        touch: the pads' contact points are in the cloud and their forces in the proprioception.
    """

    name: str
    label: str
    affordance: bool
    modality_flags: bool
    touch: bool

    def to_dict(self) -> dict:
        return asdict(self)


METHODS = {method.name: method for method in (
    Method("tars", "TARS", affordance=True, modality_flags=True, touch=True),
    Method("rs", "RS", affordance=False, modality_flags=True, touch=True),
    Method("va", "VA", affordance=True, modality_flags=False, touch=True),
    Method("pn-mlp", "PN+MLP", affordance=False, modality_flags=False, touch=True),
    Method("vision", "vision only", affordance=False, modality_flags=False, touch=False),
    Method("vision-affordance", "vision + affordance", affordance=True, modality_flags=False, touch=False),
)}


def get_method(name: str) -> Method:
    """The method ``name``; ``ValueError`` naming the known ones otherwise."""
    if name not in METHODS:
        raise ValueError(f"method: expected one of {sorted(METHODS)}, got {name!r}")
    return METHODS[name]
