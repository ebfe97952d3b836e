//! Shared by the server's integration tests.

/// A small scene: a ball of ~500 particles in mid-air above a spherical obstacle.
pub const SCENE: &str = r#"
version = 1
name = "test ball"
[simulation]
particle_spacing = 0.02
time_step = 4e-4
[container]
size = 1.0
[[obstacle]]
shape = "sphere"
center = [0.0, -0.3, 0.0]
radius = 0.05
[[fluid]]
shape = "sphere"
center = [0.0, 0.2, 0.0]
radius = 0.1
"#;
