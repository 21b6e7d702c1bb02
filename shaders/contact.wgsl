// The GPU stepper's kernels: the spring–dashpot contact of `dem::contact::contact`, with
// Coulomb friction and tangential history when asked, velocity Verlet's drift and kick
// (velocities and spins), as the CPU engine steps them, the analytic walls of `dem::walls`
// (planes, the chamber's shell, the shaft, the perforated disks) turning with the stirrer, the
// explicit lubrication films of `dem::lubrication` between beads and at the walls, and the
// neighbour list built on the device as the beads move.
//
// Forces: one invocation per bead over its full neighbour list; each bead sums the forces of
// its own pairs, so nothing is accumulated across invocations and no float atomics are needed.
//
// A bead's position is the integer coordinates of its cell and its f32 offset within the
// cell: the separation of two beads is formed from a small integer difference and two offsets
// below a cell's size, so f32 keeps it to a few 2^-23 of a cell (about 10^-9 m for the mill's
// beads), where f32 absolute positions would lose overlaps of micrometres.
//
// The neighbour list: each bead's row holds every bead within the pair's reach
// (a_i + a_j + skin) at the last build, in increasing order of their ids (their indices in the
// input), in a fixed stride. The drift marks the list stale once a bead has moved half the skin
// since then; the build's kernels (clear, count, scan_blocks, scan_totals, scan_add, place,
// order_buckets, rows, commit, unshuffle, built) are dispatched only then: the beads are
// counted into the buckets of their cells (in Morton order of the cells' coordinates, wrapped
// where the beads spread beyond the grid the host sized), the buckets' starts scanned, the
// beads placed, and each bead's row gathered from the 27 cells around its own (a cell is at
// least the largest reach). A row is built beside the current one and takes over each pair's
// tangential stretch from it.
//
// At a build the beads are also re-sorted into the buckets' order (`params.grid.w`), so that
// beads near in the mill are near in memory and the pair kernel's gathers stay in cache: every
// state of a bead moves with it to its new slot, its id in `cells[i].w`. Nothing a bead
// computes depends on its slot: the rows are in id order, a film's first bead is the one of
// lower id, and the guards name ids; so the steps give the same bits sorted or not, and,
// integer atomics only placing beads within a bucket whose beads are then ordered by slot, the
// same bits at every run.

struct Params {
    kn: f32,
    gn: f32,
    dt: f32,
    cell: f32,
    n: u32,
    row: u32,
    // the entries of a bead's row of the neighbour list
    stride: u32,
    // the buckets, a power of two: 2^(grid.x + grid.y + grid.z)
    buckets: u32,
    // the walls in `walls`
    walls: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
    // xyz: the acceleration of gravity (zero without it)
    gravity: vec4<f32>,
    // k_t, γ_t, μ, and 1 with friction (0 without)
    tangential: vec4<f32>,
    // x: the skin of the neighbour list, m; y: how far beyond contact a film reaches, as a
    // fraction of a_i + a_j (0 without films)
    list: vec4<f32>,
    // the bead–wall contact: k_n, γ_n, and the stirrer's angular velocity about x, rad/s
    wall_normal: vec4<f32>,
    // k_t, γ_t, μ of the bead–wall contact
    wall_tangential: vec4<f32>,
    // the films: η (0 without), the inner and outer cut-offs as fractions of a_i + a_j (of 2a
    // at a wall), and 1 where the walls are wetted too
    film: vec4<f32>,
    // a pair's resistance factors (`dem::lubrication::PairFactors`, the beads all alike, the
    // log weight applied): xa_sing, xa_log, ya, yb11; then yb21, yc11, yc12, yc22
    pair_factors: array<vec4<f32>, 2>,
    // a bead's against a wall (`WallFactors`): xa_sing, xa_log, ya, yb; then yc, a
    wall_factors: array<vec4<f32>, 2>,
    // xyz: the bits of each axis's cell coordinate the buckets keep (buckets = 2^(x+y+z));
    // w: 1 where the beads are re-sorted into the buckets' order at each build
    grid: vec4<u32>,
    // the implicit films (`films.wgsl`): x 1 where the films are solved implicitly, y the
    // square of the solves' tolerance, z the most iterations a solve takes
    implicit: vec4<f32>,
}

// A wall of `dem::walls`: its shape (0 plane, 1 inside of a cylinder about x, 2 outside of
// one, 3 perforated disk on x), whether it turns, and where it is. Its reference point (a
// plane's point, a disk's centre on the axis, the origin for a cylinder) is held as a cell
// and an offset, as the beads' positions are, so that a bead's position relative to it keeps
// f32's precision.
struct Wall {
    kind: u32,
    rotating: u32,
    holes: u32,
    _pad: u32,
    cell: vec4<i32>,
    offset: vec4<f32>,
    // a plane's normal into the domain
    normal: vec4<f32>,
    // a cylinder: its radius; a disk: half thickness, radius, hole radius, pitch radius
    size: vec4<f32>,
}

// The stirrer's angle as a 64-bit fraction of a turn (hi, lo), advanced each step by an exact
// increment (so that it never drifts), and the direction (cos, sin) it gives.
struct Turning {
    hi: u32,
    lo: u32,
    step_hi: u32,
    step_lo: u32,
    dir: vec2<f32>,
    // the turning walls' angular velocity about x now, rad/s
    omega: f32,
    // the steps of `speeds` taken
    taken: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
// xyz: the bead's cell; w: its id, its index in the input (it moves with the bead when the beads
// are re-sorted)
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
// the beads' slots, bucket by bucket (at a build that re-sorts, the slot each is moved to is
// its place here)
@group(0) @binding(16) var<storage, read_write> sorted: array<u32>;
// the positions at the last build
@group(0) @binding(17) var<storage, read_write> ref_cells: array<vec4<i32>>;
@group(0) @binding(18) var<storage, read_write> ref_offsets: array<vec4<f32>>;
// 0: the list is stale; 1: the longest row found beyond the stride (0 if none); 2: builds;
// the guards: 3: the first bead (lowest id) whose state is not finite, 4: the first bead
// whose centre is inside a wall and 5 that wall (0xffffffff where none); the implicit films'
// solves (`films.wgsl`), summed over the steps: 8 their number, 9 their iterations, 10 those
// that stopped unconverged, 11 the most iterations one took
@group(0) @binding(19) var<storage, read_write> flags: array<atomic<u32>, 16>;
@group(0) @binding(20) var<storage, read_write> walls: array<Wall>;
// per bead and wall (bead i's at i * walls + k): the tangential stretch of its contact
@group(0) @binding(21) var<storage, read_write> wall_history: array<vec4<f32>>;
// per bead: the walls within reach at the last build, a bit each
@group(0) @binding(22) var<storage, read_write> wall_mask: array<u32>;
// per bead, summed over the steps since the host last cleared it, at 2i: the torque about x of
// its contacts on the turning walls, the same on the fixed ones (as the chamber feels it), the
// work the walls' motion did on it (J), and gravity's torque about x on it; at 2i + 1: what its
// contacts' normal dashpots, their friction and its films dissipated (J; a pair's half to each
// bead), and the energy its springs hold now
@group(0) @binding(23) var<storage, read_write> sums: array<vec4<f32>>;
@group(0) @binding(24) var<storage, read_write> turning: Turning;
// per bead: its position within its cell as a 64-bit fraction of the cell on each axis, the
// high words at 2i and the low at 2i + 1 (`offsets` is this rounded to f32)
@group(0) @binding(25) var<storage, read_write> fractions: array<vec4<u32>>;
// the scan's totals of each block of 256 buckets, then their offsets
@group(0) @binding(26) var<storage, read_write> block_sums: array<u32>;
// per bead (each written by the bead's own invocation: no atomics), since the host last read
// them: x its deepest overlap with a bead or a wall, a fraction of the smaller diameter; y its
// highest speed at the end of a step, m/s; and at the last step: z its contacts (half for each
// with a bead, whose partner counts the other half; one for each with a wall), w its films
// with beads (half each)
@group(0) @binding(27) var<storage, read_write> seen: array<vec4<f32>>;
// while the stirrer's speed changes (a ramp, a schedule), per step to come: the step's
// increment of the angle (hi, lo as in `Turning`), its angular velocity's bits, and 1 (a scene
// at one speed binds a single entry of zeros)
@group(0) @binding(28) var<storage, read_write> speeds: array<vec4<u32>>;
// a re-sorting build's copy of every bead's state, at its new slot (`RECORD` + walls vec4s a
// bead), from which `unshuffle` puts it in place
@group(0) @binding(29) var<storage, read_write> shuffle: array<vec4<u32>>;

// The slip of the contact points for unit normal n (`RelativeMotion::slip`).
fn slip(v: vec3<f32>, w_arm: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    return v - n * dot(v, n) - cross(w_arm, n);
}

fn bead(id: vec3<u32>) -> u32 {
    return id.x + id.y * params.row;
}

// What a contact does to bead i in a step: the force, the torque, and the tangential stretch
// it leaves.
struct Touch {
    force: vec3<f32>,
    torque: vec3<f32>,
    stretch: vec3<f32>,
    // the normal force's magnitude
    normal: f32,
    // what the step dissipated in the normal dashpot (and the clip) and in the tangential
    // slip and dashpot, and the energy the springs hold after it, J (`dem::contact::ContactOut`)
    dissipated_normal: f32,
    dissipated_tangential: f32,
    elastic: f32,
}

// The spring–dashpot contact of `dem::contact::contact` for overlap `delta` along the unit
// normal `n` (pointing at bead i, of radius `a`): the relative velocity and spin arm at the
// end of the step (`v`, `arm`, seen by the dashpots) and at its middle (`v_half`, `arm_half`,
// whose slip stretches the tangential spring `u`); `normal` is (k_n, γ_n), `tangential`
// (k_t, γ_t, μ, and 1 with friction).
fn touch(
    normal: vec2<f32>,
    tangential: vec4<f32>,
    n: vec3<f32>,
    delta: f32,
    v: vec3<f32>,
    arm: vec3<f32>,
    v_half: vec3<f32>,
    arm_half: vec3<f32>,
    a: f32,
    u_old: vec3<f32>,
) -> Touch {
    let vn = dot(v, n);
    // The dashpot of a contact that began within the step acts over the part of the step
    // since its onset (as on the CPU).
    let approach = -vn * params.dt;
    var onset = 1.0;
    if (delta < approach) {
        onset = delta / approach + 0.5;
    }
    let fnorm = max(normal.x * delta - normal.y * vn * onset, 0.0);
    var out = Touch(
        n * fnorm,
        vec3<f32>(0.0),
        vec3<f32>(0.0),
        fnorm,
        params.dt * vn * (normal.x * delta - fnorm),
        0.0,
        0.5 * normal.x * delta * delta
    );
    if (tangential.w > 0.0) {
        let vt = slip(v, arm, n);
        // The stretch turned into the tangent plane, its length kept.
        var u = u_old;
        let u2_old = dot(u, u);
        let slip_half = slip(v_half, arm_half, n);
        if (u2_old > 0.0) {
            u = u - n * dot(u, n);
            let u2 = dot(u, u);
            if (u2 > 0.0) {
                u = u * sqrt(u2_old / u2);
            }
        }
        let u_turned = u;
        u = u + slip_half * params.dt;
        var ft = -(u * tangential.x) - vt * tangential.y;
        let cap = tangential.z * fnorm;
        let ft2 = dot(ft, ft);
        var s = 1.0;
        if (ft2 > cap * cap) {
            s = cap / sqrt(ft2);
        }
        ft = ft * s;
        out.stretch = u * s;
        out.force = out.force + ft;
        out.torque = cross(-n * a, ft);
        // The dashpot's s γ_t |v_t|² Δt, and the work of the scaled spring over the slip less
        // what it kept.
        let spring_work = s * tangential.x * dot(u, slip_half) * params.dt;
        let kept = 0.5 * tangential.x * (dot(out.stretch, out.stretch) - dot(u_turned, u_turned));
        out.dissipated_tangential = s * tangential.y * dot(vt, vt) * params.dt + (spring_work - kept);
        out.elastic = out.elastic + 0.5 * tangential.x * dot(out.stretch, out.stretch);
    }
    return out;
}

// What a film does to bead i (radius a_i) and its partner j: the force on i, the torques on
// both.
struct Film {
    force: vec3<f32>,
    torque_i: vec3<f32>,
    torque_j: vec3<f32>,
}

// The explicit film of `dem::lubrication::pair` between beads i and j at gap h (held at the
// inner cut-off below it), normal n from j to i, a_i + a_j = aij, at the beads' velocities
// and spins; the force on j is the opposite.
fn pair_film(h: f32, aij: f32, n: vec3<f32>, vi: vec3<f32>, vj: vec3<f32>, wi: vec3<f32>, wj: vec3<f32>) -> Film {
    let f = params.pair_factors;
    let xi = 2.0 * max(h, params.film.y * aij) / aij;
    let ln = log(1.0 / xi);
    let xa = f[0].x / xi + f[0].y * ln;
    let ya = f[0].z * ln;
    let yb11 = f[0].w * ln;
    let yb21 = f[1].x * ln;
    let yc11 = f[1].y * ln;
    let yc12 = f[1].z * ln;
    let yc22 = f[1].w * ln;
    let eta = params.film.x;
    let u = vi - vj;
    let un = dot(u, n);
    let ut = u - n * un;
    let wi_t = wi - n * dot(wi, n);
    let wj_t = wj - n * dot(wj, n);
    let nxu = cross(n, u);
    var out: Film;
    out.force = -eta * (n * (xa * un) + ut * ya - cross(n, wi) * yb11 - cross(n, wj) * yb21);
    out.torque_i = -eta * (nxu * yb11 + wi_t * yc11 + wj_t * yc12);
    out.torque_j = -eta * (nxu * yb21 + wi_t * yc12 + wj_t * yc22);
    return out;
}

// The explicit film of `dem::lubrication::wall` of a bead at gap h from a wall (normal n
// towards the bead), moving at u relative to it with spin w: (force, torque) on the bead.
fn wall_film(h: f32, n: vec3<f32>, u: vec3<f32>, w: vec3<f32>) -> array<vec3<f32>, 2> {
    let f = params.wall_factors;
    let a = f[1].y;
    let hc = max(h, params.film.y * 2.0 * a);
    let ln = log(a / hc);
    let xa = f[0].x / hc + f[0].y * ln;
    let ya = f[0].z * ln;
    let yb = f[0].w * ln;
    let yc = f[1].x * ln;
    let eta = params.film.x;
    let un = dot(u, n);
    let ut = u - n * un;
    let w_t = w - n * dot(w, n);
    return array<vec3<f32>, 2>(
        -eta * (n * (xa * un) + ut * ya - cross(n, w) * yb),
        -eta * (cross(n, u) * yb + w_t * yc)
    );
}

// Keeps `o` as bead i's deepest overlap if it is deeper than any before.
fn note_overlap(i: u32, o: f32) {
    if (o > seen[i].x) {
        seen[i].x = o;
    }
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
    // Each pair is evaluated at both its beads: each takes half of its energies.
    var energy = vec4<f32>(0.0);
    var deepest = 0.0;
    var touching = 0.0;
    var films = 0.0;
    let first = i * params.stride;
    for (var p = first; p < first + lengths[i].x; p = p + 1u) {
        let j = partners[p];
        let cj = cells[j];
        let oj = offsets[j];
        let d = vec3<f32>((ci - cj).xyz) * params.cell + (oi.xyz - oj.xyz);
        let r = length(d);
        let delta = oi.w + oj.w - r;
        if (delta > 0.0 && r > 0.0) {
            deepest = max(deepest, delta / (2.0 * min(oi.w, oj.w)));
            touching = touching + select(0.0, 0.5, params.kn > 0.0);
            let c = touch(
                vec2<f32>(params.kn, params.gn),
                params.tangential,
                d / r,
                delta,
                vi - v_end[j].xyz,
                wi * oi.w + w_end[j].xyz * oj.w,
                velocities[i].xyz - velocities[j].xyz,
                spins[i].xyz * oi.w + spins[j].xyz * oj.w,
                oi.w,
                history[p].xyz,
            );
            f = f + c.force;
            t = t + c.torque;
            energy = energy
                + 0.5 * vec4<f32>(c.dissipated_normal, c.dissipated_tangential, 0.0, c.elastic);
            if (friction) {
                history[p] = vec4<f32>(c.stretch, 0.0);
            }
        } else if (friction && any(history[p].xyz != vec3<f32>(0.0))) {
            // The pair has parted: its spring lets go (written only when it held a stretch),
            // and the energy it held is lost.
            let u = history[p].xyz;
            energy.y = energy.y + 0.25 * params.tangential.x * dot(u, u);
            history[p] = vec4<f32>(0.0);
        }
        let aij = oi.w + oj.w;
        let in_film = params.film.x > 0.0 && -delta < params.film.z * aij && r > 0.0;
        if (in_film) {
            films = films + 0.5;
        }
        // (Implicit films are the solve's, `films.wgsl`: only counted here.)
        if (in_film && !implicit()) {
            // Evaluated with the bead of lower id as the film's first bead, so that the two
            // beads of a pair see exactly opposite forces, in whatever slots they are.
            var m: Film;
            var power = 0.0;
            if (ci.w < cj.w) {
                m = pair_film(-delta, aij, d / r, vi, v_end[j].xyz, wi, w_end[j].xyz);
                f = f + m.force;
                t = t + m.torque_i;
                power = -(dot(m.force, vi - v_end[j].xyz) + dot(m.torque_i, wi)
                    + dot(m.torque_j, w_end[j].xyz));
            } else {
                m = pair_film(-delta, aij, -d / r, v_end[j].xyz, vi, w_end[j].xyz, wi);
                f = f - m.force;
                t = t + m.torque_j;
                power = -(dot(m.force, v_end[j].xyz - vi) + dot(m.torque_i, w_end[j].xyz)
                    + dot(m.torque_j, wi));
            }
            energy.z = energy.z + 0.5 * power * params.dt;
        }
    }
    note_overlap(i, deepest);
    seen[i].z = touching;
    seen[i].w = films;
    forces[i] = vec4<f32>(f, 0.0);
    torques[i] = vec4<f32>(t, 0.0);
    // The dissipation summed over the steps, the springs' energy as it is now.
    let e = sums[2u * i + 1u];
    sums[2u * i + 1u] = vec4<f32>(e.xyz + energy.xyz, energy.w);
}

// What a wall looks like from a bead centre (`dem::walls::WallPoint`): the signed distance to
// its surface, the unit normal there into the domain, and the surface's velocity.
struct WallPoint {
    distance: f32,
    normal: vec3<f32>,
    velocity: vec3<f32>,
    // the closest surface point's y and z (the arm of the torque about x)
    arm: vec2<f32>,
}

// The signed distance of an extrusion from the in-plane one `d2` and the axial one `du`, with
// the weights of the in-plane and axial normals (`dem::walls::extrude`).
fn extrude(d2: f32, du: f32) -> vec3<f32> {
    if (d2 > 0.0 && du > 0.0) {
        let d = sqrt(d2 * d2 + du * du);
        return vec3<f32>(d, d2 / d, du / d);
    } else if (d2 > du) {
        return vec3<f32>(d2, 1.0, 0.0);
    }
    return vec3<f32>(du, 0.0, 1.0);
}

// The distance from the x axis and the radial unit vector (`dem::walls::radial`).
fn radial(y: f32, z: f32) -> vec4<f32> {
    let rho = sqrt(y * y + z * z);
    if (rho > 0.0) {
        return vec4<f32>(rho, 0.0, y / rho, z / rho);
    }
    return vec4<f32>(0.0, 0.0, 1.0, 0.0);
}

// Bead centre `rel` (relative to the wall's reference point, `yz` its absolute y and z) seen
// from wall `w`, the stirrer turned to `dir`; `envelope`: for a disk, the distance to its
// outline without the holes (a bound that holds at any angle).
fn query(w: Wall, rel: vec3<f32>, yz: vec2<f32>, dir: vec2<f32>, envelope: bool) -> WallPoint {
    var d = 0.0;
    var n = vec3<f32>(0.0);
    if (w.kind == 0u) {
        d = dot(rel, w.normal.xyz);
        n = w.normal.xyz;
    } else if (w.kind == 1u) {
        let r = radial(rel.y, rel.z);
        d = w.size.x - r.x;
        n = -r.yzw;
    } else if (w.kind == 2u) {
        let r = radial(rel.y, rel.z);
        d = r.x - w.size.x;
        n = r.yzw;
    } else {
        let half = w.size.x;
        let radius = w.size.y;
        let q = rel.yz;
        let rho = length(q);
        var out_dir = vec2<f32>(1.0, 0.0);
        if (rho > 0.0) {
            out_dir = q / rho;
        }
        var d2 = rho - radius;
        var n2 = out_dir;
        if (!envelope) {
            // The nearest of the rim and the hole walls; the holes' centres the first at the
            // stirrer's angle, the others a turn of 2π/holes apart.
            let step = 6.283185307179586 / f32(max(w.holes, 1u));
            let turn = vec2<f32>(cos(step), sin(step));
            var hole_dir = dir;
            for (var k = 0u; k < w.holes; k = k + 1u) {
                let c = hole_dir * w.size.w;
                hole_dir = vec2<f32>(
                    turn.x * hole_dir.x - turn.y * hole_dir.y,
                    turn.y * hole_dir.x + turn.x * hole_dir.y
                );
                let to_c = c - q;
                let dc = length(to_c);
                var hd = vec2<f32>(1.0, 0.0);
                if (dc > 0.0) {
                    hd = to_c / dc;
                }
                let dh = w.size.z - dc;
                if (dh > 0.0) {
                    d2 = dh;
                    n2 = hd;
                    break;
                }
                if (rho < radius && dh > d2) {
                    d2 = dh;
                    n2 = hd;
                }
            }
        }
        let u = rel.x;
        var su = 1.0;
        if (u < 0.0) {
            su = -1.0;
        }
        let e = extrude(d2, abs(u) - half);
        d = e.x;
        n = vec3<f32>(su * e.z, n2.x * e.y, n2.y * e.y);
    }
    let arm = yz - n.yz * d;
    var velocity = vec3<f32>(0.0);
    if (w.rotating != 0u) {
        let omega = turning.omega;
        velocity = vec3<f32>(0.0, -omega * arm.y, omega * arm.x);
    }
    return WallPoint(d, n, velocity, arm);
}

// A bead's centre relative to a wall's reference point.
fn relative(w: Wall, c: vec4<i32>, o: vec3<f32>) -> vec3<f32> {
    return vec3<f32>((c - w.cell).xyz) * params.cell + (o - w.offset.xyz);
}

// The stirrer turns by a step (after the drift, before the forces, as on the CPU).
@compute @workgroup_size(1)
fn turn() {
    // While the speed changes, each step's increment and speed from the table; then the last.
    let k = turning.taken;
    if (k < arrayLength(&speeds) && speeds[k].w != 0u) {
        turning.step_hi = speeds[k].x;
        turning.step_lo = speeds[k].y;
        turning.omega = bitcast<f32>(speeds[k].z);
        turning.taken = k + 1u;
    }
    let lo = turning.lo + turning.step_lo;
    var carry = 0u;
    if (lo < turning.lo) {
        carry = 1u;
    }
    turning.hi = turning.hi + turning.step_hi + carry;
    turning.lo = lo;
    let angle = 6.283185307179586 * (f32(turning.hi) * 2.3283064e-10 + f32(turning.lo) * 5.421011e-20);
    turning.dir = vec2<f32>(cos(angle), sin(angle));
}

// Bead–wall contacts for the walls within reach, added to the forces and torques of the
// bead–bead contacts; their torques about x and the walls' work summed per bead.
@compute @workgroup_size(64)
fn wall_contacts(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n) {
        return;
    }
    var mask = wall_mask[i];
    if (mask == 0u) {
        return;
    }
    let ci = cells[i];
    let oi = offsets[i];
    let yz = vec2<f32>(ci.yz) * params.cell + oi.yz;
    let friction = params.tangential.w > 0.0;
    var f = vec3<f32>(0.0);
    var t = vec3<f32>(0.0);
    var tally = sums[2u * i];
    var energy = sums[2u * i + 1u];
    while (mask != 0u) {
        let k = firstTrailingBit(mask);
        mask = mask & (mask - 1u);
        let w = walls[k];
        let q = query(w, relative(w, ci, oi.xyz), yz, turning.dir, false);
        let slot = i * params.walls + k;
        let h = q.distance - oi.w;
        if (q.distance < 0.0) {
            // The centre has gone through the wall's surface: the step is lost.
            let who = u32(ci.w);
            if (atomicMin(&flags[4], who) > who) {
                atomicStore(&flags[5], k);
            }
        }
        if (h < 0.0) {
            note_overlap(i, -h / (2.0 * oi.w));
            seen[i].z = seen[i].z + select(0.0, 1.0, params.wall_normal.x > 0.0);
            let c = touch(
                params.wall_normal.xy,
                vec4<f32>(params.wall_tangential.xyz, params.tangential.w),
                q.normal,
                -h,
                v_end[i].xyz - q.velocity,
                w_end[i].xyz * oi.w,
                velocities[i].xyz - q.velocity,
                spins[i].xyz * oi.w,
                oi.w,
                wall_history[slot].xyz,
            );
            if (friction) {
                wall_history[slot] = vec4<f32>(c.stretch, 0.0);
            }
            f = f + c.force;
            t = t + c.torque;
            energy = energy + vec4<f32>(c.dissipated_normal, c.dissipated_tangential, 0.0, c.elastic);
            let torque_x = q.arm.x * c.force.z - q.arm.y * c.force.y;
            if (w.rotating != 0u) {
                tally.x = tally.x + torque_x;
            } else {
                tally.y = tally.y - torque_x;
            }
            tally.z = tally.z + dot(c.force, q.velocity) * params.dt;
        } else if (friction && any(wall_history[slot].xyz != vec3<f32>(0.0))) {
            let u = wall_history[slot].xyz;
            energy.y = energy.y + 0.5 * params.wall_tangential.x * dot(u, u);
            wall_history[slot] = vec4<f32>(0.0);
        }
        if (params.film.w > 0.0 && h < params.film.z * 2.0 * oi.w && !implicit()) {
            let u = v_end[i].xyz - q.velocity;
            let m = wall_film(h, q.normal, u, w_end[i].xyz);
            f = f + m[0];
            t = t + m[1];
            energy.z = energy.z - (dot(m[0], u) + dot(m[1], w_end[i].xyz)) * params.dt;
            let torque_x = q.arm.x * m[0].z - q.arm.y * m[0].y;
            if (w.rotating != 0u) {
                tally.x = tally.x + torque_x;
            } else {
                tally.y = tally.y - torque_x;
            }
            tally.z = tally.z + dot(m[0], q.velocity) * params.dt;
        }
    }
    forces[i] = forces[i] + vec4<f32>(f, 0.0);
    torques[i] = torques[i] + vec4<f32>(t, 0.0);
    sums[2u * i] = tally;
    sums[2u * i + 1u] = energy;
}

// The first half kick and the drift: the velocity to mid-step, the position by a whole step
// (its offset carried into the cell it reaches), and the end-of-step velocity predicted.
@compute @workgroup_size(64)
fn drift(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n) {
        return;
    }
    // (With implicit films, `films_end` has put the drift velocity and the end of the step.)
    var v = velocities[i].xyz;
    if (!implicit()) {
        let vw = velocities[i];
        let dv = (forces[i].xyz * vw.w + params.gravity.xyz) * (0.5 * params.dt);
        v = vw.xyz + dv;
        velocities[i] = vec4<f32>(v, vw.w);
        v_end[i] = vec4<f32>(v + dv, 0.0);
        let sw = spins[i];
        let dw = torques[i].xyz * (0.5 * params.dt * sw.w);
        spins[i] = vec4<f32>(sw.xyz + dw, sw.w);
        w_end[i] = vec4<f32>(sw.xyz + dw + dw, 0.0);
    }
    // The drift, added exactly to the position held as the cell and a 64-bit fraction of it
    // (`fractions`): a step of a slow bead in a film moves it by about an f32 offset's last
    // digit, and an f32 sum of such steps would walk a gap of micrometres off by a percent in
    // 10⁴ steps. Only the step itself is rounded (to f32), never the sum.
    let t = v * (params.dt / params.cell) * 4294967296.0;
    let whole = floor(t);
    let step_hi = bitcast<vec3<u32>>(vec3<i32>(whole));
    let step_lo = vec3<u32>((t - whole) * 4294967296.0);
    let hi = fractions[2u * i].xyz;
    let lo = fractions[2u * i + 1u].xyz;
    let lo_new = lo + step_lo;
    let carry_lo = select(vec3<u32>(0u), vec3<u32>(1u), lo_new < lo);
    let hi_1 = hi + step_hi;
    let hi_new = hi_1 + carry_lo;
    let carry_hi = select(vec3<i32>(0), vec3<i32>(1), hi_1 < hi)
        + select(vec3<i32>(0), vec3<i32>(1), hi_new < hi_1);
    let sign = select(vec3<i32>(0), vec3<i32>(-1), whole < vec3<f32>(0.0));
    let c = cells[i] + vec4<i32>(sign + carry_hi, 0);
    fractions[2u * i] = vec4<u32>(hi_new, 0u);
    fractions[2u * i + 1u] = vec4<u32>(lo_new, 0u);
    let oc = (vec3<f32>(hi_new) * 2.3283064e-10 + vec3<f32>(lo_new) * 5.421011e-20) * params.cell;
    cells[i] = c;
    offsets[i] = vec4<f32>(oc, offsets[i].w);
    let moved = vec3<f32>((c - ref_cells[i]).xyz) * params.cell + (oc - ref_offsets[i].xyz);
    let half_skin = 0.5 * params.list.x;
    if (dot(moved, moved) > half_skin * half_skin) {
        atomicOr(&flags[0], 1u);
    }
}

// The second half kick, with the forces at the new positions (and gravity, whose torque about
// x is summed).
@compute @workgroup_size(64)
fn kick(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n) {
        return;
    }
    let vw = velocities[i];
    let g = params.gravity.xyz;
    if (any(g != vec3<f32>(0.0))) {
        let yz = vec2<f32>(cells[i].yz) * params.cell + offsets[i].yz;
        sums[2u * i].w = sums[2u * i].w + (yz.x * g.z - yz.y * g.y) / vw.w;
    }
    var dv = (forces[i].xyz * vw.w + params.gravity.xyz) * (0.5 * params.dt);
    let sw = spins[i];
    var dw = torques[i].xyz * (0.5 * params.dt * sw.w);
    if (implicit()) {
        // What the films' impulse adds besides; the energy the films took is the change of
        // kinetic energy their impulse made, −J·(q_n + q_{n+1})/2.
        dv = dv + vel(KICK, i);
        dw = dw + spin(KICK, i);
        let took = dot(vel(IMPULSE, i), 0.5 * (vel(Q0, i) + vw.xyz + dv))
            + dot(spin(IMPULSE, i), 0.5 * (spin(Q0, i) + sw.xyz + dw));
        sums[2u * i + 1u].z = sums[2u * i + 1u].z - took;
    }
    velocities[i] = vec4<f32>(vw.xyz + dv, vw.w);
    let speed = length(vw.xyz + dv);
    if (speed > seen[i].y) {
        seen[i].y = speed;
    }
    let w = sw.xyz + dw;
    spins[i] = vec4<f32>(w, sw.w);
    // A state that is not finite (NaN or ±∞: every exponent bit set, read as integers so that
    // no float rewriting can hide it) stops the run at the first bead it reaches.
    let e = vec3<u32>(0x7f800000u);
    let bad = (bitcast<vec3<u32>>(vw.xyz + dv) & e) == e;
    let bad_w = (bitcast<vec3<u32>>(w) & e) == e;
    let bad_x = (bitcast<vec3<u32>>(offsets[i].xyz) & e) == e;
    if (any(bad) || any(bad_w) || any(bad_x)) {
        atomicMin(&flags[3], u32(cells[i].w));
    }
}

// The neighbour list's build, each kernel a no-op unless the drift found it stale.

fn implicit() -> bool {
    return params.implicit.x > 0.0;
}

fn stale() -> bool {
    return atomicLoad(&flags[0]) != 0u;
}

// The workgroups of the build's eleven kernels, for their indirect dispatches: the host writes
// each one's full grid (x, y, 1) at 3k; `plan_build` copies them to 33 + 3k while the list is
// stale and zero workgroups while it is fresh, so a fresh list costs no dispatch of the build.
// (Its own bind group: a buffer read as dispatch arguments may not be bound for writing in the
// same dispatch, and only `plan_build`'s pipeline binds it.)
const PLANNED: u32 = 33u;
// The implicit films' solver plans its iterations' workgroups at 66 (`films.wgsl`).
@group(1) @binding(0) var<storage, read_write> build_plan: array<u32, 72>;

@compute @workgroup_size(1)
fn plan_build() {
    let go = stale();
    for (var k = 0u; k < PLANNED; k = k + 1u) {
        build_plan[PLANNED + k] = select(0u, build_plan[k], go);
    }
}

// The low 10 bits of v, spread to every third bit.
fn spread(v: u32) -> u32 {
    var x = v & 0x3ffu;
    x = (x | (x << 16u)) & 0x030000ffu;
    x = (x | (x << 8u)) & 0x0300f00fu;
    x = (x | (x << 4u)) & 0x030c30c3u;
    x = (x | (x << 2u)) & 0x09249249u;
    return x;
}

// The bucket of a cell: the low `params.grid` bits of its coordinates (two's complement, so the
// grid wraps around evenly), the bits that all three axes have interleaved in Morton order and
// each axis's further bits above them, so that buckets near in number are cells near in space.
fn bucket(c: vec3<i32>) -> u32 {
    let u = bitcast<vec3<u32>>(c);
    let b = params.grid.xyz;
    let m = min(b.x, min(b.y, b.z));
    let low = (1u << m) - 1u;
    var h = spread(u.x & low) | (spread(u.y & low) << 1u) | (spread(u.z & low) << 2u);
    let high = (u >> vec3<u32>(m)) & ((vec3<u32>(1u) << (b - vec3<u32>(m))) - vec3<u32>(1u));
    var at = 3u * m;
    h = h | (high.x << at);
    at = at + b.x - m;
    h = h | (high.y << at);
    at = at + b.y - m;
    return h | (high.z << at);
}

fn sorting() -> bool {
    return params.grid.w != 0u;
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

// Whether the list is stale, read once by a workgroup (uniformly, so that it may return
// before its barriers).
fn workgroup_stale(t: u32) -> bool {
    if (t == 0u) {
        scan_stale = atomicLoad(&flags[0]);
    }
    return workgroupUniformLoad(&scan_stale) != 0u;
}

// An inclusive Hillis–Steele scan of `scan_sums` across the workgroup.
fn scan_workgroup(t: u32) {
    for (var d = 1u; d < SCAN; d = d * 2u) {
        var add = 0u;
        if (t >= d) {
            add = scan_sums[t - d];
        }
        workgroupBarrier();
        scan_sums[t] = scan_sums[t] + add;
        workgroupBarrier();
    }
}

// The buckets' starts from their counts (an exclusive prefix sum) in three passes: each block
// of 256 buckets scanned by its workgroup, then the blocks' totals by one workgroup, then each
// block's offset added (and the counts cleared for `place`).
@compute @workgroup_size(256)
fn scan_blocks(
    @builtin(local_invocation_index) t: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    if (!workgroup_stale(t)) {
        return;
    }
    let block = wid.x + wid.y * groups.x;
    // A dispatch in two dimensions may run past the last block.
    if (block >= params.buckets / SCAN) {
        return;
    }
    let h = block * SCAN + t;
    let c = atomicLoad(&bucket_fill[h]);
    scan_sums[t] = c;
    workgroupBarrier();
    scan_workgroup(t);
    atomicStore(&bucket_start[h], scan_sums[t] - c);
    if (t == SCAN - 1u) {
        block_sums[block] = scan_sums[t];
    }
}

@compute @workgroup_size(256)
fn scan_totals(@builtin(local_invocation_index) t: u32) {
    if (!workgroup_stale(t)) {
        return;
    }
    let blocks = params.buckets / SCAN;
    let run = (blocks + SCAN - 1u) / SCAN;
    let lo = min(t * run, blocks);
    let hi = min(lo + run, blocks);
    var sum = 0u;
    for (var b = lo; b < hi; b = b + 1u) {
        sum = sum + block_sums[b];
    }
    scan_sums[t] = sum;
    workgroupBarrier();
    scan_workgroup(t);
    var at = scan_sums[t] - sum;
    for (var b = lo; b < hi; b = b + 1u) {
        let c = block_sums[b];
        block_sums[b] = at;
        at = at + c;
    }
    if (t == SCAN - 1u) {
        atomicStore(&bucket_start[params.buckets], scan_sums[t]);
    }
}

@compute @workgroup_size(256)
fn scan_add(
    @builtin(local_invocation_index) t: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    if (!workgroup_stale(t)) {
        return;
    }
    let block = wid.x + wid.y * groups.x;
    // A dispatch in two dimensions may run past the last block.
    if (block >= params.buckets / SCAN) {
        return;
    }
    let h = block * SCAN + t;
    atomicAdd(&bucket_start[h], block_sums[block]);
    atomicStore(&bucket_fill[h], 0u);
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

// Each bucket's beads in increasing order of their slots, which the atomics of `place` left in
// whatever order they ran: the order the beads are re-sorted into is the same at every run.
@compute @workgroup_size(64)
fn order_buckets(@builtin(global_invocation_id) id: vec3<u32>) {
    let h = bead(id);
    if (h >= params.buckets || !stale()) {
        return;
    }
    let start = atomicLoad(&bucket_start[h]);
    let end = atomicLoad(&bucket_start[h + 1u]);
    for (var s = start + 1u; s < end; s = s + 1u) {
        let j = sorted[s];
        var k = s;
        while (k > start && sorted[k - 1u] > j) {
            sorted[k] = sorted[k - 1u];
            k = k - 1u;
        }
        sorted[k] = j;
    }
}

// A row's capacity here: at least the stride of the list (`gpu::ROW`).
const MAX_STRIDE: u32 = 32u;

// The new row of the bead that goes to slot i (its place in `sorted` where the beads are
// re-sorted, slot i itself where not; every state read here is at the slots before the build):
// the beads within reach in the 27 cells around its own, in increasing order of their ids, each
// with its new slot and with the stretch its pair held in the current row (none for a new pair).
@compute @workgroup_size(64)
fn rows(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n || !stale()) {
        return;
    }
    let was = select(i, sorted[i], sorting());
    let ci = cells[was];
    let oi = offsets[was];
    let first = i * params.stride;
    // (id, new slot) of each partner
    var row: array<vec2<u32>, MAX_STRIDE>;
    var len = 0u;
    var found = 0u;
    for (var dz = -1; dz <= 1; dz = dz + 1) {
        for (var dy = -1; dy <= 1; dy = dy + 1) {
            for (var dx = -1; dx <= 1; dx = dx + 1) {
                let c = ci.xyz + vec3<i32>(dx, dy, dz);
                let h = bucket(c);
                let end = atomicLoad(&bucket_start[h + 1u]);
                for (var s = atomicLoad(&bucket_start[h]); s < end; s = s + 1u) {
                    let j = sorted[s];
                    let cj = cells[j];
                    // A bucket holds other cells' beads too; each bead counts in its own cell.
                    if (j == was || any(cj.xyz != c)) {
                        continue;
                    }
                    let oj = offsets[j];
                    let d = vec3<f32>(ci.xyz - c) * params.cell + (oi.xyz - oj.xyz);
                    let reach = (oi.w + oj.w) * (1.0 + params.list.y) + params.list.x;
                    if (dot(d, d) >= reach * reach) {
                        continue;
                    }
                    found = found + 1u;
                    if (len == params.stride) {
                        continue;
                    }
                    // Insertion into the row, in order of ids.
                    let entry = vec2<u32>(u32(cj.w), select(j, s, sorting()));
                    var k = len;
                    while (k > 0u && row[k - 1u].x > entry.x) {
                        row[k] = row[k - 1u];
                        k = k - 1u;
                    }
                    row[k] = entry;
                    len = len + 1u;
                }
            }
        }
    }
    if (found > params.stride) {
        atomicMax(&flags[1], found);
    }
    // Both rows are in order of ids: one walk pairs each new partner with its entry in the
    // current row (at the bead's slot before the build, its partners' slots then too).
    let was_first = was * params.stride;
    let old_len = lengths[was].x;
    var q = 0u;
    for (var k = 0u; k < len; k = k + 1u) {
        let j = row[k].x;
        while (q < old_len && u32(cells[partners[was_first + q]].w) < j) {
            q = q + 1u;
        }
        var u = vec4<f32>(0.0);
        if (q < old_len && u32(cells[partners[was_first + q]].w) == j) {
            u = history[was_first + q];
        }
        new_partners[first + k] = row[k].y;
        new_history[first + k] = u;
    }
    lengths[i].y = len;
    // The walls within reach until the next build whatever the stirrer's angle.
    var mask = 0u;
    let yz = vec2<f32>(ci.yz) * params.cell + oi.yz;
    for (var k = 0u; k < params.walls; k = k + 1u) {
        let w = walls[k];
        let wet = params.film.w * params.film.z * 2.0 * oi.w;
        if (query(w, relative(w, ci, oi.xyz), yz, vec2<f32>(1.0, 0.0), true).distance < oi.w + wet + params.list.x) {
            mask = mask | (1u << k);
        }
    }
    wall_mask[i] = mask;
}

// The vec4s of a bead's state that move with it when the beads are re-sorted, before its
// walls' stretches: cell, offset, the two words of its fraction, velocity, end-of-step
// velocity, spin, end-of-step spin, force, torque, its two sums and what its guards saw.
const RECORD: u32 = 13u;

// With implicit films, a bead's q_n, impulse and kick of the step (`films.wgsl`) move with it
// too: the kick after the build reads them.
const FILM_RECORD: u32 = 6u;

fn film_record() -> u32 {
    return select(0u, FILM_RECORD, implicit());
}

fn record() -> u32 {
    return RECORD + film_record() + params.walls;
}

// The new rows become the list; the positions are remembered for the next staleness test; and
// where the beads are re-sorted, each bead's state is copied out for `unshuffle` to put at its
// new slot.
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
    let was = select(i, sorted[i], sorting());
    ref_cells[i] = cells[was];
    ref_offsets[i] = offsets[was];
    if (!sorting()) {
        return;
    }
    let r = i * record();
    shuffle[r] = bitcast<vec4<u32>>(cells[was]);
    shuffle[r + 1u] = bitcast<vec4<u32>>(offsets[was]);
    shuffle[r + 2u] = fractions[2u * was];
    shuffle[r + 3u] = fractions[2u * was + 1u];
    shuffle[r + 4u] = bitcast<vec4<u32>>(velocities[was]);
    shuffle[r + 5u] = bitcast<vec4<u32>>(v_end[was]);
    shuffle[r + 6u] = bitcast<vec4<u32>>(spins[was]);
    shuffle[r + 7u] = bitcast<vec4<u32>>(w_end[was]);
    shuffle[r + 8u] = bitcast<vec4<u32>>(forces[was]);
    shuffle[r + 9u] = bitcast<vec4<u32>>(torques[was]);
    shuffle[r + 10u] = bitcast<vec4<u32>>(sums[2u * was]);
    shuffle[r + 11u] = bitcast<vec4<u32>>(sums[2u * was + 1u]);
    shuffle[r + 12u] = bitcast<vec4<u32>>(seen[was]);
    for (var k = 0u; k < film_record(); k = k + 1u) {
        let v = array<u32, 3>(Q0, IMPULSE, KICK)[k / 2u];
        shuffle[r + RECORD + k] = bitcast<vec4<u32>>(solve[at(v, was) + k % 2u]);
    }
    let walls_at = r + RECORD + film_record();
    for (var k = 0u; k < params.walls; k = k + 1u) {
        shuffle[walls_at + k] = bitcast<vec4<u32>>(wall_history[was * params.walls + k]);
    }
}

// Each bead's state put at its new slot, from `commit`'s copy (a build that re-sorts).
@compute @workgroup_size(64)
fn unshuffle(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n || !stale()) {
        return;
    }
    let r = i * record();
    cells[i] = bitcast<vec4<i32>>(shuffle[r]);
    offsets[i] = bitcast<vec4<f32>>(shuffle[r + 1u]);
    fractions[2u * i] = shuffle[r + 2u];
    fractions[2u * i + 1u] = shuffle[r + 3u];
    velocities[i] = bitcast<vec4<f32>>(shuffle[r + 4u]);
    v_end[i] = bitcast<vec4<f32>>(shuffle[r + 5u]);
    spins[i] = bitcast<vec4<f32>>(shuffle[r + 6u]);
    w_end[i] = bitcast<vec4<f32>>(shuffle[r + 7u]);
    forces[i] = bitcast<vec4<f32>>(shuffle[r + 8u]);
    torques[i] = bitcast<vec4<f32>>(shuffle[r + 9u]);
    sums[2u * i] = bitcast<vec4<f32>>(shuffle[r + 10u]);
    sums[2u * i + 1u] = bitcast<vec4<f32>>(shuffle[r + 11u]);
    seen[i] = bitcast<vec4<f32>>(shuffle[r + 12u]);
    for (var k = 0u; k < film_record(); k = k + 1u) {
        let v = array<u32, 3>(Q0, IMPULSE, KICK)[k / 2u];
        solve[at(v, i) + k % 2u] = bitcast<vec4<f32>>(shuffle[r + RECORD + k]);
    }
    let walls_at = r + RECORD + film_record();
    for (var k = 0u; k < params.walls; k = k + 1u) {
        wall_history[i * params.walls + k] = bitcast<vec4<f32>>(shuffle[walls_at + k]);
    }
}

// The build is done: counted, and the list fresh.
@compute @workgroup_size(1)
fn built() {
    if (stale()) {
        atomicStore(&flags[0], 0u);
        atomicAdd(&flags[2], 1u);
    }
}
