//! The end of a step: the adaptive time step, symplectic Euler with the walls, and the
//! health checks that turn a blow-up into a report.

use super::{BlowUp, GHOST_ID_FLAG, Simulation, StepReport};
use crate::Real;
use crate::container::BoxFrame;
use crate::coupling::Coupling;
use crate::neighbours::CHUNK;
use crate::solver::{SolveReport, dfsph};
use rayon::prelude::*;

impl Simulation {
    /// The adaptive time step, if enabled: the CFL bound ([`Params::cfl_time_step`]), the
    /// force bound $0.25\sqrt{h / a_{max}}$ (Monaghan 1992) with the current speeds and
    /// the last step's accelerations, and the viscous bound
    /// ([`Params::viscous_time_step`]), clamped to the configured range. With
    /// `speed_within_step` (DFSPH's sub-step, after its force pass) it bounds the speed the
    /// step will reach, $|v + \Delta t\,a|$ with this step's non-pressure $a$ and the last
    /// step's $\Delta t$ (as BK17's implementation in SPlisHSPlasH does): a falling or
    /// impacting particle's speed grows within the step. Both maxima are over the owned
    /// particles of every process (`coupling`), so a decomposed run takes the step one
    /// process would.
    pub(super) fn adapt_time_step(&mut self, speed_within_step: bool, coupling: &mut dyn Coupling) {
        if self.params.adaptive_time_step.is_some() {
            let p = &self.particles;
            let dt = if speed_within_step {
                self.params.time_step
            } else {
                0.0
            };
            // Over the particles this process owns (no ghost), then over all processes.
            let v_max = (&p.v, &p.acceleration, &p.ids)
                .into_par_iter()
                .with_min_len(4 * CHUNK)
                .map(|(v, a, id)| {
                    if id & GHOST_ID_FLAG == 0 {
                        (*v + dt * *a).length()
                    } else {
                        0.0
                    }
                })
                .reduce(|| 0.0, Real::max);
            let [v_max, a_max] = coupling.max([v_max, self.max_acceleration]);
            if let Some(a) = self.params.adapted_time_step(v_max, a_max) {
                self.params.time_step = a;
            }
        }
    }

    /// Stage 4: symplectic Euler $v \mathrel{+}= \Delta t\,a$, $x \mathrel{+}= \Delta t\,v$,
    /// then the box walls; also the health checks and diagnostics of the step.
    pub(super) fn integrate(
        &mut self,
        density_solve: Option<SolveReport>,
        divergence_solve: Option<SolveReport>,
    ) -> Result<StepReport, BlowUp> {
        let dt = self.params.time_step;
        self.container.advance(dt);
        let frame: BoxFrame = self.container.frame().widened(self.wall_offset());
        let rho_0 = self.params.rest_density;
        let container = self.container;
        let boundary = self.boundary.as_deref().filter(|b| !b.solids().is_empty());
        // The safety net puts a leaked particle a tenth of a support radius outside.
        let margin = 0.1 * self.params.support_radius;
        let p = &mut self.particles;
        // Per particle: (speed, compression, first non-finite slot, safety-net corrections,
        // |a|, wall clamps); a ghost (GHOST_ID_FLAG) counts as a resting, healthy particle.
        let (max_speed, max_density_error, bad, corrections, max_acceleration, clamped) =
            (&mut p.x, &mut p.v, &p.acceleration, &p.density, &p.ids)
                .into_par_iter()
                .enumerate()
                .with_min_len(CHUNK)
                .map(|(i, (x, v, a, rho, id))| {
                    let a_len = a.length();
                    *v += dt * *a;
                    *x += dt * *v;
                    let clamped = frame.collide(x, v);
                    let corrected = boundary.is_some_and(|b| b.push_out(&container, margin, x, v));
                    let finite = x.is_finite() && v.is_finite();
                    if id & GHOST_ID_FLAG != 0 {
                        return (0.0, 0.0, usize::MAX, 0, 0.0, 0);
                    }
                    (
                        v.length(),
                        (*rho - rho_0).max(0.0) / rho_0,
                        if finite { usize::MAX } else { i },
                        corrected as usize,
                        a_len,
                        clamped as usize,
                    )
                })
                .reduce(
                    || (0.0, 0.0, usize::MAX, 0, 0.0, 0),
                    |a, b| {
                        (
                            a.0.max(b.0),
                            a.1.max(b.1),
                            a.2.min(b.2),
                            a.3 + b.3,
                            a.4.max(b.4),
                            a.5 + b.5,
                        )
                    },
                );
        self.max_acceleration = max_acceleration;
        self.step += 1;
        self.time += dt as f64;
        let cfl = self.params.cfl_time_step(max_speed);
        let density = &self.particles.density;
        let average_density_error = dfsph::deterministic_mean(density.len(), |i| {
            ((density[i] - rho_0).max(0.0) / rho_0) as f64
        }) as Real;
        let report = StepReport {
            max_speed,
            max_density_error,
            average_density_error,
            time_step: dt,
            density_solve,
            divergence_solve,
            cfl_exceeded: dt > cfl,
            cfl_time_step: cfl,
            boundary_corrections: corrections,
            wall_clamps: clamped,
        };
        self.last_report = report;
        self.check_health(bad, &report)?;
        Ok(report)
    }

    /// Stops on non-finite state or a particle that crosses more than a support radius in
    /// one step (the neighbour search and the kernels can no longer follow it).
    fn check_health(&self, bad: usize, report: &StepReport) -> Result<(), BlowUp> {
        let dt = self.params.time_step;
        let h = self.params.support_radius;
        let cause = |runaway: bool| {
            self.params
                .blow_up_cause(report.cfl_exceeded, report.max_speed, runaway)
        };
        let p = &self.particles;
        if bad != usize::MAX {
            return Err(BlowUp::non_finite(
                (self.step, self.time),
                p.ids[bad],
                p.x[bad],
                p.v[bad],
                cause(false),
            ));
        }
        if report.max_speed * dt > h {
            let slot = (p.v.iter().zip(&p.ids))
                .position(|(v, id)| id & GHOST_ID_FLAG == 0 && v.length() * dt > h)
                .unwrap_or(0);
            return Err(BlowUp::runaway(
                (self.step, self.time),
                p.ids[slot],
                p.v[slot].length(),
                (dt, h),
                cause(true),
            ));
        }
        Ok(())
    }
}
