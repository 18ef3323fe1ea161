"""The ten standard joints of the shared sequence format, in eetorch's canonical order.

A module of its own (no heavy imports) so that the data layer and the body model share it.
"""

STANDARD_JOINTS: tuple[str, ...] = (
    "pelvis",
    "thorax",
    "neck",
    "head",
    "l_shoulder",
    "r_shoulder",
    "l_elbow",
    "r_elbow",
    "l_wrist",
    "r_wrist",
)
