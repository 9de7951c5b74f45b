import numpy as np
import pytest

from vt_drake.geometry import SHAPES, cross_section, make_peg_hole, offset_polygon, prism_obj


def area(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


def edge_lines(p):
    """Unit outward normals and offsets of each edge: n·x = c."""
    e = np.roll(p, -1, axis=0) - p
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.sum(n * p, axis=1)


def is_convex_ccw(p):
    e = np.roll(p, -1, axis=0) - p
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    return np.all(cross > -1e-15)


@pytest.mark.parametrize("shape", SHAPES)
def test_pieces_tile_the_box_minus_the_hole(shape):
    g = make_peg_hole(shape, 0.025, 0.002, 0.12)
    assert all(is_convex_ccw(piece) and area(piece) > 0 for piece in g.wall_pieces)
    assert area(g.hole) + sum(area(piece) for piece in g.wall_pieces) == pytest.approx(0.12**2, rel=1e-12)
    # Every piece lies outside the hole: no vertex strictly inside it.
    n, c = edge_lines(g.hole)
    for piece in g.wall_pieces:
        inside = np.all(piece @ n.T < c - 1e-9, axis=1)
        assert not inside.any()


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("clearance", [0.001, 0.002])
def test_every_hole_face_is_half_the_clearance_out(shape, clearance):
    g = make_peg_hole(shape, 0.025, clearance, 0.12)
    n_peg, c_peg = edge_lines(g.peg)
    n_hole, c_hole = edge_lines(g.hole)
    np.testing.assert_allclose(n_hole, n_peg, atol=1e-12)
    np.testing.assert_allclose(c_hole - c_peg, clearance / 2, atol=1e-12)


def test_cross_sections_are_centred_and_sized():
    for shape in SHAPES:
        p = cross_section(shape, 0.025)
        # Independent of the shoelace formula the code uses: a triangle fan from vertex 0.
        a, b = p[1:-1] - p[0], p[2:] - p[0]
        areas = (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]) / 2
        centroids = (p[0] + p[1:-1] + p[2:]) / 3
        np.testing.assert_allclose(areas @ centroids / areas.sum(), 0, atol=1e-12)
    square = cross_section("square", 0.025)
    assert np.ptp(square[:, 0]) == pytest.approx(0.025)


def test_offset_of_a_square_is_mitred():
    square = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    np.testing.assert_allclose(offset_polygon(square, 0.5), square * 1.5)


def test_prism_obj_has_all_vertices_and_faces():
    text = prism_obj(np.array([[0, 0], [1, 0], [0, 1]], dtype=float), -1.0, 2.0)
    assert sum(line.startswith("v ") for line in text.splitlines()) == 6
    assert sum(line.startswith("f ") for line in text.splitlines()) == 5


def test_bad_shape_and_clearance_are_named():
    with pytest.raises(ValueError, match="peg.shape"):
        cross_section("oval", 0.02)
    with pytest.raises(ValueError, match="peg.clearance"):
        make_peg_hole("square", 0.02, 0.0, 0.12)
    with pytest.raises(ValueError, match="box.size"):
        make_peg_hole("square", 0.02, 0.002, 0.02)
