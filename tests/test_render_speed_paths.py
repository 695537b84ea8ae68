"""The renderer's fast paths give the frames of its plain definition (issue 18, speed of rendered frames).

- the sparse warp of a mostly white texture (mpcvs.world.sparse_warp) against one full
  ``cv2.warpPerspective`` of it, on random poses and both supersampling factors;
- the 8-bit frames of ``Renderer.render`` against ``expose(radiance)``;
- the noise draws (mpcvs.world.photometry): seeded by their streams, with the documented moments.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mpcvs import PinholeCamera, pose
from mpcvs.world.photometry import Imaging, expose, normal_draws
from mpcvs.world.render import (Renderer, apriltag_texture, checkerboard_texture, dots_texture,
                                texture_homography)
from mpcvs.world.sparse_warp import sparse_texture, warp_sparse

CAMERA = PinholeCamera(800.0, 800.0, 320.0, 240.0, 640, 480)
SQUARE = np.array([[-0.06, -0.06, 0], [0.06, -0.06, 0], [0.06, 0.06, 0], [-0.06, 0.06, 0]])


def random_poses(count: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [pose([rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.1), rng.uniform(0.2, 1.5)],
                 rpy_deg=rng.uniform([-75, -75, -180], [75, 75, 180])) for _ in range(count)]


def full_and_sparse(texture, cMo: np.ndarray, k: int):
    """One full warp of the texture's image and the sparse warp, on the texture's frame box."""
    cMt = cMo @ texture.oMt
    outline = texture.outline() @ cMt[:3, :3].T + cMt[:3, 3]
    if outline[:, 2].min() < 1e-3:
        return None
    corners = CAMERA.project(outline)
    x0, y0 = np.maximum(np.floor(corners.min(axis=0)), 0).astype(int)
    x1, y1 = np.minimum(np.ceil(corners.max(axis=0)), [640, 480]).astype(int)
    if x1 <= x0 or y1 <= y0:
        return None
    warp = np.array([[1, 0, -k * x0], [0, 1, -k * y0], [0, 0, 1.0]]) @ texture_homography(CAMERA, cMt, texture, k)
    size = (int(k * (x1 - x0)), int(k * (y1 - y0)))
    full = cv2.warpPerspective(texture.image, warp, size, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                               borderValue=128)
    return full, warp_sparse(sparse_texture(texture.image), warp, size, 128)


@pytest.mark.parametrize("texture", [dots_texture(SQUARE, 0.015),
                                     dots_texture(SQUARE, 0.015, margin=0.001)],  # dots touching the edge
                         ids=["dots", "dots-at-the-edge"])
def test_sparse_warp_is_the_full_warp(texture) -> None:
    """Within one grey level, at fewer than one pixel in 10^4, over 80 random poses (the rest:
    the pieces' shifted homographies rounding a sample to the other 1/32 pixel); the oblique views
    where it declines (None) are few."""
    differing, pixels, declined, tried = 0, 0, 0, 0
    for cMo in random_poses(40, seed=8):
        for k in (1, 2):
            pair = full_and_sparse(texture, cMo, k)
            if pair is None:
                continue
            full, sparse = pair
            tried += 1
            if sparse is None:
                declined += 1
                continue
            difference = np.abs(sparse.astype(int) - full)
            assert difference.max() <= 1
            differing += int((difference > 0).sum())
            pixels += full.size
    assert tried > 60 and declined <= 0.1 * tried, (tried, declined)
    assert differing < 1e-4 * pixels, (differing, pixels)


def test_sparse_texture_declines_dense_textures() -> None:
    assert sparse_texture(apriltag_texture(0.1).image) is None  # the tag is mostly content
    assert sparse_texture(checkerboard_texture(5, 7, 0.02).image) is None
    dots = sparse_texture(dots_texture(SQUARE, 0.015).image)
    assert dots is not None and len(dots.crops) == 4  # one crop per dot


@pytest.mark.parametrize("textures", [[dots_texture(SQUARE, 0.012)], [apriltag_texture(0.1)],
                                      [dots_texture(SQUARE, 0.015), apriltag_texture(0.05, 3)]],  # overlapping
                         ids=["dots", "tag", "overlapping"])
def test_render_is_expose_of_radiance(textures) -> None:
    """The 8-bit frames (no blur, no noise) equal the float path's, near-plane clipping included."""
    renderer = Renderer(CAMERA, textures)
    poses = random_poses(12, seed=9) + [pose([0.0, 0.0, 0.05], rpy_deg=[70, 0, 0]), pose([0.0, 0.0, -0.5])]
    for cMo in poses:
        np.testing.assert_array_equal(renderer.render(cMo), expose(renderer.radiance(cMo), renderer.imaging, {}))


def test_normal_draws_are_seeded_by_their_stream_with_the_normal_moments() -> None:
    first = normal_draws(np.random.default_rng(3), (480, 640), 2.0)
    again = normal_draws(np.random.default_rng(3), (480, 640), 2.0)
    other = normal_draws(np.random.default_rng(4), (480, 640), 2.0)
    np.testing.assert_array_equal(first, again)
    x = first.astype(float).ravel()
    assert abs(x.mean()) < 0.02  # 4 standard errors of 2 / sqrt(307200)
    assert x.var() == pytest.approx(4.0, rel=0.01)
    assert abs(np.mean((x / 2) ** 4) - 3.0) < 0.05  # the normal law's kurtosis
    assert abs(np.corrcoef(x, other.ravel())[0, 1]) < 0.01
    assert abs(np.corrcoef(first[:, 1:].ravel(), first[:, :-1].ravel())[0, 1]) < 0.01  # neighbours independent


def test_read_noise_frames_have_the_read_noise_variance_and_replay_from_their_seeds() -> None:
    """A uniform grey frame with read noise: DN variance gain^2 read_noise^2 plus the rounding's 1/12;
    the same seeds give the same frame, consecutive frames differ."""
    imaging = Imaging(read_noise=20.0)
    radiance = np.full((480, 640), 0.5, np.float32)

    def streams() -> dict[str, np.random.Generator]:
        return {"shot": np.random.default_rng(1), "read": np.random.default_rng(2)}

    s = streams()
    frame = expose(radiance, imaging, s).astype(float)
    assert frame.mean() == pytest.approx(imaging.gain * imaging.exposure * 0.5, abs=0.02)
    assert frame.var() == pytest.approx((imaging.gain * imaging.read_noise) ** 2 + 1 / 12, rel=0.02)
    np.testing.assert_array_equal(expose(radiance, imaging, streams()), frame)
    assert not np.array_equal(expose(radiance, imaging, s), frame)
