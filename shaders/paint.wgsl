// What a window's frame takes from the stepper without reading the beads back: each bead's
// instance as the sphere shader reads it (centre, radius, the value it is coloured by; five
// f32s) written into a vertex buffer, a histogram of the values for the colour range (the
// largest value's bits in levels[0], 256 bins of value · 255 / largest after it), and the
// beads' sums (torques, work, dissipation) and counts (contacts, films) added up by blocks
// of 256 beads. The host reads the histogram and the blocks' sums.

struct Paint {
    // the stepper's cell, m
    cell: f32,
    n: u32,
    // invocations in a row of a two-dimensional dispatch
    row: u32,
    // 0: speed |v|, 1: angular speed |ω|, 2: region index (1B … 3F)
    by: u32,
    // the chamber's radius and length, m, for the regions
    radius: f32,
    length: f32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> paint: Paint;
@group(0) @binding(1) var<storage, read> cells: array<vec4<i32>>;
// xyz: the offset within the cell, w: the radius
@group(0) @binding(2) var<storage, read> offsets: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> velocities: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> spins: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read_write> instances: array<f32>;
@group(0) @binding(6) var<storage, read_write> levels: array<atomic<u32>>;
// the stepper's sums, two vec4 a bead, and the guards it has seen (z, w: contacts and films
// in half-units), one a bead
@group(0) @binding(7) var<storage, read> sums: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read> seen: array<vec4<f32>>;
// three vec4 a block of 256 beads: its two sums, then its seen
@group(0) @binding(9) var<storage, read_write> blocks: array<vec4<f32>>;

fn bead(id: vec3<u32>) -> u32 {
    return id.x + id.y * paint.row;
}

// The region of `render::snapshot` (`analysis::regions`): three rings of equal empty-chamber
// area by three axial thirds, beyond the wall in the outer ring, beyond the ends in the end
// thirds.
fn region(p: vec3<f32>) -> f32 {
    let r2 = (p.y * p.y + p.z * p.z) / (paint.radius * paint.radius);
    var ring = 2.0;
    if (r2 < 1.0 / 3.0) {
        ring = 0.0;
    } else if (r2 < 2.0 / 3.0) {
        ring = 1.0;
    }
    let third = min(max(floor(p.x / paint.length * 3.0), 0.0), 2.0);
    return 3.0 * ring + third;
}

@compute @workgroup_size(64)
fn instances_of_beads(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= paint.n) {
        return;
    }
    let o = offsets[i];
    let p = vec3<f32>(cells[i].xyz) * paint.cell + o.xyz;
    var value = length(velocities[i].xyz);
    if (paint.by == 1u) {
        value = length(spins[i].xyz);
    } else if (paint.by == 2u) {
        value = region(p);
    }
    // At the bead's index in the input (its id, `cells[i].w`), whatever slot the stepper's
    // sorting has put it in: the instances come in the order the host's copy draws them.
    let k = 5u * u32(cells[i].w);
    instances[k] = p.x;
    instances[k + 1u] = p.y;
    instances[k + 2u] = p.z;
    instances[k + 3u] = o.w;
    instances[k + 4u] = value;
    // Non-negative floats order as their bits do.
    atomicMax(&levels[0], bitcast<u32>(value));
}

@compute @workgroup_size(64)
fn histogram(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    let largest = bitcast<f32>(atomicLoad(&levels[0]));
    if (i >= paint.n || largest <= 0.0) {
        return;
    }
    let scale = 255.0 / largest;
    let bin = min(u32(instances[5u * i + 4u] * scale), 255u);
    atomicAdd(&levels[1u + bin], 1u);
}

// A block's sums in 16 runs of 16 beads, the runs then added (pairwise, so a block's f32 sum
// errs by a few 2^-24 of its magnitude); the order is fixed, so every run gives the same bits.
@compute @workgroup_size(64)
fn block_sums(@builtin(global_invocation_id) id: vec3<u32>) {
    let b = id.x;
    let first = 256u * b;
    if (first >= paint.n) {
        return;
    }
    var total = array<vec4<f32>, 3>(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
    for (var r = 0u; r < 16u; r++) {
        var run = array<vec4<f32>, 3>(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
        let start = first + 16u * r;
        for (var i = start; i < min(start + 16u, paint.n); i++) {
            run[0] += sums[2u * i];
            run[1] += sums[2u * i + 1u];
            run[2] += seen[i];
        }
        total[0] += run[0];
        total[1] += run[1];
        total[2] += run[2];
    }
    blocks[3u * b] = total[0];
    blocks[3u * b + 1u] = total[1];
    blocks[3u * b + 2u] = total[2];
}
