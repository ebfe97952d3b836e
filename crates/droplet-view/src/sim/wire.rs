//! Wire conversions: the backend's state, and the walls and obstacles it was built with,
//! as protocol messages (`state`, `geometry`).

use super::Runner;
use crate::protocol::{
    BoxState, GeometryMessage, GeometryType, GravityState, ParamsState, SolidShape, SolverState,
    StateMessage, StateType, WallModel,
};
use droplet::boundary::Solid;
use droplet::setup::BoundarySetup;
use droplet::{CubeBox, Params, StepReport};

impl Runner {
    /// The current state message.
    pub fn state(&self) -> StateMessage {
        let b = &*self.backend;
        let report = b.last_report();
        let params = b.params();
        StateMessage {
            kind: StateType::State,
            scene: self.scene_name.clone(),
            title: self
                .scene
                .file
                .name
                .clone()
                .unwrap_or_else(|| self.scene_name.clone()),
            particles: b.len(),
            step: b.step_count(),
            time: b.time(),
            steps_per_second: self.rates.steps_per_second,
            sim_rate: self.rates.sim_rate,
            speed: self.pace.speed(),
            density_error: report.max_density_error,
            pressure_solver: params.pressure_solver,
            solver: solver_state(&report),
            max_speed: report.max_speed,
            cfl_time_step: report.cfl_time_step,
            paused: self.paused,
            gravity: GravityState {
                mode: self.gravity_name,
                vector: b.gravity().into(),
            },
            container: box_state(b.container()),
            params: params_state(params, self.scene.file.simulation.particle_spacing),
            color: self.color,
            compact: self.compact,
            center_of_mass: b.diagnostics().center_of_mass,
            generation: self.generation,
            controls_applied: self.controls_applied,
            last_error: self.last_error.clone(),
        }
    }

    /// The walls and solids of the current build.
    pub fn geometry(&self) -> GeometryMessage {
        geometry_message(self.generation, self.boundary.as_ref())
    }
}

/// What an iterative pressure solver did in the step of `report` (`None` for the others).
fn solver_state(report: &StepReport) -> Option<SolverState> {
    report.density_solve.map(|d| SolverState {
        divergence_iterations: report.divergence_solve.map_or(0, |v| v.iterations),
        density_iterations: d.iterations,
        density_solve_error: d.error,
    })
}

/// The box and its pose.
fn box_state(b: &CubeBox) -> BoxState {
    BoxState {
        center: b.center.into(),
        half_size: b.half_size,
        quaternion: b.orientation.to_array(),
        angular_velocity: b.angular_velocity.into(),
    }
}

/// The live parameters; `particle_spacing` is the scene's.
fn params_state(p: &Params, particle_spacing: f32) -> ParamsState {
    ParamsState {
        surface_tension: p.surface_tension,
        viscosity: p.viscosity,
        stiffness: p.stiffness,
        time_step: p.time_step,
        surface_tension_method: p.surface_tension_method,
        particle_spacing,
        support_radius: p.support_radius,
    }
}

/// The `geometry` message of build `generation` (planes and no solids without a
/// boundary).
fn geometry_message(generation: u64, boundary: Option<&BoundarySetup>) -> GeometryMessage {
    GeometryMessage {
        kind: GeometryType::Geometry,
        generation,
        walls: boundary.map_or(WallModel::Planes, |b| b.walls),
        solids: boundary
            .map(|b| b.solids.iter().map(solid_shape).collect())
            .unwrap_or_default(),
    }
}

/// A solid as the page draws it (in the box's frame).
fn solid_shape(s: &Solid) -> SolidShape {
    match s {
        Solid::Box {
            center,
            half_extents,
        } => SolidShape::Box {
            center: (*center).into(),
            half_extents: (*half_extents).into(),
        },
        Solid::Sphere { center, radius } => SolidShape::Sphere {
            center: (*center).into(),
            radius: *radius,
        },
        Solid::Cylinder {
            center,
            axis,
            radius,
            half_height,
        } => SolidShape::Cylinder {
            center: (*center).into(),
            axis: (*axis).into(),
            radius: *radius,
            half_height: *half_height,
        },
        Solid::Mesh(m) => SolidShape::Mesh {
            vertices: m.vertices().iter().map(|&v| v.into()).collect(),
            triangles: m.triangles().to_vec(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenes::SceneList;
    use droplet::Scene;
    use droplet::backend::Threads;

    fn runner(tag: &str, text: &str) -> Runner {
        // One folder per test: the scan below must not read another test's half-written file.
        let dir =
            std::env::temp_dir().join(format!("droplet-view-wire-{}-{tag}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(format!("{tag}.toml"));
        std::fs::write(&path, text).unwrap();
        let mut scenes = SceneList::scan(&dir);
        let scene = Scene::load(&path).unwrap();
        scenes.push(&path, &scene);
        Runner::new(
            scenes,
            tag.into(),
            scene,
            None,
            (Threads::Count(1), Default::default()),
        )
        .unwrap()
    }

    #[test]
    fn the_state_reports_the_solver_and_dfsph_iterations() {
        for (solver, iterative) in [("muller2003", false), ("dfsph", true)] {
            let mut runner = runner(
                solver,
                &format!(
                    "version = 1\n[simulation]\nparticle_spacing = 0.03\n[solver]\npressure = \"{solver}\"\n\
                     [[fluid]]\nshape = \"box\"\nmin = [-0.5, -0.5, -0.5]\nmax = [-0.2, 0.0, 0.0]\n"
                ),
            );
            for _ in 0..3 {
                runner.backend.step().unwrap();
            }
            let state = runner.state();
            assert_eq!(
                droplet::validation::solver_name(state.pressure_solver),
                solver
            );
            assert_eq!(state.step, 3);
            assert_eq!(state.particles, runner.backend.len());
            match state.solver {
                Some(s) if iterative => {
                    // A falling column compresses: the density solve iterates and converges.
                    assert!(s.density_iterations >= 1, "{s:?}");
                    assert!(s.density_solve_error <= 1e-3, "{s:?}");
                }
                None if !iterative => {}
                other => panic!("{solver}: solver state {other:?}"),
            }
        }
    }

    /// The geometry comes from the setup the server built: the scene's walls and solids.
    #[test]
    fn the_geometry_is_the_scenes_walls_and_obstacles() {
        let obstacles = runner(
            "obstacles",
            "version = 1\n[simulation]\nparticle_spacing = 0.03\n[boundary]\nwalls = \"particles\"\n\
             [[obstacle]]\nshape = \"sphere\"\ncenter = [0.0, -0.3, 0.0]\nradius = 0.05\n\
             [[fluid]]\nshape = \"sphere\"\ncenter = [0.0, 0.2, 0.0]\nradius = 0.1\n",
        );
        let g = obstacles.geometry();
        assert_eq!(g.generation, 1);
        assert_eq!(g.walls, WallModel::Particles);
        assert_eq!(
            g.solids,
            vec![SolidShape::Sphere {
                center: [0.0, -0.3, 0.0],
                radius: 0.05
            }]
        );
        let plain = runner(
            "plain",
            "version = 1\n[simulation]\nparticle_spacing = 0.03\n[[fluid]]\nshape = \"sphere\"\n\
             center = [0.0, 0.2, 0.0]\nradius = 0.1\n",
        );
        let g = plain.geometry();
        assert_eq!((g.walls, g.solids.len()), (WallModel::Planes, 0));
    }
}
