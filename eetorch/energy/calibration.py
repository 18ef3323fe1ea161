"""Calibrating the detector at frame 0, where the first pose is known.

A detector's joints are not the skeleton's joint centres: MediaPipe's shoulder landmark sits
on the shoulder's outline, its hips are wide of the hip joints, its "head" is between the ears.
Where the sequence gives the first pose (``initial_pose``), each joint's offset between the
detection and the projected true joint at frame 0 is measurable: :func:`detector_offsets` takes
the point on the detection's viewing ray at the true joint's depth, minus the joint (a 3-D
offset across the viewing direction), and :meth:`eetorch.body.model.BodyModel.offset_points`
fixes it in the joint's own limb frame, so that it turns with the limb in later frames.
:class:`eetorch.energy.reprojection.Reprojection` then compares the detections with those
moved points. With ``video=`` and live the first pose is the detector's own: nothing to
calibrate.
"""

from __future__ import annotations

import torch
from torch import Tensor

from eetorch.camera import Camera
from eetorch.energy.keypoints import FrameKeypoints

__all__ = ["detector_offsets"]


def detector_offsets(
    camera: Camera,
    joints: Tensor,
    fk: FrameKeypoints,
    fraction: float = 1.0,
    max_offset: float = 0.15,
) -> Tensor:
    """World offsets ``(10, 3)`` from the true joints ``joints (10, 3)`` of frame 0 to where the
    detector saw them (frame 0's evidence ``fk``), times ``fraction``; 0 where a joint was not
    detected or its offset exceeds ``max_offset`` metres (a wrong detection, not a bias)."""
    from eetorch.camera import detection_rays

    uv = fk.uv.detach().cpu().double().numpy()
    rays = torch.as_tensor(detection_rays(camera, uv), dtype=joints.dtype, device=joints.device)
    xc = camera.world_to_camera(joints)  # (10, 3)
    z = xc[:, 2:3]
    on_ray = torch.cat([rays * z, z], dim=-1)  # the ray's point at the joint's depth
    delta = (on_ray - xc) @ camera.R  # back to world axes: R^T d
    ok = torch.isfinite(delta).all(-1) & (fk.confidence > 0) & (delta.norm(dim=-1) <= max_offset)
    return torch.where(ok[:, None], float(fraction) * torch.nan_to_num(delta), 0.0)
