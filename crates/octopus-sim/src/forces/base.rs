//! The base pair: two nodes kinematically constrained to diametrically opposite points of a
//! circle, driven by the net tangential force.
//!
//! The state is `(θ, ω)`. `F_tan = (F_U0 − F_L0) · τ̂` with `τ̂` the anticlockwise tangent at the
//! upper node (the description's `F1·τ1 − F2·τ2` with both tangents drawn along `τ̂`, which is the
//! torque of a rigid diameter); `α = atan2(F_tan, r)`, divided by the upper base node's mass in
//! the legacy model.

use crate::bodies::Bodies;
use crate::laws::BaseLaw;
use crate::math::{rot_ccw, Vec2};

/// The base circle and its law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Base {
    /// Circle centre (the midpoint of the scene's base pair).
    pub center: Vec2,
    /// Radius (half the base width).
    pub radius: f64,
    /// Angle of the upper base node in the scene's geometry.
    pub theta0: f64,
    /// Upper base particle.
    pub upper: usize,
    /// Lower base particle.
    pub lower: usize,
    /// Law of the angular acceleration.
    pub law: BaseLaw,
}

impl Base {
    /// The base of a pair of nodes at `upper` and `lower`.
    pub fn new(upper_pos: Vec2, lower_pos: Vec2, upper: usize, lower: usize, law: BaseLaw) -> Self {
        let center = (upper_pos + lower_pos) * 0.5;
        let u = upper_pos - center;
        Base {
            center,
            radius: u.norm(),
            theta0: u.y.atan2(u.x),
            upper,
            lower,
            law,
        }
    }

    /// Positions and velocities of the upper and lower base particles for angle `theta` and
    /// angular velocity `omega`: `[p_upper, p_lower, v_upper, v_lower]`.
    #[inline]
    pub fn placement(&self, theta: f64, omega: f64) -> [Vec2; 4] {
        let u = Vec2::new(theta.cos(), theta.sin()) * self.radius;
        let vu = rot_ccw(u) * omega;
        [self.center + u, self.center - u, vu, -vu]
    }

    /// Places both base particles for angle `theta` and angular velocity `omega`.
    #[inline]
    pub fn place(&self, theta: f64, omega: f64, b: &mut Bodies) {
        let [pu, pl, vu, vl] = self.placement(theta, omega);
        b.pos[self.upper] = pu;
        b.pos[self.lower] = pl;
        b.vel[self.upper] = vu;
        b.vel[self.lower] = vl;
    }

    /// The angular acceleration from the net forces on both base particles.
    #[inline]
    pub fn angular_acceleration(&self, b: &Bodies) -> f64 {
        self.alpha(
            b.pos[self.upper],
            b.force[self.upper],
            b.force[self.lower],
            b.inv_mass[self.upper],
        )
    }

    /// The angular acceleration with the upper particle at `upper_pos`, net forces
    /// `upper_force` and `lower_force`, and the upper particle's reciprocal mass.
    #[inline]
    pub fn alpha(
        &self,
        upper_pos: Vec2,
        upper_force: Vec2,
        lower_force: Vec2,
        inv_mass: f64,
    ) -> f64 {
        let t = rot_ccw(upper_pos - self.center);
        let tn = t.norm();
        let tangent = if tn > 0.0 { t / tn } else { t };
        let f_tan = (upper_force - lower_force).dot(&tangent);
        let alpha = f_tan.atan2(self.radius);
        match self.law {
            BaseLaw::Atan2 => alpha,
            BaseLaw::Atan2PerMass => alpha * inv_mass,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base(law: BaseLaw) -> (Base, Bodies) {
        let mut b = Bodies::new(vec![2.0, 1.0]);
        let base = Base::new(Vec2::new(0.0, 1.0), Vec2::new(0.0, 0.0), 0, 1, law);
        base.place(base.theta0, 0.0, &mut b);
        (base, b)
    }

    #[test]
    fn base_geometry_and_placement() {
        let (base, b) = base(BaseLaw::Atan2);
        assert_eq!(base.center, Vec2::new(0.0, 0.5));
        assert_eq!(base.radius, 0.5);
        assert_eq!(base.theta0, std::f64::consts::FRAC_PI_2);
        assert!((b.pos[0] - Vec2::new(0.0, 1.0)).norm() < 1e-15);
        assert!((b.pos[1] - Vec2::new(0.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn opposite_tangential_forces_add_up_as_a_torque() {
        for (law, div) in [(BaseLaw::Atan2, 1.0), (BaseLaw::Atan2PerMass, 2.0)] {
            let (base, mut b) = base(law);
            // Upper node pushed in -x (anticlockwise about the centre), lower node in +x.
            b.force[0] = Vec2::new(-0.3, 0.0);
            b.force[1] = Vec2::new(0.3, 0.0);
            let alpha = base.angular_acceleration(&b);
            assert!((alpha - 0.6f64.atan2(0.5) / div).abs() < 1e-15);
            // A pure translation of both nodes gives no rotation.
            b.force[1] = Vec2::new(-0.3, 0.0);
            assert_eq!(base.angular_acceleration(&b), 0.0);
        }
    }

    #[test]
    fn velocities_are_tangential_and_opposite() {
        let (base, mut b) = base(BaseLaw::Atan2);
        base.place(0.0, 2.0, &mut b);
        assert!((b.vel[0] - Vec2::new(0.0, 1.0)).norm() < 1e-15);
        assert_eq!(b.vel[1], -b.vel[0]);
    }
}
