"""Synthetic benchmark: a ray-cast renderer of a volumetric person and its scene."""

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

__all__ = [
    "Body3D",
    "DEFAULT_LIGHT_DIR",
    "Material",
    "PART_IDS",
    "PATTERNS",
    "RenderResult",
    "capsules_from_skeleton",
    "default_materials",
    "default_refs",
    "illumination_gain",
    "make_background",
    "ray_capsule_intersect",
    "ray_ellipsoid_intersect",
    "ray_sphere_intersect",
    "render_frame",
    "render_layers",
]
