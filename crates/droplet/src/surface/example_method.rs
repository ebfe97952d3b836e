//! A test-only surface-tension method, added the way docs/adding-a-method.md describes:
//! a variant of [`super::SurfaceTensionMethod`], one arm in its `model()`, and a
//! [`super::SurfaceStage`] in a file of its own. The force is a pairwise spring
//! $f_{ij} = -\sigma V_i V_j W(r_{ij}) (x_i - x_j) / h^4$ (antisymmetric, so it conserves
//! momentum), as a force density $f_i / V_i$.

use super::{SurfaceInput, SurfaceSettings, SurfaceStage};
use crate::kernel::Poly6;
use glam::Vec3A;

/// The test-only pairwise spring.
#[derive(Clone, Debug)]
pub struct ExamplePairwise;

impl SurfaceStage for ExamplePairwise {
    fn boxed_clone(&self) -> Box<dyn SurfaceStage> {
        Box::new(self.clone())
    }

    fn compute(
        &mut self,
        input: &SurfaceInput,
        _settings: &SurfaceSettings,
        force: &mut [Vec3A],
        flag: &mut [u8],
    ) {
        let h = input.support_radius;
        let poly6 = Poly6::new(h);
        let scale = input.surface_tension / (h * h * h * h);
        let (x, volume) = (input.positions, input.volumes);
        for (i, (f, acts)) in force.iter_mut().zip(flag.iter_mut()).enumerate() {
            let mut sum = Vec3A::ZERO;
            for j in input.neighbours.others(i) {
                let d = x[i] - x[j];
                sum -= volume[j] * poly6.value_r2(d.length_squared()) * d;
            }
            *f = scale * sum;
            *acts = (sum != Vec3A::ZERO) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::container::CubeBox;
    use crate::simulation::{GravityMode, Params, Simulation};
    use crate::surface::SurfaceTensionMethod;
    use glam::Vec3A;

    fn blob(method: SurfaceTensionMethod, sigma: f32) -> Simulation {
        let s = 0.02;
        let x: Vec<Vec3A> = (0..512)
            .map(|k| Vec3A::new((k % 8) as f32, (k / 8 % 8) as f32, (k / 64) as f32) * s)
            .map(|p| p - Vec3A::splat(3.5 * s))
            .collect();
        let params = Params {
            surface_tension: sigma,
            surface_tension_method: method,
            viscosity: 1.0,
            ..Params::default()
        };
        let n = x.len();
        Simulation::new(
            params,
            CubeBox::new(Vec3A::ZERO, 1.0),
            GravityMode::Off,
            x,
            vec![Vec3A::ZERO; n],
        )
        .expect("one velocity per position")
    }

    fn spread(sim: &Simulation) -> f64 {
        let c = sim.center_of_mass();
        let c = Vec3A::new(c[0] as f32, c[1] as f32, c[2] as f32);
        sim.positions()
            .iter()
            .map(|p| (*p - c).length() as f64)
            .sum::<f64>()
            / sim.len() as f64
    }

    /// The added method runs through the engine: it pulls the cube together (the mean
    /// distance from the centre shrinks against the run without it) and, being pairwise,
    /// keeps the total momentum at zero.
    #[test]
    fn an_added_method_runs_and_conserves_momentum() {
        let mut with = blob(SurfaceTensionMethod::ExamplePairwise, 50.0);
        let mut without = blob(SurfaceTensionMethod::ExamplePairwise, 0.0);
        for _ in 0..200 {
            with.step().expect("stable");
            without.step().expect("stable");
        }
        let flagged = with.surface_flags().iter().filter(|&&f| f != 0).count();
        assert!(flagged > 0, "the stage's flags reach the engine");
        let (a, b) = (spread(&with), spread(&without));
        assert!(a < 0.99 * b, "spread with {a} m, without {b} m");
        let p = with.momentum();
        let scale = with.params.particle_mass as f64 * with.len() as f64 * 0.01;
        for k in 0..3 {
            assert!(p[k].abs() < 1e-4 * scale, "momentum {p:?} kg m/s");
        }
    }
}
