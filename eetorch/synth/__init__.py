"""Synthetic benchmark: a ray-cast renderer of a volumetric person and its scene, the
exercise motions, the figure the renderer draws, sequence and suite generation, and the
embedded default sequence."""

from eetorch.synth.default import default_sequence
from eetorch.synth.figure import FigureSequence, FigureShape, build_figure
from eetorch.synth.motions import EXERCISES, PRIMARY_DOFS, make_motion, rest_pose
from eetorch.synth.render import (
    Body3D,
    RenderResult,
    capsules_from_skeleton,
    default_refs,
    ray_capsule_intersect,
    ray_ellipsoid_intersect,
    ray_sphere_intersect,
    render_frame,
    render_layers,
)
from eetorch.synth.scene import (
    DEFAULT_LIGHT_DIR,
    PART_IDS,
    PATTERNS,
    Material,
    default_materials,
    illumination_gain,
    make_background,
)
from eetorch.synth.suite import (
    GENERATOR_VERSION,
    frame_camera,
    look_at,
    render_sequence,
    write_suite,
)

__all__ = [
    "EXERCISES",
    "GENERATOR_VERSION",
    "PRIMARY_DOFS",
    "Body3D",
    "DEFAULT_LIGHT_DIR",
    "FigureSequence",
    "FigureShape",
    "Material",
    "PART_IDS",
    "PATTERNS",
    "RenderResult",
    "build_figure",
    "capsules_from_skeleton",
    "default_materials",
    "default_refs",
    "default_sequence",
    "frame_camera",
    "illumination_gain",
    "look_at",
    "make_background",
    "make_motion",
    "ray_capsule_intersect",
    "ray_ellipsoid_intersect",
    "ray_sphere_intersect",
    "render_frame",
    "render_layers",
    "render_sequence",
    "rest_pose",
    "write_suite",
]
