"""§10 rasteriser on known polygons and against a literal per-pixel crossing test; §10.4 metrics."""
import unittest

import numpy as np

import osmi_test_util  # noqa: F401
from metrics import iou, miou, precision_at
from raster import rasterize, to_pixels, vertices_to_mask


def literal_even_odd(poly, h, w):
    """The §10.3 rule written as a plain double loop over pixels and edges."""
    mask = np.zeros((h, w), dtype=bool)
    n = len(poly)
    for r in range(h):
        for c in range(w):
            x, y = c + 0.5, r + 0.5
            count = 0
            for i in range(n):
                xa, ya = poly[i]
                xb, yb = poly[(i + 1) % n]
                if (ya > y) != (yb > y) and x < xa + (y - ya) * (xb - xa) / (yb - ya):
                    count += 1
            mask[r, c] = count % 2 == 1
    return mask


class RasterTest(unittest.TestCase):
    def test_axis_aligned_rectangle(self):
        m = rasterize([(2, 1), (6, 1), (6, 4), (2, 4)], 8, 8)
        want = np.zeros((8, 8), dtype=bool)
        want[1:4, 2:6] = True
        np.testing.assert_array_equal(m, want)

    def test_half_open_rule_at_pixel_centres(self):
        # Edges exactly through pixel centres: left edge x = 2.5 includes column 2 (x_(1) <= c+0.5),
        # right edge x = 5.5 excludes column 5 (c+0.5 < x_(2)); top y = 1.5 includes row 1, bottom
        # y = 3.5 excludes row 3 ((y_a > y) != (y_b > y)).
        m = rasterize([(2.5, 1.5), (5.5, 1.5), (5.5, 3.5), (2.5, 3.5)], 6, 8)
        want = np.zeros((6, 8), dtype=bool)
        want[1:3, 2:5] = True
        np.testing.assert_array_equal(m, want)

    def test_orientation_does_not_matter(self):
        poly = np.array([(1.2, 0.7), (9.4, 2.1), (6.3, 8.8), (0.4, 5.5)])
        np.testing.assert_array_equal(rasterize(poly, 10, 12), rasterize(poly[::-1], 10, 12))

    def test_bowtie_overlap_is_even_odd(self):
        poly = [(0, 0), (8, 8), (8, 0), (0, 8)]  # self-intersecting: two triangles meeting at (4, 4)
        m = rasterize(poly, 8, 8)
        np.testing.assert_array_equal(m, literal_even_odd(poly, 8, 8))
        self.assertTrue(m[4, 7] and m[4, 0] and not m[0, 4] and not m[7, 4])
        # a doubly covered region (pentagram core) is a hole under even-odd
        star = [(10 + 9 * np.cos(a), 10 + 9 * np.sin(a)) for a in np.pi / 2 + np.arange(5) * 4 * np.pi / 5]
        s = rasterize(star, 20, 20)
        self.assertFalse(s[10, 10])
        self.assertTrue(s[15, 10])  # inside the arm pointing to +y (tip at (10, 19))
        np.testing.assert_array_equal(s, literal_even_odd(star, 20, 20))

    def test_degenerate_polygons_are_empty(self):
        self.assertFalse(rasterize([(1, 1), (5, 5), (3, 3)], 8, 8).any())      # collinear
        self.assertFalse(rasterize([(2, 2)] * 10, 8, 8).any())                   # one point
        self.assertFalse(rasterize([(1, 1), (6, 6)], 8, 8).any())                # two vertices

    def test_random_polygons_match_literal_rule(self):
        rng = np.random.default_rng(3)
        for trial in range(20):
            h, w = 13, 17
            pts = rng.uniform(-2, 19, size=(10, 2))
            if trial % 2:  # snap to the half-pixel grid to hit the tie cases
                pts = np.round(pts * 2) / 2
            np.testing.assert_array_equal(rasterize(pts, h, w), literal_even_odd(pts, h, w))

    def test_vertices_to_mask_scales_u_by_width(self):
        uv = np.array([[0.25, 0.5], [0.75, 0.5], [0.75, 1.0], [0.25, 1.0]], dtype=np.float32)
        np.testing.assert_allclose(to_pixels(uv, 8, 4), [[2, 2], [6, 2], [6, 4], [2, 4]])
        m = vertices_to_mask(uv, 4, 8)
        self.assertEqual(m.shape, (4, 8))
        self.assertEqual(int(m.sum()), 8)
        self.assertTrue(m[2:4, 2:6].all())

    def test_bad_shape(self):
        with self.assertRaisesRegex(ValueError, "polygon must be \\[n, 2\\]"):
            rasterize(np.zeros((4, 3)), 4, 4)


class MetricsTest(unittest.TestCase):
    def test_iou(self):
        a = np.zeros((4, 4), bool)
        b = np.zeros((4, 4), bool)
        a[:2] = True
        b[1:3] = True
        self.assertAlmostEqual(iou(a, b), 4 / 12)
        self.assertEqual(iou(a, a), 1.0)
        self.assertEqual(iou(np.zeros((3, 3)), np.zeros((3, 3))), 1.0)  # empty union
        with self.assertRaisesRegex(ValueError, "shapes differ"):
            iou(a, np.zeros((3, 4), bool))

    def test_miou_and_strict_precision(self):
        ious = [0.5, 0.7, 0.71, 0.2]
        self.assertAlmostEqual(miou(ious), 0.5275)
        self.assertEqual(precision_at(ious, 0.5), 0.5)    # 0.5 itself does not exceed 0.5
        self.assertEqual(precision_at(ious, 0.7), 0.25)
        with self.assertRaisesRegex(ValueError, "no samples"):
            miou([])


if __name__ == "__main__":
    unittest.main()
