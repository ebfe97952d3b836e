// Exclusive prefix sum of u32 in blocks of 256 (Hillis-Steele within a workgroup); each
// block's total goes to `block_sums`, which the next level scans the same way, and
// `add_offsets` adds the scanned totals back: any length in log_256 levels.

struct ScanParams {
    len: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(1) var<storage, read> scan_in: array<u32>;
@group(0) @binding(2) var<storage, read_write> scan_out: array<u32>;
@group(0) @binding(3) var<storage, read_write> block_sums: array<u32>;

var<workgroup> partial: array<u32, 256>;

@compute @workgroup_size(256)
fn scan_blocks(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let block = wid.y * nwg.x + wid.x;
    let i = block * 256u + lid;
    var value = 0u;
    if (i < params.len) {
        value = scan_in[i];
    }
    partial[lid] = value;
    workgroupBarrier();
    for (var offset = 1u; offset < 256u; offset = offset * 2u) {
        var left = 0u;
        if (lid >= offset) {
            left = partial[lid - offset];
        }
        workgroupBarrier();
        partial[lid] = partial[lid] + left;
        workgroupBarrier();
    }
    if (i < params.len) {
        scan_out[i] = partial[lid] - value;
    }
    if (lid == 255u) {
        block_sums[block] = partial[255];
    }
}

@group(0) @binding(4) var<storage, read> offsets: array<u32>;
@group(0) @binding(5) var<storage, read_write> scanned: array<u32>;

@compute @workgroup_size(256)
fn add_offsets(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let block = wid.y * nwg.x + wid.x;
    let i = block * 256u + lid;
    if (i < params.len) {
        scanned[i] = scanned[i] + offsets[block];
    }
}
