// Stage 1 of stream compaction: exclusive prefix sum within each workgroup-sized block.
//
// Level 0 scans, per chunk of SCAN_CHUNK source elements, how many satisfy the predicate; level k > 0 scans
// the block totals of level k − 1.
// Each block writes its elements' exclusive prefixes to scratch[out_offset + i] and its total to
// scratch[sums_offset + block]. The top level has a single block, so its total is the number of elements
// the predicate selects (the count the host reads back). scan_add.wgsl then adds the scanned block totals
// back down the levels.

@group(0) @binding(0) var<uniform> params: ScanParams;
@group(0) @binding(1) var<uniform> key: CompactKey;
@group(0) @binding(2) var<storage, read_write> source: array<u32>;
@group(0) @binding(3) var<storage, read_write> scratch: array<u32>;

var<workgroup> partial: array<u32, SCAN_WORKGROUP_SIZE>;

@compute @workgroup_size(SCAN_WORKGROUP_SIZE)
fn main(
    @builtin(local_invocation_index) lid: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let block = workgroup_linear(wid, nwg);
    let i = block * SCAN_WORKGROUP_SIZE + lid;
    var value = 0u;
    if i < params.count {
        if params.from_source != 0u {
            let end = min(params.source_len, (i + 1u) * SCAN_CHUNK);
            for (var j = i * SCAN_CHUNK; j < end; j = j + 1u) {
                value = value + select(0u, 1u, predicate_holds(params.predicate, source[j], key.key));
            }
        } else {
            value = scratch[params.in_offset + i];
        }
    }
    // Hillis–Steele inclusive scan. Every invocation, in range or not, runs every iteration: the barriers
    // must be reached by the whole workgroup (out-of-range lanes carry 0).
    partial[lid] = value;
    workgroupBarrier();
    for (var offset = 1u; offset < SCAN_WORKGROUP_SIZE; offset = offset << 1u) {
        var add = 0u;
        if lid >= offset {
            add = partial[lid - offset];
        }
        // All reads of this round happen before any write of it.
        workgroupBarrier();
        partial[lid] = partial[lid] + add;
        workgroupBarrier();
    }
    let inclusive = partial[lid];
    if i < params.count {
        scratch[params.out_offset + i] = inclusive - value;
    }
    // Block 0 always reports, so an empty array still gets its count (0) written.
    let block_in_range = block == 0u || block * SCAN_WORKGROUP_SIZE < params.count;
    if lid == SCAN_WORKGROUP_SIZE - 1u && block_in_range {
        scratch[params.sums_offset + block] = inclusive;
    }
}
