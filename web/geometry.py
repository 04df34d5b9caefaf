"""Meshes and frame conversions for the 3D view: pure numpy, no viser.

The viser world *is* local NED from the pad (x north, y east, z down), with the scene's
up direction set to ``-z`` (:data:`WORLD_UP`). :func:`world_from_ned` is the one place
where NED meets the scene; because the axes coincide it only checks and casts, and a
change of world frame would be made there and nowhere else.

Meshes are built along their own ``+x`` axis (tail at ``x = 0``, nose tip at ``x = L``: the
drawn rocket stands on its tail at the estimated position, so an enlarged rocket stands on the
pad instead of through it, and the trail leaves from its tail) and turned onto the rocket axis with
:func:`rotation_between`. Triangles wind counter-clockwise seen from outside, so a
closed mesh has a positive signed volume (:func:`signed_volume_m3`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from estimator.math import quaternion as quat

FloatArray = NDArray[np.float64]
IndexArray = NDArray[np.uint32]

WORLD_UP = "-z"
"""``set_up_direction`` argument: NED's up is ``-z``."""


def world_from_ned(pos_ned_m: ArrayLike) -> NDArray[np.float32]:
    """Scene coordinates (m) of NED positions from the pad, shape ``(..., 3)``.

    Implements: p_world = p_ned (the world frame is NED; up = -z, see :data:`WORLD_UP`).
    Quaternions need no conversion either: a node's ``wxyz`` is ``q_nb`` itself.
    """
    p = np.asarray(pos_ned_m, dtype=np.float64)
    if p.shape[-1:] != (3,):
        raise ValueError(f"pos_ned_m: expected shape (..., 3), got {p.shape}")
    return p.astype(np.float32)


def rotation_between(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Smallest rotation ``q`` with ``rotate(q, â) = b̂`` (unit quaternion, scalar first).

    Implements: q = normalize([1 + â·b̂, â × b̂]); for â = -b̂ a half turn about an axis
    perpendicular to â.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if a.shape != (3,) or b.shape != (3,) or not (na > 0 and nb > 0 and np.isfinite(na * nb)):
        raise ValueError(f"rotation_between: need two finite non-zero 3-vectors, got {a} and {b}")
    a, b = a / na, b / nb
    c = float(a @ b)
    if c < -1.0 + 1e-9:
        helper = np.eye(3)[int(np.argmin(np.abs(a)))]
        axis = np.cross(a, helper)
        return np.concatenate([[0.0], axis / np.linalg.norm(axis)])
    return quat.normalize(np.concatenate([[1.0 + c], np.cross(a, b)]))


def lathe(profile_xr: ArrayLike, *, segments: int = 32) -> tuple[FloatArray, IndexArray]:
    """Surface of revolution about ``+x`` of a profile of ``(x, r)`` points.

    The profile runs from the tail to the nose; a point with ``r = 0`` closes the surface
    on the axis. Returns ``vertices (P·S, 3)`` and ``faces (2·(P-1)·S, 3)``.

    Implements: v(k, j) = (x_k, r_k cos θ_j, r_k sin θ_j), θ_j = 2πj/S; quad (k, k+1, j, j+1)
    split into two triangles wound so that the normal (v1 - v0) × (v2 - v0) points outwards.
    """
    prof = np.asarray(profile_xr, dtype=np.float64)
    if prof.ndim != 2 or prof.shape[1] != 2 or len(prof) < 2 or np.any(prof[:, 1] < 0):
        raise ValueError(f"lathe: profile must be (P>=2, 2) with r >= 0, got shape {prof.shape}")
    if segments < 3:
        raise ValueError(f"lathe: segments must be >= 3, got {segments}")
    theta = 2.0 * np.pi * np.arange(segments) / segments
    x = np.repeat(prof[:, 0], segments)
    r = np.repeat(prof[:, 1], segments)
    t = np.tile(theta, len(prof))
    vertices = np.stack([x, r * np.cos(t), r * np.sin(t)], axis=1)
    k = np.arange(len(prof) - 1)[:, None]
    j = np.arange(segments)[None, :]
    a0 = k * segments + j
    a1 = k * segments + (j + 1) % segments
    b0 = a0 + segments
    b1 = a1 + segments
    tri1 = np.stack([a0, a1, b0], axis=-1).reshape(-1, 3)
    tri2 = np.stack([a1, b1, b0], axis=-1).reshape(-1, 3)
    faces = np.concatenate([tri1, tri2]).astype(np.uint32)
    return vertices, faces


def signed_volume_m3(vertices: ArrayLike, faces: ArrayLike) -> float:
    """Signed volume of a closed triangle mesh (positive when wound outwards).

    Implements: V = Σ_f (v0 · (v1 × v2)) / 6 (divergence theorem).
    """
    v = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    return float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0)


@dataclass(frozen=True, slots=True)
class RocketMesh:
    """The rocket's parts in the mesh frame (``+x`` = nose), metres."""

    body: tuple[FloatArray, IndexArray]
    nose: tuple[FloatArray, IndexArray]
    fins: tuple[FloatArray, IndexArray]
    length_m: float
    diameter_m: float

    def merged(self) -> tuple[FloatArray, IndexArray]:
        """All parts as one mesh (for the single-colour ghost)."""
        vertices, faces, offset = [], [], 0
        for v, f in (self.body, self.nose, self.fins):
            vertices.append(v)
            faces.append(f + offset)
            offset += len(v)
        return np.concatenate(vertices), np.concatenate(faces).astype(np.uint32)


def rocket_mesh(
    *,
    length_m: float = 2.0,
    diameter_m: float = 0.1,
    nose_length_m: float = 0.4,
    fin_count: int = 4,
    fin_root_m: float = 0.25,
    fin_tip_m: float = 0.10,
    fin_span_m: float = 0.12,
    fin_sweep_m: float = 0.12,
    segments: int = 32,
) -> RocketMesh:
    """Body tube, tangent-ogive nose cone and trapezoidal fins along ``+x``.

    The tail is at the origin, the nose tip at ``x = length_m``; fin 0 lies in the ``+y`` half plane.

    Implements: tangent ogive r(s) = sqrt(ρ² - s²) + R - ρ with ρ = (R² + L²) / (2R),
    s from the shoulder (r = R) to the tip (s = L, r = 0).
    """
    if not (0 < nose_length_m < length_m and diameter_m > 0 and fin_count >= 0):
        raise ValueError(
            f"rocket_mesh: need 0 < nose_length_m ({nose_length_m}) < length_m ({length_m}), "
            f"diameter_m > 0 ({diameter_m}), fin_count >= 0 ({fin_count})"
        )
    radius = 0.5 * diameter_m
    tail_x = 0.0
    shoulder_x = length_m - nose_length_m
    body = lathe(
        [(tail_x, 0.0), (tail_x, radius), (shoulder_x, radius), (shoulder_x, 0.0)], segments=segments
    )

    rho = (radius**2 + nose_length_m**2) / (2.0 * radius)
    s = np.linspace(0.0, nose_length_m, 12)
    r = np.sqrt(np.maximum(rho**2 - s**2, 0.0)) + radius - rho
    r[-1] = 0.0
    nose_profile = np.concatenate(
        [[[shoulder_x, 0.0]], np.stack([shoulder_x + s, np.maximum(r, 0.0)], axis=1)]
    )
    nose = lathe(nose_profile, segments=segments)

    fin_vertices, fin_faces = [], []
    for i in range(fin_count):
        phi = 2.0 * np.pi * i / fin_count
        radial = np.array([0.0, np.cos(phi), np.sin(phi)])
        root_a = tail_x + 0.02 * length_m
        outline = [
            (root_a, radius),
            (root_a + fin_root_m, radius),
            (root_a + fin_sweep_m + fin_tip_m, radius + fin_span_m),
            (root_a + fin_sweep_m, radius + fin_span_m),
        ]
        base = len(fin_vertices) * 4
        fin_vertices.append(np.array([[x, 0.0, 0.0] + rr * radial for x, rr in outline]))
        fin_faces.append(np.array([[0, 1, 2], [0, 2, 3]]) + base)
    fins = (
        np.concatenate(fin_vertices) if fin_vertices else np.zeros((0, 3)),
        np.concatenate(fin_faces).astype(np.uint32) if fin_faces else np.zeros((0, 3), np.uint32),
    )
    return RocketMesh(body=body, nose=nose, fins=fins, length_m=length_m, diameter_m=diameter_m)


def cone_mesh(*, length_m: float = 1.0, segments: int = 32) -> tuple[FloatArray, IndexArray]:
    """Open cone with its apex at the origin, opening along ``+x``, base radius = length.

    Scaled by ``(1, tan α, tan α)`` it is the cone of half-angle α about ``+x``.
    """
    return lathe([(0.0, 0.0), (length_m, length_m)], segments=segments)


def cone_scale(half_angle_deg: float) -> tuple[float, float, float]:
    """Per-axis scale turning :func:`cone_mesh` into a cone of the given half-angle.

    Implements: radius/length = tan α, α clipped to [0.1°, 80°].
    """
    k = float(np.tan(np.radians(np.clip(half_angle_deg, 0.1, 80.0))))
    return (1.0, k, k)
