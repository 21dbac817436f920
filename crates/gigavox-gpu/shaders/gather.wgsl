// The ray order of a still's feedback: for each entry of a compacted list (tiles, slots or requests, in
// index order) the first pixel whose stopped ray needed it, which the ray caster recorded with atomicMin
// in `first` (NO_PIXEL where none). The entry's key is written to `keys`, and `first` is reset to
// NO_PIXEL, so the next pass starts clean without a pass over the whole array. The host sorts the list by
// these keys (stably: ties keep index order).

@group(0) @binding(0) var<uniform> params: GatherParams;
// The compaction's scratch, whose word params.count_index is the list's length.
@group(0) @binding(1) var<storage, read> counts: array<u32>;
@group(0) @binding(2) var<storage, read> list: array<u32>;
@group(0) @binding(3) var<storage, read_write> first: array<u32>;
@group(0) @binding(4) var<storage, read_write> keys: array<u32>;

@compute @workgroup_size(SCAN_WORKGROUP_SIZE)
fn main(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let i = workgroup_linear(wid, nwg) * SCAN_WORKGROUP_SIZE + lid;
    if i >= counts[params.count_index] {
        return;
    }
    let element = params.first_offset + (list[i] >> params.shift);
    keys[params.key_offset + i] = first[element];
    first[element] = NO_PIXEL;
}
