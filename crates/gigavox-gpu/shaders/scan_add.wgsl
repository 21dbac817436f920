// Stage 2 of stream compaction: turns block-local prefixes of level k into global ones by adding the
// (already global) exclusive prefix of their block from level k + 1. Run from the top level down.

@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(3) var<storage, read_write> scratch: array<u32>;

@compute @workgroup_size(SCAN_WORKGROUP_SIZE)
fn main(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let block = workgroup_linear(wid, nwg);
    let i = block * SCAN_WORKGROUP_SIZE + lid;
    if i >= params.count {
        return;
    }
    scratch[params.out_offset + i] = scratch[params.out_offset + i] + scratch[params.in_offset + block];
}
