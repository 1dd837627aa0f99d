//! The point of a triangle nearest a query point, for closest-point and distance queries.

use glam::{DVec3, Vec3};

/// The point of triangle `(p0, p1, p2)` nearest `p` and its barycentric weights `(u, v)` of `p1` and
/// `p2` (the point is `(1 - u - v) p0 + u p1 + v p2`): [`closest_point_on_triangle_f64`] on the
/// widened inputs, rounded to f32.
pub fn closest_point_on_triangle(p: Vec3, p0: Vec3, p1: Vec3, p2: Vec3) -> (Vec3, f32, f32) {
    let (q, u, v) = closest_point_on_triangle_f64(p.as_dvec3(), p0.as_dvec3(), p1.as_dvec3(), p2.as_dvec3());
    (q.as_vec3(), u as f32, v as f32)
}

/// [`closest_point_on_triangle`] in f64, by the Voronoi regions of the corners, edges and face
/// (Ericson, *Real-Time Collision Detection*, 5.1.5). In f64 because the regions' tests are
/// differences of products of dot products, which cancel in f32 when `p` is far from a small
/// triangle, and because neighbouring triangles' distances must be told apart finer than f32 can
/// (two points 1e-4 apart on a sphere's neighbouring faces can be float32-equally near). Degenerate
/// triangles give a point of their segment or corner. Deterministic: the same inputs give the same
/// bits, so a tree and brute force agree on every distance.
pub fn closest_point_on_triangle_f64(p: DVec3, p0: DVec3, p1: DVec3, p2: DVec3) -> (DVec3, f64, f64) {
    let (ab, ac, ap) = (p1 - p0, p2 - p0, p - p0);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return (p0, 0.0, 0.0);
    }
    let bp = p - p1;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return (p1, 1.0, 0.0);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let s = d1 / (d1 - d3);
        return (p0 + ab * s, s, 0.0);
    }
    let cp = p - p2;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return (p2, 0.0, 1.0);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let s = d2 / (d2 - d6);
        return (p0 + ac * s, 0.0, s);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let s = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p1 + (p2 - p1) * s, 1.0 - s, s);
    }
    let sum = va + vb + vc;
    if sum.is_nan() || sum <= 0.0 || sum.is_infinite() {
        // A degenerate triangle that fell through every region (collinear corners): its nearest edge.
        return nearest_edge_point(p, p0, p1, p2);
    }
    let denom = 1.0 / sum;
    let (v, w) = (vb * denom, vc * denom);
    (p0 + ab * v + ac * w, v, w)
}

/// The nearest point of the three edges (for degenerate triangles).
fn nearest_edge_point(p: DVec3, p0: DVec3, p1: DVec3, p2: DVec3) -> (DVec3, f64, f64) {
    let seg = |a: DVec3, b: DVec3| {
        let d = b - a;
        let len2 = d.length_squared();
        let s = if len2 > 0.0 { ((p - a).dot(d) / len2).clamp(0.0, 1.0) } else { 0.0 };
        (a + d * s, s)
    };
    let (q01, s01) = seg(p0, p1);
    let (q02, s02) = seg(p0, p2);
    let (q12, s12) = seg(p1, p2);
    let cands = [(q01, s01, 0.0), (q02, 0.0, s02), (q12, 1.0 - s12, s12)];
    let mut best = cands[0];
    for c in &cands[1..] {
        if (c.0 - p).length_squared() < (best.0 - p).length_squared() {
            best = *c;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_point_finds_face_edge_and_corner_regions() {
        let (a, b, c) = (Vec3::ZERO, Vec3::X, Vec3::Y);
        let (q, u, v) = closest_point_on_triangle(Vec3::new(0.25, 0.25, 2.0), a, b, c);
        assert_eq!((q, u, v), (Vec3::new(0.25, 0.25, 0.0), 0.25, 0.25));
        let (q, ..) = closest_point_on_triangle(Vec3::new(0.5, -1.0, 0.0), a, b, c);
        assert_eq!(q, Vec3::new(0.5, 0.0, 0.0));
        let (q, u, v) = closest_point_on_triangle(Vec3::new(-1.0, -1.0, 1.0), a, b, c);
        assert_eq!((q, u, v), (a, 0.0, 0.0));
        let (q, u, v) = closest_point_on_triangle(Vec3::new(2.0, 2.0, 0.0), a, b, c);
        assert_eq!((q, u, v), (Vec3::new(0.5, 0.5, 0.0), 0.5, 0.5));
    }

    #[test]
    fn closest_point_matches_a_dense_sampling_of_the_triangle() {
        let (a, b, c) = (Vec3::new(0.1, -0.3, 0.2), Vec3::new(1.3, 0.2, -0.4), Vec3::new(-0.2, 0.9, 0.5));
        for k in 0..200 {
            let f = k as f32;
            let p = Vec3::new((f * 0.37).sin() * 2.0, (f * 0.71).cos() * 2.0, (f * 0.13).sin() * 2.0);
            let (q, u, v) = closest_point_on_triangle(p, a, b, c);
            assert!((a * (1.0 - u - v) + b * u + c * v - q).length() < 1e-5);
            let d = (q - p).length();
            for i in 0..=40 {
                for j in 0..=40 - i {
                    let (s, t) = (i as f32 / 40.0, j as f32 / 40.0);
                    let r = a * (1.0 - s - t) + b * s + c * t;
                    assert!(d <= (r - p).length() + 1e-5, "sample {r} is nearer {p} than {q}");
                }
            }
        }
    }

    #[test]
    fn degenerate_triangles_give_a_point_on_their_segment() {
        let (q, ..) = closest_point_on_triangle(Vec3::new(0.5, 1.0, 0.0), Vec3::ZERO, Vec3::X, Vec3::X * 2.0);
        assert!((q - Vec3::new(0.5, 0.0, 0.0)).length() < 1e-6);
    }
}
