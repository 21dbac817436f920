// Stage 3 of stream compaction: every selected element writes itself to its slot in the compact list.
//
// PREDICATE_EQUALS_KEY (timestamps == frame): the list entry is the element's index.
// PREDICATE_TAKE_NONZERO (request flags): the entry is `index << REQUEST_FLAG_BITS | flags`, and the flags
// are cleared here, so the next frame starts with none set without a separate clearing pass over the array.

@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(1) var<uniform> key: CompactKey;
@group(0) @binding(2) var<storage, read_write> source: array<u32>;
@group(0) @binding(3) var<storage, read_write> scratch: array<u32>;
@group(0) @binding(4) var<storage, read_write> list: array<u32>;

@compute @workgroup_size(SCAN_WORKGROUP_SIZE)
fn main(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let i = workgroup_linear(wid, nwg) * SCAN_WORKGROUP_SIZE + lid;
    if i >= params.count {
        return;
    }
    let value = source[i];
    if !predicate_holds(params.predicate, value, key.key) {
        return;
    }
    let slot = scratch[params.out_offset + i];
    if params.predicate == PREDICATE_TAKE_NONZERO {
        list[slot] = (i << REQUEST_FLAG_BITS) | value;
        source[i] = 0u;
    } else {
        list[slot] = i;
    }
}
