"""One parametric description of the five peg/hole pairs.

Every peg is a prism over a convex cross-section polygon (metres, in the plane
of the hole, centred on the polygon's centroid). The hole is the same polygon
grown outward by half the clearance on every face (mitred corners), so that
"hole size minus peg size" equals the clearance across any pair of faces.

The box with the hole is built from convex pieces that leave a true cavity:
for each edge of the hole polygon, the region of the outer square that lies
between the rays from the centroid through the edge's two vertices and outside
the edge's line. Each such region is an intersection of convex sets (a wedge
narrower than pi, the square, a half-plane), hence convex, and together they
tile the square minus the hole. A bottom slab closes the cavity.

Meshes are returned as OBJ text wrapped in Drake's ``InMemoryMesh`` so no
files are written at build time.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common import MemoryFile
from pydrake.geometry import Convex, InMemoryMesh

SHAPES = ("round", "square", "triangular", "semicircular", "hexagonal")
ROUND_SIDES = 32  # polygon sides used for the round peg
ARC_SIDES = 16  # polygon sides used for the semicircle's arc


def cross_section(shape: str, size: float) -> np.ndarray:
    """Peg cross-section, (N, 2) counter-clockwise vertices in metres, centroid at 0.

    ``size`` is the diameter (round, semicircular), the side (square,
    triangular) or the distance across flats (hexagonal).
    """
    if shape == "round":
        angles = 2 * np.pi * np.arange(ROUND_SIDES) / ROUND_SIDES
        # Apothem size/2, so that the polygon's flats are the nominal diameter.
        radius = size / 2 / np.cos(np.pi / ROUND_SIDES)
        vertices = radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    elif shape == "square":
        h = size / 2
        vertices = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    elif shape == "triangular":
        radius = size / np.sqrt(3)
        angles = np.pi / 2 + 2 * np.pi * np.arange(3) / 3
        vertices = radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    elif shape == "semicircular":
        angles = np.linspace(0.0, np.pi, ARC_SIDES + 1)
        vertices = size / 2 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    elif shape == "hexagonal":
        radius = size / np.sqrt(3)
        angles = 2 * np.pi * np.arange(6) / 6
        vertices = radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    else:
        raise ValueError(f"peg.shape: unknown shape {shape!r}; expected one of {SHAPES}")
    return vertices - polygon_centroid(vertices)


def polygon_centroid(vertices: np.ndarray) -> np.ndarray:
    """Area centroid of a simple polygon given counter-clockwise (N, 2) vertices."""
    x, y = vertices[:, 0], vertices[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6 * area)


def offset_polygon(vertices: np.ndarray, distance: float) -> np.ndarray:
    """Moves every edge of a convex CCW polygon outward by ``distance`` (mitred)."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    # Vertex i joins edge i-1 and edge i; the mitred vertex moves along the
    # bisector of their normals by distance / cos(half the turn angle).
    n_prev, n_next = np.roll(normals, 1, axis=0), normals
    bisector = n_prev + n_next
    bisector /= np.linalg.norm(bisector, axis=1, keepdims=True)
    cos_half = np.sum(bisector * n_next, axis=1)
    return vertices + bisector * (distance / cos_half)[:, None]


def _ray_to_square(direction: np.ndarray, half_width: float) -> np.ndarray:
    """Where the ray from the origin along ``direction`` leaves the square."""
    return direction * (half_width / np.max(np.abs(direction)))


def square(half_width: float) -> np.ndarray:
    """The box's outline, [-w, w]^2, as (4, 2) counter-clockwise vertices."""
    return half_width * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


def _square_corners_between(a: np.ndarray, b: np.ndarray, half_width: float) -> list[np.ndarray]:
    """Corners of ``square(half_width)`` strictly inside the CCW angle from direction a to b (< pi), CCW."""
    corners = []
    angle_a = np.arctan2(a[1], a[0])
    span = (np.arctan2(b[1], b[0]) - angle_a) % (2 * np.pi)
    for c in square(half_width):
        rel = (np.arctan2(c[1], c[0]) - angle_a) % (2 * np.pi)
        if 0 < rel < span:
            corners.append((rel, c))
    return [c for _, c in sorted(corners, key=lambda rc: rc[0])]


def hole_wall_pieces(hole: np.ndarray, half_width: float) -> list[np.ndarray]:
    """Convex polygons (CCW, (K, 2)) tiling the square [-w, w]^2 minus ``hole``."""
    if np.max(np.abs(hole)) >= half_width:
        raise ValueError("box.size: the box is too small for the hole")
    pieces = []
    for i in range(len(hole)):
        a, b = hole[i], hole[(i + 1) % len(hole)]
        outer = [_ray_to_square(b, half_width)]
        outer += reversed(_square_corners_between(a, b, half_width))
        outer.append(_ray_to_square(a, half_width))
        # a -> b runs clockwise around the piece (it lies outside the edge), so
        # the listed loop is reversed to make the piece counter-clockwise.
        pieces.append(np.array([a, b, *outer])[::-1])
    return pieces


def prism_obj(polygon: np.ndarray, z_min: float, z_max: float) -> str:
    """OBJ text of the prism over a convex CCW polygon between two heights."""
    n = len(polygon)
    lines = [f"v {x:.9g} {y:.9g} {z_min:.9g}" for x, y in polygon]
    lines += [f"v {x:.9g} {y:.9g} {z_max:.9g}" for x, y in polygon]
    lines.append("f " + " ".join(str(i + 1) for i in reversed(range(n))))
    lines.append("f " + " ".join(str(n + i + 1) for i in range(n)))
    for i in range(n):
        j = (i + 1) % n
        lines.append(f"f {i + 1} {j + 1} {n + j + 1} {n + i + 1}")
    return "\n".join(lines) + "\n"


def convex_prism(polygon: np.ndarray, z_min: float, z_max: float, name: str) -> Convex:
    """A Drake ``Convex`` shape for the prism, from an in-memory OBJ."""
    text = prism_obj(polygon, z_min, z_max)
    mesh = InMemoryMesh(mesh_file=MemoryFile(text, ".obj", name))
    return Convex(mesh)


@dataclasses.dataclass(frozen=True)
class PegHoleGeometry:
    """Cross-sections of one pair (metres, hole frame: origin at the hole's top centre)."""

    peg: np.ndarray
    hole: np.ndarray
    wall_pieces: tuple[np.ndarray, ...]


def make_peg_hole(shape: str, size: float, clearance: float, box_size: float) -> PegHoleGeometry:
    """Builds the cross-sections of a peg/hole pair from the shared description."""
    if not 0 < clearance < size:
        raise ValueError(f"peg.clearance: {clearance} m must lie in (0, peg.size={size})")
    peg = cross_section(shape, size)
    hole = offset_polygon(peg, clearance / 2)
    return PegHoleGeometry(peg, hole, tuple(hole_wall_pieces(hole, box_size / 2)))
