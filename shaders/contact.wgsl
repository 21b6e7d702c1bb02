// The GPU stepper's kernels: the spring–dashpot contact of `dem::contact::contact`, with
// Coulomb friction and tangential history when asked, velocity Verlet's drift and kick
// (velocities and spins), as the CPU engine steps them, and the neighbour list built on the
// device as the beads move.
//
// Forces: one invocation per bead over its full neighbour list; each bead sums the forces of
// its own pairs, so nothing is accumulated across invocations and no float atomics are needed.
//
// A bead's position is the integer coordinates of its cell and its f32 offset within the
// cell: the separation of two beads is formed from a small integer difference and two offsets
// below a cell's size, so f32 keeps it to a few 2^-23 of a cell (about 10^-9 m for the mill's
// beads), where f32 absolute positions would lose overlaps of micrometres.
//
// The neighbour list: each bead's row holds, in increasing order, every bead within the pair's
// reach (a_i + a_j + skin) at the last build, in a fixed stride. The drift marks the list
// stale once a bead has moved half the skin since then; the build's kernels (clear, count,
// scan, place, rows, commit, built) run every step and do nothing unless it is: the beads are
// counted into the buckets of a spatial hash of their cells, the buckets' starts scanned,
// the beads placed, and each bead's row gathered from the 27 cells around its own (a cell is
// at least the largest reach). Integer atomics only place beads within a bucket; the rows are
// sorted, so the list and every sum over it are the same at every run. A row is built beside
// the current one and takes over each pair's tangential stretch from it.

struct Params {
    kn: f32,
    gn: f32,
    dt: f32,
    cell: f32,
    n: u32,
    row: u32,
    // the entries of a bead's row of the neighbour list
    stride: u32,
    // the spatial hash's buckets, a power of two
    buckets: u32,
    // xyz: the acceleration of gravity (zero without it)
    gravity: vec4<f32>,
    // k_t, γ_t, μ, and 1 with friction (0 without)
    tangential: vec4<f32>,
    // x: the skin of the neighbour list, m
    list: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> cells: array<vec4<i32>>;
// xyz: the offset within the cell; w: the radius
@group(0) @binding(2) var<storage, read_write> offsets: array<vec4<f32>>;
// xyz: the velocity (mid-step between drift and kick); w: the inverse mass
@group(0) @binding(3) var<storage, read_write> velocities: array<vec4<f32>>;
// the end-of-step velocity the dashpots see (predicted from the last forces)
@group(0) @binding(4) var<storage, read_write> v_end: array<vec4<f32>>;
// x: the length of the bead's row; y: that of the row being built
@group(0) @binding(5) var<storage, read_write> lengths: array<vec2<u32>>;
// bead i's partners are partners[i * stride ..][.. lengths[i].x]
@group(0) @binding(6) var<storage, read_write> partners: array<u32>;
@group(0) @binding(7) var<storage, read_write> forces: array<vec4<f32>>;
// xyz: the spin (mid-step between drift and kick); w: the inverse moment of inertia
@group(0) @binding(8) var<storage, read_write> spins: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> w_end: array<vec4<f32>>;
@group(0) @binding(10) var<storage, read_write> torques: array<vec4<f32>>;
// per entry of the list: the tangential spring's stretch of that pair, seen from the row's bead
// (the two entries of a pair stay exact negatives of each other: every operation on them is)
@group(0) @binding(11) var<storage, read_write> history: array<vec4<f32>>;
// the rows being built, and the stretches they take over
@group(0) @binding(12) var<storage, read_write> new_partners: array<u32>;
@group(0) @binding(13) var<storage, read_write> new_history: array<vec4<f32>>;
// the first of each bucket's beads in `sorted` (buckets + 1 entries)
@group(0) @binding(14) var<storage, read_write> bucket_start: array<atomic<u32>>;
// each bucket's beads counted, then placed
@group(0) @binding(15) var<storage, read_write> bucket_fill: array<atomic<u32>>;
// the beads, bucket by bucket
@group(0) @binding(16) var<storage, read_write> sorted: array<u32>;
// the positions at the last build
@group(0) @binding(17) var<storage, read_write> ref_cells: array<vec4<i32>>;
@group(0) @binding(18) var<storage, read_write> ref_offsets: array<vec4<f32>>;
// 0: the list is stale; 1: the longest row found beyond the stride (0 if none); 2: builds
@group(0) @binding(19) var<storage, read_write> flags: array<atomic<u32>, 4>;

// The slip of the contact points for unit normal n (`RelativeMotion::slip`).
fn slip(v: vec3<f32>, w_arm: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    return v - n * dot(v, n) - cross(w_arm, n);
}

fn bead(id: vec3<u32>) -> u32 {
    return id.x + id.y * params.row;
}

@compute @workgroup_size(64)
fn contact(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n) {
        return;
    }
    let ci = cells[i];
    let oi = offsets[i];
    let vi = v_end[i].xyz;
    let wi = w_end[i].xyz;
    let friction = params.tangential.w > 0.0;
    var f = vec3<f32>(0.0);
    var t = vec3<f32>(0.0);
    let first = i * params.stride;
    for (var p = first; p < first + lengths[i].x; p = p + 1u) {
        let j = partners[p];
        let oj = offsets[j];
        let d = vec3<f32>((ci - cells[j]).xyz) * params.cell + (oi.xyz - oj.xyz);
        let r = length(d);
        let delta = oi.w + oj.w - r;
        if (delta > 0.0 && r > 0.0) {
            let n = d / r;
            let v_rel = vi - v_end[j].xyz;
            let vn = dot(v_rel, n);
            // The dashpot of a contact that began within the step acts over the part of the
            // step since its onset (as on the CPU).
            let approach = -vn * params.dt;
            var onset = 1.0;
            if (delta < approach) {
                onset = delta / approach + 0.5;
            }
            let fnorm = max(params.kn * delta - params.gn * vn * onset, 0.0);
            f = f + n * fnorm;
            if (friction) {
                let kt = params.tangential.x;
                let gt = params.tangential.y;
                let vt = slip(v_rel, wi * oi.w + w_end[j].xyz * oj.w, n);
                // The stretch turned into the tangent plane, its length kept.
                var u = history[p].xyz;
                let u2_old = dot(u, u);
                if (u2_old > 0.0) {
                    u = u - n * dot(u, n);
                    let u2 = dot(u, u);
                    if (u2 > 0.0) {
                        u = u * sqrt(u2_old / u2);
                    }
                }
                let half = slip(
                    velocities[i].xyz - velocities[j].xyz,
                    spins[i].xyz * oi.w + spins[j].xyz * oj.w,
                    n
                );
                u = u + half * params.dt;
                var ft = -(u * kt) - vt * gt;
                let cap = params.tangential.z * fnorm;
                let ft2 = dot(ft, ft);
                var s = 1.0;
                if (ft2 > cap * cap) {
                    s = cap / sqrt(ft2);
                }
                ft = ft * s;
                history[p] = vec4<f32>(u * s, 0.0);
                f = f + ft;
                t = t + cross(-n * oi.w, ft);
            }
        } else if (friction && any(history[p].xyz != vec3<f32>(0.0))) {
            // The pair has parted: its spring lets go (written only when it held a stretch).
            history[p] = vec4<f32>(0.0);
        }
    }
    forces[i] = vec4<f32>(f, 0.0);
    torques[i] = vec4<f32>(t, 0.0);
}

// The first half kick and the drift: the velocity to mid-step, the position by a whole step
// (its offset carried into the cell it reaches), and the end-of-step velocity predicted.
@compute @workgroup_size(64)
fn drift(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n) {
        return;
    }
    let vw = velocities[i];
    let dv = (forces[i].xyz * vw.w + params.gravity.xyz) * (0.5 * params.dt);
    let v = vw.xyz + dv;
    velocities[i] = vec4<f32>(v, vw.w);
    v_end[i] = vec4<f32>(v + dv, 0.0);
    let sw = spins[i];
    let dw = torques[i].xyz * (0.5 * params.dt * sw.w);
    spins[i] = vec4<f32>(sw.xyz + dw, sw.w);
    w_end[i] = vec4<f32>(sw.xyz + dw + dw, 0.0);
    let o = offsets[i].xyz + v * params.dt;
    let k = floor(o / params.cell);
    let c = cells[i] + vec4<i32>(vec3<i32>(k), 0);
    let oc = o - k * params.cell;
    cells[i] = c;
    offsets[i] = vec4<f32>(oc, offsets[i].w);
    let moved = vec3<f32>((c - ref_cells[i]).xyz) * params.cell + (oc - ref_offsets[i].xyz);
    let half_skin = 0.5 * params.list.x;
    if (dot(moved, moved) > half_skin * half_skin) {
        atomicOr(&flags[0], 1u);
    }
}

// The second half kick, with the forces at the new positions (and gravity).
@compute @workgroup_size(64)
fn kick(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n) {
        return;
    }
    let vw = velocities[i];
    let dv = (forces[i].xyz * vw.w + params.gravity.xyz) * (0.5 * params.dt);
    velocities[i] = vec4<f32>(vw.xyz + dv, vw.w);
    let sw = spins[i];
    spins[i] = vec4<f32>(sw.xyz + torques[i].xyz * (0.5 * params.dt * sw.w), sw.w);
}

// The neighbour list's build, each kernel a no-op unless the drift found it stale.

fn stale() -> bool {
    return atomicLoad(&flags[0]) != 0u;
}

// The bucket of a cell in the spatial hash.
fn bucket(c: vec3<i32>) -> u32 {
    let u = bitcast<vec3<u32>>(c);
    return ((u.x * 73856093u) ^ (u.y * 19349663u) ^ (u.z * 83492791u)) & (params.buckets - 1u);
}

@compute @workgroup_size(64)
fn clear(@builtin(global_invocation_id) id: vec3<u32>) {
    let h = bead(id);
    if (h >= params.buckets || !stale()) {
        return;
    }
    atomicStore(&bucket_fill[h], 0u);
}

@compute @workgroup_size(64)
fn count(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n || !stale()) {
        return;
    }
    atomicAdd(&bucket_fill[bucket(cells[i].xyz)], 1u);
}

const SCAN: u32 = 256u;
var<workgroup> scan_sums: array<u32, SCAN>;
var<workgroup> scan_stale: u32;

// The buckets' starts from their counts (an exclusive prefix sum), the counts cleared for
// `place`: one workgroup, each invocation a contiguous run of buckets.
@compute @workgroup_size(256)
fn scan(@builtin(local_invocation_index) t: u32) {
    if (t == 0u) {
        scan_stale = atomicLoad(&flags[0]);
    }
    if (workgroupUniformLoad(&scan_stale) == 0u) {
        return;
    }
    let run = (params.buckets + SCAN - 1u) / SCAN;
    let lo = min(t * run, params.buckets);
    let hi = min(lo + run, params.buckets);
    var sum = 0u;
    for (var h = lo; h < hi; h = h + 1u) {
        sum = sum + atomicLoad(&bucket_fill[h]);
    }
    scan_sums[t] = sum;
    workgroupBarrier();
    // Hillis–Steele over the runs' sums (inclusive).
    for (var d = 1u; d < SCAN; d = d * 2u) {
        var add = 0u;
        if (t >= d) {
            add = scan_sums[t - d];
        }
        workgroupBarrier();
        scan_sums[t] = scan_sums[t] + add;
        workgroupBarrier();
    }
    var at = scan_sums[t] - sum;
    for (var h = lo; h < hi; h = h + 1u) {
        let c = atomicLoad(&bucket_fill[h]);
        atomicStore(&bucket_start[h], at);
        atomicStore(&bucket_fill[h], 0u);
        at = at + c;
    }
    if (t == SCAN - 1u) {
        atomicStore(&bucket_start[params.buckets], scan_sums[t]);
    }
}

@compute @workgroup_size(64)
fn place(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n || !stale()) {
        return;
    }
    let h = bucket(cells[i].xyz);
    sorted[atomicLoad(&bucket_start[h]) + atomicAdd(&bucket_fill[h], 1u)] = i;
}

const MAX_STRIDE: u32 = 64u;

// Bead i's new row: the beads within reach in the 27 cells around its own, in increasing
// order, each with the stretch its pair held in the current row (none for a new pair).
@compute @workgroup_size(64)
fn rows(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n || !stale()) {
        return;
    }
    let ci = cells[i].xyz;
    let oi = offsets[i];
    let first = i * params.stride;
    var row: array<u32, MAX_STRIDE>;
    var len = 0u;
    var found = 0u;
    for (var dz = -1; dz <= 1; dz = dz + 1) {
        for (var dy = -1; dy <= 1; dy = dy + 1) {
            for (var dx = -1; dx <= 1; dx = dx + 1) {
                let c = ci + vec3<i32>(dx, dy, dz);
                let h = bucket(c);
                let end = atomicLoad(&bucket_start[h + 1u]);
                for (var s = atomicLoad(&bucket_start[h]); s < end; s = s + 1u) {
                    let j = sorted[s];
                    // A bucket holds other cells' beads too; each bead counts in its own cell.
                    if (j == i || any(cells[j].xyz != c)) {
                        continue;
                    }
                    let oj = offsets[j];
                    let d = vec3<f32>(ci - c) * params.cell + (oi.xyz - oj.xyz);
                    let reach = oi.w + oj.w + params.list.x;
                    if (dot(d, d) >= reach * reach) {
                        continue;
                    }
                    found = found + 1u;
                    if (len == params.stride) {
                        continue;
                    }
                    // Insertion into the sorted row.
                    var k = len;
                    while (k > 0u && row[k - 1u] > j) {
                        row[k] = row[k - 1u];
                        k = k - 1u;
                    }
                    row[k] = j;
                    len = len + 1u;
                }
            }
        }
    }
    if (found > params.stride) {
        atomicMax(&flags[1], found);
    }
    // Both rows are sorted: one walk pairs each new partner with its entry in the current row.
    let old_len = lengths[i].x;
    var q = 0u;
    for (var k = 0u; k < len; k = k + 1u) {
        let j = row[k];
        while (q < old_len && partners[first + q] < j) {
            q = q + 1u;
        }
        var u = vec4<f32>(0.0);
        if (q < old_len && partners[first + q] == j) {
            u = history[first + q];
        }
        new_partners[first + k] = j;
        new_history[first + k] = u;
    }
    lengths[i].y = len;
}

// The new rows become the list; the positions are remembered for the next staleness test.
@compute @workgroup_size(64)
fn commit(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n || !stale()) {
        return;
    }
    let first = i * params.stride;
    let len = lengths[i].y;
    for (var k = 0u; k < len; k = k + 1u) {
        partners[first + k] = new_partners[first + k];
        history[first + k] = new_history[first + k];
    }
    lengths[i].x = len;
    ref_cells[i] = cells[i];
    ref_offsets[i] = offsets[i];
}

// The build is done: counted, and the list fresh.
@compute @workgroup_size(1)
fn built() {
    if (stale()) {
        atomicStore(&flags[0], 0u);
        atomicAdd(&flags[2], 1u);
    }
}
