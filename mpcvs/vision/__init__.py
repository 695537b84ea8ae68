"""Two-view geometry and pose estimation from image points (OpenCV).

- :mod:`.homography`: Euclidean homography of a planar target between the current and the desired
  image, its decomposition into (R, x_f/d*, n*) and the depth ratios (seed 003, eq. 5-9);
- :mod:`.essential`: essential matrix, rotation and translation direction for a non-planar
  target (seed 004);
- :mod:`.pose`: pose ``cMo`` of a known target (PnP).
"""

from .essential import EssentialEstimate, essential_from_pixels
from .homography import (
    Candidate,
    HomographyDecomposition,
    HomographyFit,
    decompose_homography,
    depth_ratios,
    estimate_homography,
    homography_from_pixels,
)
from .pose import estimate_pose, nearest_three_point_pose

__all__ = [
    "estimate_pose",
    "nearest_three_point_pose",
    "Candidate",
    "HomographyFit",
    "HomographyDecomposition",
    "estimate_homography",
    "decompose_homography",
    "depth_ratios",
    "homography_from_pixels",
    "EssentialEstimate",
    "essential_from_pixels",
]
