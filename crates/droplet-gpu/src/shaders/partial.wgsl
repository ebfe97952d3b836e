// One workgroup's (or the whole step's) figures: written by the force pass per workgroup,
// folded by the reduction (Partial in lib.rs, same layout). Concatenated in front of both.

struct Partial {
    max_speed: f32,
    max_density_error: f32,
    sum_density_error: f32,
    max_acceleration: f32,
    first_bad: u32,
    wall_clamps: u32,
    neighbours: u32,
    surface_particles: u32,
}
