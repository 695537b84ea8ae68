r"""Euclidean homography of a planar target between the current and the desired image (seed 003).

Frames (seed 003, Sec. IV-A, Fig. 1): :math:`\mathcal F` is the **current** camera frame,
:math:`\mathcal F^*` the **desired** one. A target point has coordinates :math:`\bar m_i` in
:math:`\mathcal F` and :math:`\bar m_i^*` in :math:`\mathcal F^*`, related by (eq. 2)

.. math:: \bar m_i = x_f + R\,\bar m_i^*,

so :math:`R` is the orientation of :math:`\mathcal F^*` in :math:`\mathcal F` and :math:`x_f` the
origin of :math:`\mathcal F^*` in :math:`\mathcal F`: in mpcvs notation
:math:`{}^{c}M_{c^*} = {}^{c}M_o\,({}^{c^*}M_o)^{-1} = (R, x_f)`, i.e. ``R = cRc*`` and
``x_f = c_t_c*``. The plane :math:`\pi` of the points is
:math:`\{\bar m^* : n^{*T}\bar m^* = d^*\}` in :math:`\mathcal F^*`: :math:`n^*` is its unit normal
expressed in :math:`\mathcal F^*` (pointing from the camera towards the plane, so
:math:`d^* > 0`); for a target in the z = 0 plane of its frame, :math:`n^* = \pm{}^{c^*}R_o e_z`.
With :math:`m_i = \bar m_i / z_i` and :math:`m_i^* = \bar m_i^* / z_i^*` (eq. 3-4),

.. math:: m_i = \underbrace{\frac{z_i^*}{z_i}}_{\alpha_i}
          \underbrace{\Big(R + \frac{x_f}{d^*} n^{*T}\Big)}_{H} m_i^*          \qquad (5)

and with pixels :math:`p_i = A m_i`, :math:`p_i^* = A m_i^*` (eq. 7), :math:`p_i = \alpha_i G p_i^*`
with the projective homography :math:`G = A H A^{-1}` (eq. 9). Seed 004 writes the same relation
with :math:`x` for :math:`x_f`. :func:`homography_from_pixels` = :func:`estimate_homography` +
:func:`decompose_homography`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..camera import PinholeCamera
from ..errors import GeometryError
from ..geometry import rotation_angle_between

__all__ = ["Candidate", "HomographyFit", "HomographyDecomposition", "estimate_homography",
           "decompose_homography", "depth_ratios", "homography_from_pixels"]


def check_pairs(current: np.ndarray, desired: np.ndarray, minimum: int,
                what: str) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) float pixel arrays, or GeometryError naming the degeneracy (also used by essential)."""
    cur, des = np.asarray(current, dtype=float), np.asarray(desired, dtype=float)
    if cur.ndim != 2 or cur.shape[1] != 2 or cur.shape != des.shape:
        raise GeometryError(f"{what} needs two (N, 2) pixel arrays of the same shape, "
                            f"got {cur.shape} and {des.shape}")
    if len(cur) < minimum:
        raise GeometryError(f"{what} needs at least {minimum} point pairs, got {len(cur)}")
    for name, pts in (("current", cur), ("desired", des)):
        bad = np.flatnonzero(~np.all(np.isfinite(pts), axis=1))
        if bad.size:
            raise GeometryError(f"non-finite {name} pixels at indices {bad.tolist()}")
        i, j = np.triu_indices(len(pts), 1)
        gaps = np.linalg.norm(pts[i] - pts[j], axis=1)
        k = int(np.argmin(gaps))
        if gaps[k] <= 1e-9 * max(float(np.ptp(pts, axis=0).max()), 1.0):
            raise GeometryError(f"coincident {name} points {int(i[k])} and {int(j[k])} "
                                f"({gaps[k]:.3g} px apart)")
        sv = np.linalg.svd(pts - pts.mean(axis=0), compute_uv=False)
        if sv[1] <= 1e-9 * sv[0]:
            raise GeometryError(f"all {name} points are collinear (singular values {sv[0]:.3g}, "
                                f"{sv[1]:.3g} of the centred pixels)")
    return cur, des


def homogeneous_normalized(pixels: np.ndarray, camera: PinholeCamera) -> np.ndarray:
    """(N, 2) pixels -> (N, 3) homogeneous normalized coordinates m = A^-1 p."""
    m = camera.to_normalized(pixels)
    return np.column_stack([m, np.ones(len(m))])


def hartley_normalization(m: np.ndarray) -> np.ndarray:
    """3x3 similarity T moving the points' centroid to 0 and their mean distance to sqrt(2)."""
    xy = m[:, :2] / m[:, 2:]
    c = xy.mean(axis=0)
    s = np.sqrt(2.0) / max(float(np.mean(np.linalg.norm(xy - c, axis=1))), 1e-300)
    return np.array([[s, 0.0, -s * c[0]], [0.0, s, -s * c[1]], [0.0, 0.0, 1.0]])


def dlt(rows: np.ndarray, dof: int, what: str) -> np.ndarray:
    """Unit null vector of the DLT system ``rows``, or GeometryError if its rank is below dof."""
    _, sv, vt = np.linalg.svd(rows)             # callers pass at least dof rows
    if sv[dof - 1] <= 1e-10 * sv[0]:
        raise GeometryError(f"degenerate configuration for the {what}: the linear system has "
                            f"rank < {dof} (singular value {sv[dof - 1]:.3g} vs {sv[0]:.3g})")
    return vt[-1]


def collineation(current: np.ndarray, desired: np.ndarray, t_cur: np.ndarray, t_des: np.ndarray,
                 what: str) -> np.ndarray:
    r"""The 3x3 :math:`H` (up to scale) with :math:`c_i \propto H d_i` for homogeneous (N, 3) points,
    N >= 4: direct linear transform (:math:`c_i \times H d_i = 0`, two rows per pair) on the points
    conditioned by the 3x3 ``t_cur``, ``t_des``; GeometryError when the system has rank < 8."""
    a, b = desired @ t_des.T, current @ t_cur.T
    zero = np.zeros_like(a)
    rows = np.vstack([np.hstack([zero, -b[:, 2:] * a, b[:, 1:2] * a]),
                      np.hstack([b[:, 2:] * a, zero, -b[:, :1] * a])])
    h_norm = dlt(rows, dof=8, what=what)
    return np.linalg.solve(t_cur, h_norm.reshape(3, 3)) @ t_des


@dataclass(frozen=True)
class Candidate:
    """One solution of the decomposition, whether it is physically valid, and why.

    Parameters
    ----------
    rotation : numpy.ndarray, shape (3, 3)
        :math:`R`.
    translation : numpy.ndarray, shape (3,)
        :math:`x_f/d^*`.
    normal : numpy.ndarray, shape (3,)
        :math:`n^*`.
    valid : bool
        Whether it is physically valid.
    note : str
        Why (not).
    score : float, optional
        Its score against the prior.
    """

    rotation: np.ndarray
    translation: np.ndarray
    normal: np.ndarray
    valid: bool
    note: str
    score: float | None = None


def _choose(candidates: list[Candidate], prior: np.ndarray,
            previous: tuple[np.ndarray, np.ndarray] | None) -> tuple[list[Candidate], str, bool]:
    """Score the valid candidates (lower is better) and mark the chosen one (decompose_homography)."""
    if not any(c.valid for c in candidates):
        raise GeometryError("no decomposition of the homography keeps the points in front of both "
                            "cameras (noise too large or mismatched points): "
                            + "; ".join(c.note for c in candidates))
    def angle(u: np.ndarray, v: np.ndarray) -> float:
        return float(np.arccos(np.clip(u @ v, -1.0, 1.0)))
    if previous is None:
        rule = f"normal closest to the prior {np.round(prior, 3).tolist()} (angle, rad)"
        cost = [angle(c.normal, prior) if c.valid else np.inf for c in candidates]
    else:
        r_prev, n_prev = np.asarray(previous[0], float), np.asarray(previous[1], float)
        rule = "closest to the previous estimate (rotation angle + normal angle, rad)"
        cost = [rotation_angle_between(r_prev, c.rotation)
                + angle(c.normal, n_prev / np.linalg.norm(n_prev)) if c.valid else np.inf
                for c in candidates]
    best = int(np.argmin(cost))
    out = [replace(c, note=c.note + (" (chosen)" if k == best else ""),
                   score=float(cost[k]) if c.valid else None) for k, c in enumerate(candidates)]
    finite = sorted(x for x in cost if np.isfinite(x))
    ambiguous = len(finite) > 1 and finite[1] - finite[0] < 1e-3
    reason = (f"{len(finite)} of {len(candidates)} solutions pass visibility; "
              + (f"{rule}: {np.round(finite, 4).tolist()}" if len(finite) > 1 else "unique"))
    return out, reason, ambiguous


@dataclass(frozen=True)
class HomographyFit:
    """A fit: ``euclidean`` H = A^-1 G A (middle singular value 1, all alpha_i > 0), ``projective``
    G (pixels), and the RMS / largest symmetric transfer error (px) between p_i and G p*_i and
    between p*_i and G^-1 p_i, the planarity residual (always 0 for exactly 4 points).

    Parameters
    ----------
    euclidean : numpy.ndarray, shape (3, 3)
        :math:`H = A^{-1} G A`.
    projective : numpy.ndarray, shape (3, 3)
        :math:`G` (pixels).
    transfer_rms_px : float
        RMS symmetric transfer error (px).
    transfer_max_px : float
        Largest transfer error (px).
    """

    euclidean: np.ndarray
    projective: np.ndarray
    transfer_rms_px: float
    transfer_max_px: float


@dataclass(frozen=True)
class HomographyDecomposition:
    r"""The chosen :math:`(R, x_f/d^*, n^*)` of eq. 5, the depth ratios and the alternatives.

    ``rotation`` :math:`R = {}^{c}R_{c^*}`, ``translation`` :math:`x_f/d^*`, ``normal`` the unit
    :math:`n^*` in :math:`\mathcal F^*` (:math:`n^{*T} m_i^* > 0`), ``depth_ratios``
    :math:`\alpha_i = z_i^*/z_i`, ``homography`` the normalized H, ``candidates`` every OpenCV
    solution marked valid or not with the reason and its score, ``reason`` how the chosen one was
    told apart from the other valid one, ``ambiguous`` True when the two scores are within 1e-3.

    Parameters
    ----------
    rotation : numpy.ndarray, shape (3, 3)
        :math:`{}^{c}R_{c^*}`.
    translation : numpy.ndarray, shape (3,)
        :math:`x_f/d^*`.
    normal : numpy.ndarray, shape (3,)
        :math:`n^*`.
    depth_ratios : numpy.ndarray, shape (N,)
        :math:`\alpha_i`.
    homography : numpy.ndarray, shape (3, 3)
        The normalized H.
    candidates : tuple of Candidate
        Every solution.
    reason : str
        How the chosen one was told apart.
    ambiguous : bool
        Whether the two valid ones scored alike.
    """

    rotation: np.ndarray
    translation: np.ndarray
    normal: np.ndarray
    depth_ratios: np.ndarray
    homography: np.ndarray
    candidates: tuple[Candidate, ...]
    reason: str
    ambiguous: bool


def estimate_homography(current: np.ndarray, desired: np.ndarray, camera: PinholeCamera,
                        max_transfer_px: float = 5.0) -> HomographyFit:
    r"""Euclidean homography :math:`H` with :math:`m_i \propto H m_i^*` (seed 003, eq. 5-9).

    Direct linear transform on the normalized coordinates :math:`m = A^{-1} p`, each image first
    centred and scaled (Hartley's normalization), least squares over all points (exact for exact
    data). Then :math:`H \leftarrow H / \sigma_2(H)` (for :math:`H = R + t n^T` the middle
    singular value is 1) and its sign makes the third row of eq. 5 positive,
    :math:`(H m_i^*)_3 = z_i/z_i^* > 0` and :math:`(H^{-1} m_i)_3 > 0` for every point.

    ``current`` and ``desired`` are the (N, 2) pixels :math:`p_i`, :math:`p_i^*` (N >= 4), the
    camera gives :math:`A`. ``max_transfer_px`` bounds the RMS symmetric transfer error (px): beyond
    it the points are not coplanar (4 points always fit). GeometryError for fewer than 4 pairs,
    non-finite, coincident or collinear points, three of four collinear (rank-deficient DLT),
    non-coplanar points, or depth ratios of both signs.

    Parameters
    ----------
    current : numpy.ndarray, shape (N, 2)
        Pixels now.
    desired : numpy.ndarray, shape (N, 2)
        Pixels at the goal.
    camera : PinholeCamera
        The camera model (A).
    max_transfer_px : float, optional
        Largest transfer error accepted (px).

    Returns
    -------
    HomographyFit
        The fit.
    """
    cur, des = check_pairs(current, desired, minimum=4, what="the homography")
    m = homogeneous_normalized(cur, camera)
    m_star = homogeneous_normalized(des, camera)
    h = collineation(m, m_star, hartley_normalization(m), hartley_normalization(m_star),
                     "homography (three of the points collinear?)")
    sv = np.linalg.svd(h, compute_uv=False)
    if sv[2] <= 1e-9 * sv[0]:
        raise GeometryError(f"singular homography (singular values {sv.round(6)}): the plane "
                            "passes through a camera centre, or the pairs are grossly wrong")
    h = h / sv[1]
    if np.sum((m_star @ h.T)[:, 2] > 0) < len(m) / 2:
        h = -h                                  # third row of eq. 5: (H m*_i)_3 = z_i/z*_i > 0
    signs = np.minimum((m_star @ h.T)[:, 2], np.linalg.solve(h, m.T)[2])
    if not np.all(signs > 0):
        raise GeometryError(
            "no homography keeps every point in front of both cameras: the depth ratios z*/z "
            f"have both signs ({int(np.sum(signs > 0))} of {len(signs)} positive); the pairs are "
            "mismatched or the noise is far too large")
    g = camera.matrix @ h @ np.linalg.inv(camera.matrix)
    fwd, bwd = _transfer(g, des, cur), _transfer(np.linalg.inv(g), cur, des)
    rms = float(np.sqrt(np.mean(np.concatenate([fwd, bwd]) ** 2)))
    worst = float(max(fwd.max(), bwd.max()))
    if not rms <= max_transfer_px:
        raise GeometryError(
            f"the points are not coplanar: planarity residual (RMS symmetric transfer error of "
            f"the best homography) is {rms:.3g} px > max_transfer_px = {max_transfer_px:g} px; "
            "use the essential matrix for a non-planar target")
    return HomographyFit(euclidean=h, projective=g, transfer_rms_px=rms, transfer_max_px=worst)


def _transfer(g: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    mapped = np.column_stack([src, np.ones(len(src))]) @ g.T
    return np.linalg.norm(mapped[:, :2] / mapped[:, 2:] - dst, axis=1)


def depth_ratios(h: np.ndarray, current_m: np.ndarray, desired_m: np.ndarray) -> np.ndarray:
    r"""Depth ratios :math:`\alpha_i = z_i^*/z_i` from :math:`m_i = \alpha_i H m_i^*` (eq. 5).

    Least squares on each point, :math:`\alpha_i = m_i^T H m_i^* / \|H m_i^*\|^2` (equal to
    :math:`1/(h_3^T m_i^*)`, the third row of eq. 5, for exact data). ``current_m`` and
    ``desired_m`` are (N, 3) homogeneous normalized coordinates.

    Parameters
    ----------
    h : numpy.ndarray, shape (3, 3)
        Euclidean homography.
    current_m : numpy.ndarray, shape (N, 3)
        Homogeneous normalized coordinates now.
    desired_m : numpy.ndarray, shape (N, 3)
        The same at the goal.

    Returns
    -------
    numpy.ndarray, shape (N,)
        :math:`\alpha_i`.
    """
    mapped = desired_m @ h.T
    return np.einsum("ij,ij->i", current_m, mapped) / np.einsum("ij,ij->i", mapped, mapped)


def decompose_homography(h: np.ndarray, current_m: np.ndarray, desired_m: np.ndarray,
                         normal_prior: np.ndarray | None = None,
                         previous: tuple[np.ndarray, np.ndarray] | None = None,
                         ) -> HomographyDecomposition:
    r"""Split :math:`H = R + (x_f/d^*) n^{*T}` (seed 003, eq. 5) and choose the physical solution.

    ``cv2.decomposeHomographyMat`` (Malis and Vargas' analytic decomposition) returns up to four
    solutions, :math:`(R_1, t_1, n_1)`, :math:`(R_1, -t_1, -n_1)`, :math:`(R_2, t_2, n_2)`,
    :math:`(R_2, -t_2, -n_2)`. **Visibility** removes two: the points must lie in front of the
    desired camera, :math:`n^{*T} m_i^* = d^*/z_i^* > 0` for every i, and of the current one,
    :math:`(R n^*)^T m_i = d/z_i > 0` (the same face of the plane is seen in both views).

    The two that remain reproduce the *same* :math:`H` exactly, so no reprojection or transfer
    error can tell them apart (seed 003, Sec. VII: "there exists a sign ambiguity in the
    homography decomposition"); the images of one plane do not contain the answer. It comes
    from outside, in this order:

    1. ``previous = (R, n*)``, an earlier estimate (e.g. the last control period): the solution
       with the smallest :math:`\angle(R, R_{prev}) + \angle(n^*, n^*_{prev})` (radians);
    2. ``normal_prior``, an approximate normal of the target plane in :math:`\mathcal F^*`: the
       solution whose :math:`n^*` is closest to it; by default :math:`e_z`, a target facing the
       camera at the goal (the usual choice of a desired image).

    When :math:`x_f/d^* = 0` (pure rotation) :math:`H = R` and :math:`n^*` is unobservable: the
    decomposition returns ``R``, zero translation and ``normal_prior`` (or :math:`e_z`).

    ``h`` is the normalized H of :func:`estimate_homography`, ``current_m`` and ``desired_m`` the
    (N, 3) homogeneous normalized :math:`m_i`, :math:`m_i^*`; ``normal_prior`` need not be unit.
    GeometryError when no solution passes the visibility test (noise too large, mismatches).

    Parameters
    ----------
    h : numpy.ndarray, shape (3, 3)
        Euclidean homography.
    current_m : numpy.ndarray, shape (N, 3)
        Homogeneous normalized coordinates now.
    desired_m : numpy.ndarray, shape (N, 3)
        The same at the goal.
    normal_prior : numpy.ndarray, shape (3,), optional
        Expected plane normal.
    previous : tuple of numpy.ndarray, optional
        The previous step's (rotation, normal), for continuity.

    Returns
    -------
    HomographyDecomposition
        The chosen solution and the alternatives.
    """
    import cv2

    prior = np.asarray([0.0, 0.0, 1.0] if normal_prior is None else normal_prior, dtype=float)
    if prior.shape != (3,) or not np.all(np.isfinite(prior)) or np.linalg.norm(prior) == 0:
        raise GeometryError(f"normal_prior must be a finite non-zero 3-vector, got {normal_prior!r}")
    prior = prior / np.linalg.norm(prior)
    _, rotations, translations, normals = cv2.decomposeHomographyMat(np.ascontiguousarray(h, float),
                                                                    np.eye(3))
    alphas = depth_ratios(h, current_m, desired_m)
    sols = [(np.asarray(r, float), np.asarray(t, float).ravel(), np.asarray(n, float).ravel())
            for r, t, n in zip(rotations, translations, normals)]
    if len(sols) == 1 and np.linalg.norm(sols[0][1]) < 1e-12:
        cand = Candidate(sols[0][0], sols[0][1], prior, True, "pure rotation: H = R, n* unobservable")
        return HomographyDecomposition(sols[0][0], np.zeros(3), prior, alphas, h, (cand,),
                                       "pure rotation (x_f/d* = 0): normal set to the prior", True)
    candidates = []
    for r, t, n in sols:
        n = n / np.linalg.norm(n)
        desired_ok = bool(np.all(desired_m @ n > 0))
        current_ok = bool(np.all(current_m @ (r @ n) > 0))
        note = ("in front of both cameras" if desired_ok and current_ok else
                "fails visibility: n*^T m*_i <= 0 (points behind the desired camera)" if not desired_ok
                else "fails visibility: (R n*)^T m_i <= 0 (points behind the current camera)")
        candidates.append(Candidate(r, t, n, desired_ok and current_ok, note))
    candidates, reason, ambiguous = _choose(candidates, prior, previous)
    chosen = next(c for c in candidates if c.note.endswith("(chosen)"))
    return HomographyDecomposition(chosen.rotation, chosen.translation, chosen.normal, alphas, h,
                                   tuple(candidates), reason, ambiguous)


def homography_from_pixels(current: np.ndarray, desired: np.ndarray, camera: PinholeCamera, *,
                           normal_prior: np.ndarray | None = None,
                           previous: tuple[np.ndarray, np.ndarray] | None = None,
                           max_transfer_px: float = 5.0) -> HomographyDecomposition:
    """:func:`estimate_homography` then :func:`decompose_homography` (see both for the maths).

    Parameters
    ----------
    current : numpy.ndarray, shape (N, 2)
        Pixels now.
    desired : numpy.ndarray, shape (N, 2)
        Pixels at the goal.
    camera : PinholeCamera
        The camera model.
    normal_prior : numpy.ndarray, shape (3,), optional
        Expected plane normal.
    previous : tuple of numpy.ndarray, optional
        The previous step's (rotation, normal).
    max_transfer_px : float, optional
        Largest transfer error accepted (px).

    Returns
    -------
    HomographyDecomposition
        The decomposition.
    """
    fit = estimate_homography(current, desired, camera, max_transfer_px=max_transfer_px)
    m, m_star = (homogeneous_normalized(np.asarray(p, float), camera) for p in (current, desired))
    return decompose_homography(fit.euclidean, m, m_star, normal_prior=normal_prior, previous=previous)
