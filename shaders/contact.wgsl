// The GPU stepper's kernels: the normal spring–dashpot contact of `dem::contact::contact`
// (without friction) and velocity Verlet's drift and kick, as the CPU engine steps them.
//
// Forces: one invocation per bead over its full neighbour list; each bead sums the forces of
// its own pairs, so nothing is accumulated across invocations and no float atomics are needed.
//
// A bead's position is the integer coordinates of its cell and its f32 offset within the
// cell: the separation of two beads is formed from a small integer difference and two offsets
// below a cell's size, so f32 keeps it to a few 2^-23 of a cell (about 10^-9 m for the mill's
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
    // xyz: the acceleration of gravity (zero without it)
    gravity: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> cells: array<vec4<i32>>;
// xyz: the offset within the cell; w: the radius
@group(0) @binding(2) var<storage, read_write> offsets: array<vec4<f32>>;
// xyz: the velocity (mid-step between drift and kick); w: the inverse mass
@group(0) @binding(3) var<storage, read_write> velocities: array<vec4<f32>>;
// the end-of-step velocity the dashpots see (predicted from the last forces)
@group(0) @binding(4) var<storage, read_write> v_end: array<vec4<f32>>;
@group(0) @binding(5) var<storage, read> start: array<u32>;
@group(0) @binding(6) var<storage, read> partners: array<u32>;
@group(0) @binding(7) var<storage, read_write> forces: array<vec4<f32>>;

fn bead(id: vec3<u32>) -> u32 {
    return id.x + id.y * params.row;
}

@compute @workgroup_size(64)
fn normal_contact(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n) {
        return;
    }
    let ci = cells[i];
    let oi = offsets[i];
    let vi = v_end[i].xyz;
    var f = vec3<f32>(0.0);
    for (var p = start[i]; p < start[i + 1u]; p = p + 1u) {
        let j = partners[p];
        let oj = offsets[j];
        let d = vec3<f32>((ci - cells[j]).xyz) * params.cell + (oi.xyz - oj.xyz);
        let r = length(d);
        let delta = oi.w + oj.w - r;
        if (delta > 0.0 && r > 0.0) {
            let n = d / r;
            let vn = dot(vi - v_end[j].xyz, n);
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
    let o = offsets[i].xyz + v * params.dt;
    let k = floor(o / params.cell);
    cells[i] = cells[i] + vec4<i32>(vec3<i32>(k), 0);
    offsets[i] = vec4<f32>(o - k * params.cell, offsets[i].w);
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
}
