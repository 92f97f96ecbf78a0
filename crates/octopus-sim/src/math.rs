//! Scalar and 2-D vector types, and the few planar operations the force terms share.

/// The scalar type of the whole simulation.
pub type Real = f64;

/// A 2-D vector (nalgebra's, so the usual arithmetic and `norm` are available).
pub type Vec2 = nalgebra::Vector2<Real>;

/// Builds a [`Vec2`] from a `[x, y]` pair as stored in scenes.
#[inline]
pub fn v2(p: [Real; 2]) -> Vec2 {
    Vec2::new(p[0], p[1])
}

/// Rotates a vector by +90° (anticlockwise): `(x, y) -> (-y, x)`.
#[inline]
pub fn rot_ccw(v: Vec2) -> Vec2 {
    Vec2::new(-v.y, v.x)
}

/// Rotates a vector by −90° (clockwise): `(x, y) -> (y, -x)`.
#[inline]
pub fn rot_cw(v: Vec2) -> Vec2 {
    Vec2::new(v.y, -v.x)
}

/// The scalar 2-D cross product `a.x * b.y - b.x * a.y`.
#[inline]
pub fn cross(a: Vec2, b: Vec2) -> Real {
    a.x * b.y - b.x * a.y
}

/// Signed area of the quadrilateral `d, dt, tv, v` as half the cross product of its diagonals.
///
/// Positive when the corners run clockwise, which is the orientation of an arm pointing in +x
/// with its upper side on top (the 2006 convention).
#[inline]
pub fn quad_area(d: Vec2, dt: Vec2, tv: Vec2, v: Vec2) -> Real {
    0.5 * cross(tv - d, dt - v)
}

/// `Math.signum` semantics: zero (of either sign) maps to zero, unlike `f64::signum`.
#[inline]
pub fn sgn(x: Real) -> Real {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_square_clockwise_has_positive_area() {
        let a = quad_area(
            Vec2::new(0.0, 1.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.0, 0.0),
        );
        assert_eq!(a, 1.0);
    }

    #[test]
    fn rotations_are_inverse() {
        let v = Vec2::new(3.0, -2.0);
        assert_eq!(rot_cw(rot_ccw(v)), v);
        assert_eq!(rot_ccw(Vec2::new(1.0, 0.0)), Vec2::new(0.0, 1.0));
        assert_eq!(sgn(0.0), 0.0);
        assert_eq!(sgn(-0.0), 0.0);
        assert_eq!(sgn(-3.0), -1.0);
    }
}
