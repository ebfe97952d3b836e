//! The container: a cube box with reflecting walls that may be rotated at any time
//! (the seed's rotating box).
//!
//! The box is described by its centre, half edge length, an orientation quaternion and
//! an angular velocity (rad/s, world frame). A particle is tested in the box frame,
//! `y = R^T (x - c)`; a component beyond the wall is clamped back onto the wall and the
//! normal component of the velocity *relative to the moving wall* is reflected and scaled
//! by the restitution coefficient. Clamping (not just reflecting) is what guarantees that
//! no particle ever leaves, also when the walls sweep through particles while turning.

use crate::Real;
use glam::{Quat, Vec3A};

/// A cube box with reflecting walls; see the module docs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CubeBox {
    /// Centre of the box (m).
    pub center: Vec3A,
    /// Half of the edge length (m).
    pub half_size: Real,
    /// Orientation (box frame to world frame).
    pub orientation: Quat,
    /// Angular velocity in the world frame (rad/s); the box turns about its centre.
    pub angular_velocity: Vec3A,
    /// Fraction of the normal relative speed kept on a wall hit, in [0, 1].
    pub restitution: Real,
}

impl CubeBox {
    /// An axis-aligned box of the given edge length (m) centred at `center`.
    pub fn new(center: Vec3A, edge_length: Real) -> Self {
        Self {
            center,
            half_size: 0.5 * edge_length,
            orientation: Quat::IDENTITY,
            angular_velocity: Vec3A::ZERO,
            restitution: 0.5,
        }
    }

    /// Turns the box by its angular velocity over `dt` seconds.
    pub fn advance(&mut self, dt: Real) {
        let w = self.angular_velocity;
        let angle = w.length() * dt;
        if angle > 0.0 {
            let turn = Quat::from_axis_angle(w.normalize().into(), angle);
            self.orientation = (turn * self.orientation).normalize();
        }
    }

    /// Whether `x` lies inside the closed box.
    pub fn contains(&self, x: Vec3A) -> bool {
        let y = self.orientation.inverse() * (x - self.center);
        y.abs().max_element() <= self.half_size * (1.0 + 1e-5)
    }

    /// Pre-computed rotation for the per-particle collision of one step.
    pub fn frame(&self) -> BoxFrame {
        BoxFrame {
            to_box: glam::Mat3A::from_quat(self.orientation.inverse()),
            to_world: glam::Mat3A::from_quat(self.orientation),
            center: self.center,
            half_size: self.half_size,
            angular_velocity: self.angular_velocity,
            restitution: self.restitution,
        }
    }
}

/// A [`CubeBox`] with its rotation matrices, ready for [`BoxFrame::collide`].
#[derive(Clone, Copy, Debug)]
pub struct BoxFrame {
    to_box: glam::Mat3A,
    to_world: glam::Mat3A,
    center: Vec3A,
    half_size: Real,
    angular_velocity: Vec3A,
    restitution: Real,
}

impl BoxFrame {
    /// The same frame with walls `margin` (m) farther out: the clamp of boundary-particle
    /// walls acts at the particles' layer, not at the box plane half a spacing inside it.
    pub fn widened(mut self, margin: Real) -> Self {
        self.half_size += margin;
        self
    }

    /// Calls `f(d, n, w)` for each wall closer than `range` to `x`, with the distance `d`
    /// (m, 0 on or beyond the wall), the wall's outward unit normal `n` and the wall's
    /// velocity `w` at `x` (world frame).
    #[inline(always)]
    pub fn for_each_near_wall(&self, x: Vec3A, range: Real, mut f: impl FnMut(Real, Vec3A, Vec3A)) {
        let r = x - self.center;
        let y = self.to_box * r;
        let l = self.half_size;
        let w = self.angular_velocity.cross(r);
        for k in 0..3 {
            let axis = self.to_world.col(k);
            let d_plus = l - y[k];
            if d_plus < range {
                f(d_plus.max(0.0), axis, w);
            }
            let d_minus = l + y[k];
            if d_minus < range {
                f(d_minus.max(0.0), -axis, w);
            }
        }
    }

    /// Clamps `x` into the box and reflects the normal component of the velocity relative
    /// to the wall, `u = v - omega x (x - c)`, with the restitution coefficient. Returns
    /// whether the particle was outside (and so moved).
    #[inline(always)]
    pub fn collide(&self, x: &mut Vec3A, v: &mut Vec3A) -> bool {
        let r = *x - self.center;
        let y = self.to_box * r;
        let l = self.half_size;
        if y.abs().max_element() <= l {
            return false;
        }
        let wall_velocity = self.angular_velocity.cross(r);
        let mut u = self.to_box * (*v - wall_velocity);
        let mut y = y;
        for k in 0..3 {
            if y[k] > l {
                y[k] = l;
                if u[k] > 0.0 {
                    u[k] *= -self.restitution;
                }
            } else if y[k] < -l {
                y[k] = -l;
                if u[k] < 0.0 {
                    u[k] *= -self.restitution;
                }
            }
        }
        let r_new = self.to_world * y;
        *x = self.center + r_new;
        *v = self.to_world * u + self.angular_velocity.cross(r_new);
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_particle_leaving_through_a_wall_is_put_back_and_reflected() {
        let mut b = CubeBox::new(Vec3A::ZERO, 2.0);
        b.restitution = 0.5;
        let f = b.frame();
        let mut x = Vec3A::new(1.2, 0.0, 0.0);
        let mut v = Vec3A::new(2.0, 1.0, 0.0);
        assert!(f.collide(&mut x, &mut v));
        assert_eq!(x, Vec3A::new(1.0, 0.0, 0.0));
        assert_eq!(v, Vec3A::new(-1.0, 1.0, 0.0));
    }

    #[test]
    fn a_rotated_box_clamps_in_its_own_frame() {
        let mut b = CubeBox::new(Vec3A::new(1.0, 0.0, 0.0), 2.0);
        b.orientation = Quat::from_rotation_z(std::f32::consts::FRAC_PI_4);
        // The box corner direction (1,0,0) in the box frame is now along (1,1,0)/sqrt 2;
        // a point at distance 1.2 along world x lies outside the rotated box.
        let f = b.frame();
        let mut x = Vec3A::new(2.2, 0.0, 0.0) + Vec3A::new(0.0, 0.9, 0.0);
        let mut v = Vec3A::ZERO;
        assert!(!b.contains(x));
        f.collide(&mut x, &mut v);
        assert!(b.contains(x), "{x}");
    }

    #[test]
    fn advancing_turns_by_omega_dt() {
        let mut b = CubeBox::new(Vec3A::ZERO, 1.0);
        b.angular_velocity = Vec3A::new(0.0, 0.0, 1.0);
        for _ in 0..100 {
            b.advance(0.01);
        }
        let angle = b.orientation.angle_between(Quat::IDENTITY);
        assert!((angle - 1.0).abs() < 1e-4, "{angle}");
    }
}
