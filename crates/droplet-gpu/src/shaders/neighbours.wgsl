// The particles of the row of three cells around cell c along x, at offsets dy and dz
// along y and z, as the range [x, y) in cell order (adjacent cells along x are contiguous);
// empty where the row is outside the grid. Uses the including shader's `counts` and
// `starts`. Concatenated after common.wgsl in front of the density and force shaders.
fn row_range(c: vec3<i32>, dy: i32, dz: i32) -> vec2<u32> {
    let d = dims();
    let cy = c.y + dy;
    let cz = c.z + dz;
    if (cy < 0 || cy >= d.y || cz < 0 || cz >= d.z) {
        return vec2<u32>(0u, 0u);
    }
    let first = cell_index(vec3<i32>(max(c.x - 1, 0), cy, cz));
    let last = cell_index(vec3<i32>(min(c.x + 1, d.x - 1), cy, cz));
    return vec2<u32>(starts[first], starts[last] + counts[last]);
}
