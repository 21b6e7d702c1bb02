// The normal spring–dashpot contact of `dem::contact::contact` (without friction), one
// invocation per bead over its full neighbour list: each bead sums the forces of its own pairs,
// so nothing is accumulated across invocations and no float atomics are needed.
//
// A bead's position arrives as the integer coordinates of its cell and its f32 offset within
// the cell: the separation of two beads is formed from a small integer difference and two
// offsets below a cell's size, so f32 keeps it to 2^-24 of a cell (about 10^-10 m for the mill's
// beads), where f32 absolute positions would lose overlaps of micrometres.

struct Params {
    kn: f32,
    gn: f32,
    dt: f32,
    cell: f32,
    n: u32,
    row: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> cells: array<vec4<i32>>;
// xyz: the offset within the cell; w: the radius
@group(0) @binding(2) var<storage, read> offsets: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> velocities: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> start: array<u32>;
@group(0) @binding(5) var<storage, read> partners: array<u32>;
@group(0) @binding(6) var<storage, read_write> forces: array<vec4<f32>>;

@compute @workgroup_size(64)
fn normal_contact(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = id.x + id.y * params.row;
    if (i >= params.n) {
        return;
    }
    let ci = cells[i];
    let oi = offsets[i];
    let vi = velocities[i].xyz;
    var f = vec3<f32>(0.0);
    for (var p = start[i]; p < start[i + 1u]; p = p + 1u) {
        let j = partners[p];
        let oj = offsets[j];
        let d = vec3<f32>((ci - cells[j]).xyz) * params.cell + (oi.xyz - oj.xyz);
        let r = length(d);
        let delta = oi.w + oj.w - r;
        if (delta > 0.0 && r > 0.0) {
            let n = d / r;
            let vn = dot(vi - velocities[j].xyz, n);
            // The dashpot of a contact that began within the step acts over the part of the
            // step since its onset (as on the CPU).
            let approach = -vn * params.dt;
            var onset = 1.0;
            if (delta < approach) {
                onset = delta / approach + 0.5;
            }
            f = f + n * max(params.kn * delta - params.gn * vn * onset, 0.0);
        }
    }
    forces[i] = vec4<f32>(f, 0.0);
}
