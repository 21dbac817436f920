// Stage 3 of stream compaction: the selected elements of every chunk write themselves, in index order, to
// their slots in the compact list, from the chunk's prefix on. A chunk with none (its prefix equals the
// next one's) reads nothing of the source: the arrays compacted are mostly unselected.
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
    let chunk = workgroup_linear(wid, nwg) * SCAN_WORKGROUP_SIZE + lid;
    if chunk >= params.count {
        return;
    }
    var slot = scratch[params.out_offset + chunk];
    var next = scratch[params.sums_offset];
    if chunk + 1u < params.count {
        next = scratch[params.out_offset + chunk + 1u];
    }
    let end = min(params.source_len, (chunk + 1u) * SCAN_CHUNK);
    for (var i = chunk * SCAN_CHUNK; i < end && slot < next; i = i + 1u) {
        let value = source[i];
        if predicate_holds(params.predicate, value, key.key) {
            if params.predicate == PREDICATE_TAKE_NONZERO {
                list[slot] = (i << REQUEST_FLAG_BITS) | value;
                source[i] = 0u;
            } else {
                list[slot] = i;
            }
            slot = slot + 1u;
        }
    }
}
