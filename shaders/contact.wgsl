// The GPU stepper's kernels: the spring–dashpot contact of `dem::contact::contact`, with
// Coulomb friction and tangential history when asked, and velocity Verlet's drift and kick
// (velocities and spins), as the CPU engine steps them.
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
    // k_t, γ_t, μ, and 1 with friction (0 without)
    tangential: vec4<f32>,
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
// xyz: the spin (mid-step between drift and kick); w: the inverse moment of inertia
@group(0) @binding(8) var<storage, read_write> spins: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> w_end: array<vec4<f32>>;
@group(0) @binding(10) var<storage, read_write> torques: array<vec4<f32>>;
// per entry of the list: the tangential spring's stretch of that pair, seen from the row's bead
// (the two entries of a pair stay exact negatives of each other: every operation on them is)
@group(0) @binding(11) var<storage, read_write> history: array<vec4<f32>>;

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
    for (var p = start[i]; p < start[i + 1u]; p = p + 1u) {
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
    let sw = spins[i];
    spins[i] = vec4<f32>(sw.xyz + torques[i].xyz * (0.5 * params.dt * sw.w), sw.w);
}
