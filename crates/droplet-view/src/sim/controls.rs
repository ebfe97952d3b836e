//! Validation of the page's controls: every value is checked against its bounds before
//! anything changes, and the error is a message for the client. The bounds are defined
//! here once (docs/stream-format.md lists them; the pace's are `protocol::MIN_SPEED` and
//! `MAX_SPEED`, shared with `droplet view --speed`). The library's own scene checks
//! (`Scene::validate`: stiffness and time step positive, viscosity and surface tension
//! not negative) are inline there, with no definition to share; these agree with them and
//! add upper bounds for live changes.

use crate::protocol::{MAX_SPEED, MIN_SPEED};
use droplet::Params;
use glam::{Quat, Vec3A};

/// Largest |g| of the `gravity` control (m/s^2).
pub(crate) const MAX_GRAVITY: f32 = 1000.0;
/// Largest |omega| of the `box_angular_velocity` control (rad/s).
pub(crate) const MAX_ANGULAR_SPEED: f32 = 100.0;

/// The range of one parameter of the `params` control: finite, `> 0` (or `>= 0`) and
/// at most `max`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Bound {
    /// The control's key.
    pub name: &'static str,
    /// Whether 0 is excluded.
    pub positive: bool,
    /// Largest value.
    pub max: f32,
}

impl Bound {
    /// Whether `v` lies in the range.
    pub fn contains(&self, v: f32) -> bool {
        v.is_finite() && v <= self.max && if self.positive { v > 0.0 } else { v >= 0.0 }
    }

    /// `v` if given and in range; `None` if not given.
    fn check(&self, v: Option<f32>) -> Result<Option<f32>, String> {
        match v {
            Some(v) if !self.contains(v) => {
                let lower = if self.positive { "> 0" } else { ">= 0" };
                Err(format!(
                    "{} = {v} is not valid: must be finite, {lower} and <= {}",
                    self.name, self.max
                ))
            }
            v => Ok(v),
        }
    }
}

/// Surface tension coefficient (N/m).
pub(crate) const SURFACE_TENSION: Bound = Bound {
    name: "surface_tension",
    positive: false,
    max: 1000.0,
};
/// Dynamic viscosity (Pa s).
pub(crate) const VISCOSITY: Bound = Bound {
    name: "viscosity",
    positive: false,
    max: 1000.0,
};
/// Stiffness (m^2/s^2).
pub(crate) const STIFFNESS: Bound = Bound {
    name: "stiffness",
    positive: true,
    max: 1.0e8,
};
/// Time step (s).
pub(crate) const TIME_STEP: Bound = Bound {
    name: "time_step",
    positive: true,
    max: 0.01,
};

fn finite3(v: [f32; 3]) -> Option<Vec3A> {
    let v = Vec3A::from(v);
    v.is_finite().then_some(v)
}

/// The optional vector of the `gravity` control.
pub(crate) fn gravity_vector(vector: Option<[f32; 3]>) -> Result<Option<Vec3A>, String> {
    vector
        .map(|v| {
            finite3(v)
                .filter(|v| v.length() <= MAX_GRAVITY)
                .ok_or_else(|| {
                    format!("gravity vector must be three finite numbers, |g| <= {MAX_GRAVITY}")
                })
        })
        .transpose()
}

/// The `camera_up` vector: non-zero and finite (the backend normalises it).
pub(crate) fn camera_up(up: [f32; 3]) -> Result<Vec3A, String> {
    finite3(up)
        .filter(|v| v.length_squared() > 0.0)
        .ok_or_else(|| "camera_up must be a non-zero vector of finite numbers".into())
}

/// The `box_rotation` quaternion: finite and not all zero (the backend normalises it).
pub(crate) fn orientation(quaternion: [f32; 4]) -> Result<Quat, String> {
    let q = Quat::from_array(quaternion);
    if q.is_finite() && quaternion.iter().any(|&c| c != 0.0) {
        Ok(q)
    } else {
        Err("quaternion must be four finite numbers, not all zero".into())
    }
}

/// The `box_angular_velocity` vector (rad/s).
pub(crate) fn angular_velocity(omega: [f32; 3]) -> Result<Vec3A, String> {
    finite3(omega)
        .filter(|w| w.length() <= MAX_ANGULAR_SPEED)
        .ok_or_else(|| {
            format!("omega must be three finite numbers, |omega| <= {MAX_ANGULAR_SPEED} rad/s")
        })
}

/// The values of a `params` control; `None` leaves a parameter as it is.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct ParamChanges {
    /// N/m.
    pub surface_tension: Option<f32>,
    /// Pa s.
    pub viscosity: Option<f32>,
    /// m^2/s^2.
    pub stiffness: Option<f32>,
    /// s.
    pub time_step: Option<f32>,
    /// The surface tension method.
    pub surface_tension_method: Option<droplet::surface::SurfaceTensionMethod>,
}

impl ParamChanges {
    /// `current` with the changes, all checked before any is made.
    pub fn applied_to(&self, current: &Params) -> Result<Params, String> {
        let surface_tension = SURFACE_TENSION.check(self.surface_tension)?;
        let viscosity = VISCOSITY.check(self.viscosity)?;
        let stiffness = STIFFNESS.check(self.stiffness)?;
        let time_step = TIME_STEP.check(self.time_step)?;
        let mut p = *current;
        p.surface_tension = surface_tension.unwrap_or(p.surface_tension);
        p.viscosity = viscosity.unwrap_or(p.viscosity);
        p.stiffness = stiffness.unwrap_or(p.stiffness);
        p.time_step = time_step.unwrap_or(p.time_step);
        p.surface_tension_method = self
            .surface_tension_method
            .unwrap_or(p.surface_tension_method);
        Ok(p)
    }
}

/// Checks a pace for the `speed` control and `--speed`.
pub(crate) fn check_speed(speed: f64) -> Result<(), String> {
    if (MIN_SPEED..=MAX_SPEED).contains(&speed) {
        Ok(())
    } else {
        Err(format!(
            "speed {speed} is not valid: give simulated seconds per wall-clock second in \
             [{MIN_SPEED}, {MAX_SPEED}] (1 = real time), or null to run as fast as possible"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_are_all_checked_before_any_changes() {
        let current = Params::default();
        let changes = ParamChanges {
            viscosity: Some(2.0),
            time_step: Some(0.02),
            ..ParamChanges::default()
        };
        let e = changes.applied_to(&current).unwrap_err();
        assert_eq!(
            e,
            "time_step = 0.02 is not valid: must be finite, > 0 and <= 0.01"
        );
        let p = ParamChanges {
            viscosity: Some(2.0),
            surface_tension: Some(0.0),
            ..ParamChanges::default()
        }
        .applied_to(&current)
        .unwrap();
        assert_eq!((p.viscosity, p.surface_tension), (2.0, 0.0));
        assert_eq!(p.stiffness, current.stiffness);
        assert!(
            ParamChanges {
                stiffness: Some(0.0),
                ..ParamChanges::default()
            }
            .applied_to(&current)
            .unwrap_err()
            .contains("> 0")
        );
    }

    #[test]
    fn the_bounds_include_their_ends_as_documented() {
        for b in [SURFACE_TENSION, VISCOSITY, STIFFNESS, TIME_STEP] {
            assert!(b.contains(b.max), "{}", b.name);
            assert!(!b.contains(b.max * 1.0001), "{}", b.name);
            assert_eq!(b.contains(0.0), !b.positive, "{}", b.name);
            assert!(!b.contains(f32::NAN) && !b.contains(-1.0), "{}", b.name);
        }
        assert!(gravity_vector(Some([0.0, -MAX_GRAVITY, 0.0])).is_ok());
        assert!(gravity_vector(Some([0.0, -1001.0, 0.0])).is_err());
        assert!(gravity_vector(Some([f32::NAN, 0.0, 0.0])).is_err());
        assert_eq!(gravity_vector(None), Ok(None));
        assert!(angular_velocity([0.0, MAX_ANGULAR_SPEED, 0.0]).is_ok());
        assert!(angular_velocity([0.0, 101.0, 0.0]).is_err());
        assert!(check_speed(MIN_SPEED).is_ok() && check_speed(MAX_SPEED).is_ok());
        assert!(check_speed(0.0).is_err() && check_speed(f64::NAN).is_err());
    }

    #[test]
    fn vectors_and_quaternions_must_be_finite_and_not_zero() {
        assert!(camera_up([0.0, 0.0, 0.0]).is_err());
        assert!(camera_up([0.0, f32::INFINITY, 0.0]).is_err());
        assert_eq!(camera_up([0.0, 2.0, 0.0]), Ok(Vec3A::new(0.0, 2.0, 0.0)));
        assert!(orientation([0.0; 4]).is_err());
        assert!(orientation([f32::NAN, 0.0, 0.0, 1.0]).is_err());
        // Not normalised here: the backend does it.
        assert_eq!(
            orientation([0.0, 0.0, 0.0, 2.0]),
            Ok(Quat::from_xyzw(0.0, 0.0, 0.0, 2.0))
        );
    }
}
