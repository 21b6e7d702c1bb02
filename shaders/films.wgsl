// The implicit films of `dem::films` on the device (compiled after `contact.wgsl`, whose
// declarations it uses): every film of a step, between beads and (with wetted walls) at the
// walls, solved together, so that beads move at the rate their films allow under any load, at
// the contact's time step and at any viscosity.
//
// With q = (v, ω) of every bead, M its masses and moments of inertia, C the films' assembled
// resistance held over the step (its magnitudes from the gaps at the step's start, each squeeze
// film's averaged over the gap its pair sweeps in the step, its directions at the middle of the
// step), g the drag of the moving walls' films, P = G + g with G every other force of the last
// evaluation, and A = Δt M⁻¹C, α = 1 + 1/√2:
//
//   (1 + αA)² q_d = (1 + α²A) q_n + Δt (½ + α²A) M⁻¹P      the drift velocity
//   x_{n+1} = x_n + Δt v_d
//   J = Δt (g − C q_d)                                     the films' impulse
//   q_{n+1} = q_n + M⁻¹ (½Δt (G_n + G_{n+1}) + J)
//
// as two solves of K = M + αΔt C by conjugate gradients, preconditioned by each bead's 3 × 3
// blocks of K. A film is kept at both of its beads' entries in the (full) neighbour list and
// evaluated from the bead of lower id, so its two beads see exactly opposite forces; each bead
// sums its own films, and the solver's dot products are summed by workgroups in a fixed tree, so
// a device gives the same bits at every run. Beads without a film take velocity Verlet's step
// exactly (their blocks of K are their masses) and stay out of the solve's norms, as on the CPU.
//
// The solver's iterations are dispatched indirectly: `cg_begin_*`, `cg_alpha` and `cg_beta` write
// the beads' grid into `build_plan[CG_GRID..]` while the solve goes on and zero workgroups once
// it has converged, so a converged solve costs no more than the dispatches of its iterations.

// The solver's vectors, each two vec4s a bead (translation, rotation) in `solve`.
const Q0: u32 = 0u;
const P0: u32 = 1u;
const RHS: u32 = 2u;
const KQ0: u32 = 3u;
const Y: u32 = 4u;
const QD: u32 = 5u;
const R: u32 = 6u;
const Z: u32 = 7u;
const P: u32 = 8u;
const KP: u32 = 9u;
const IMPULSE: u32 = 10u;
const KICK: u32 = 11u;
// the walls' drag g of the wetted walls' films (the film's force on the bead at rest)
const DRAG: u32 = 12u;
// (u = q_n + Δt M⁻¹P lives in QD's place until the second solve takes it)
const U: u32 = 5u;

// Where the solver's iterations read their workgroups in `build_plan`, and the beads' grid the
// host wrote for them to copy.
const CG_GRID: u32 = 66u;
const CG_BEADS: u32 = 69u;

// Each film at each of its beads' list entries: xyz its X11A averaged over the gap it sweeps
// times its normal (from the bead of higher id to the one of lower id) at the middle of the
// step, zero where there is no film; w the ln(1/ξ) its Y functions are the pair's factors times.
@group(0) @binding(30) var<storage, read_write> film: array<vec4<f32>>;
// The solver's thirteen vectors; then the inverses of each bead's translational and rotational
// blocks of K, three rows each (the first row's w is 1 where the bead has a film, `pre`); each
// workgroup's share of a dot product (two at a solve's start, `partial`); the solver's scalars
// (`scalars`: rz, its target, α, β; the iterations of this solve, 1 once it is done, the vector
// being solved for); and each bead's film at each wall of its mask (`wall_film_at`: X11A
// averaged over the gap it sweeps times the wall's normal at the middle of the step, ln(a/h);
// the y and z of the wall's closest point, and 1 where it turns). The solves, their iterations,
// those that stopped unconverged and the most one took, summed over the steps, are
// `flags[8..12]`.
@group(0) @binding(31) var<storage, read_write> solve: array<vec4<f32>>;

const VECTORS: u32 = 13u;

// Row k of bead i's inverse blocks.
fn pre(i: u32, k: u32) -> vec4<f32> {
    return solve[2u * VECTORS * params.n + 6u * i + k];
}

fn partial(g: u32) -> u32 {
    return 2u * VECTORS * params.n + 6u * params.n + g;
}

fn scalars() -> u32 {
    return partial((params.n + 63u) / 64u);
}

fn rz() -> f32 {
    return solve[scalars()].x;
}

fn wall_film_at(i: u32, k: u32) -> u32 {
    return scalars() + 2u + 2u * (i * params.walls + k);
}

fn done() -> bool {
    return solve[scalars() + 1u].y != 0.0;
}

fn iterations() -> f32 {
    return solve[scalars() + 1u].x;
}

const ALPHA: f32 = 1.7071067811865476;

fn at(k: u32, i: u32) -> u32 {
    return 2u * (k * params.n + i);
}

fn put(k: u32, i: u32, v: vec3<f32>, w: vec3<f32>) {
    solve[at(k, i)] = vec4<f32>(v, 0.0);
    solve[at(k, i) + 1u] = vec4<f32>(w, 0.0);
}

fn vel(k: u32, i: u32) -> vec3<f32> {
    return solve[at(k, i)].xyz;
}

fn spin(k: u32, i: u32) -> vec3<f32> {
    return solve[at(k, i) + 1u].xyz;
}

fn in_solve(i: u32) -> bool {
    return pre(i, 0u).w > 0.0;
}

fn mass(i: u32) -> f32 {
    return 1.0 / velocities[i].w;
}

fn inertia(i: u32) -> f32 {
    return 1.0 / spins[i].w;
}

// The drift velocity of a free mode of exponent x as a fraction of its starting one:
// φ(x) = (1 + α²x)/(1 + αx)² (`dem::films::drift_factor`).
fn drift_factor(x: f32) -> f32 {
    let d = 1.0 + ALPHA * x;
    return (1.0 + ALPHA * ALPHA * x) / (d * d);
}

// A squeeze film's sweep over the step: its gap and approach at the start, the reduced mass
// (the pair's, or the bead's at a wall), its exponent at the starting gap, the gaps that bound
// its resistance, and the resistance itself: X = sing/ξ + lg ln(1/ξ) at ξ = h/c (a pair:
// c = (a_i + a_j)/2, `PairFactors`; a wall: c = a, `WallFactors` with xa_sing/a).
struct Sweep {
    un: f32,
    h0: f32,
    m_red: f32,
    x0: f32,
    h_in: f32,
    h_out: f32,
    c: f32,
    sing: f32,
    lg: f32,
}

// X (without η) at gap h.
fn xa_at(s: Sweep, h: f32) -> f32 {
    let xi = h / s.c;
    return s.sing / xi + s.lg * log(1.0 / xi);
}

// ∫ X dh from the gap h0 to h1 (without η), X held at h_in below it and 0 beyond h_out
// (`dem::lubrication::xa_swept`, `wall_xa_swept`): c (sing ln ξ + lg ξ (1 − ln ξ)) between the
// ends. Over a short stretch, where f32 would lose the difference of the primitive's two ends,
// Simpson's rule (within 2e-5 of the integral there).
fn xa_swept(s: Sweep, h1: f32) -> f32 {
    let lo = min(s.h0, h1);
    let hi = min(max(s.h0, h1), s.h_out);
    if (hi <= lo) {
        return 0.0;
    }
    let below = max(min(s.h_in, hi) - lo, 0.0) * xa_at(s, s.h_in);
    let low = max(lo, s.h_in);
    if (hi <= low) {
        return below;
    }
    let w = hi - low;
    if (w < 0.2 * low) {
        return below + w / 6.0 * (xa_at(s, low) + 4.0 * xa_at(s, low + 0.5 * w) + xa_at(s, hi));
    }
    let x0 = low / s.c;
    let x1 = hi / s.c;
    let p0 = s.sing * log(x0) + s.lg * x0 * (1.0 - log(x0));
    let p1 = s.sing * log(x1) + s.lg * x1 * (1.0 - log(x1));
    return below + s.c * (p1 - p0);
}

// The exponent of the film averaged over a travel t, and f(t) = |un| Δt φ(x(t)) − t.
fn travel(s: Sweep, t: f32) -> vec2<f32> {
    var x = s.x0;
    if (t > 0.0) {
        let h1 = select(s.h0 + t, s.h0 - t, s.un < 0.0);
        x = params.film.x * xa_swept(s, h1) / t * params.dt / s.m_red;
    }
    return vec2<f32>(abs(s.un) * params.dt * drift_factor(x) - t, x);
}

// The squeeze mode's exponent over one step with the resistance averaged over the gap the
// pair sweeps (`dem::lubrication::swept_exponent`): the travel and the exponent solved
// together, by regula falsi with the Illinois step.
fn swept_exponent(s: Sweep) -> f32 {
    if (s.x0 < 0.05 || s.un == 0.0) {
        return s.x0;
    }
    let reach = abs(s.un) * params.dt;
    let t1 = reach * drift_factor(s.x0);
    let g1 = travel(s, t1);
    if (abs(g1.x) <= 1e-4 * t1) {
        return g1.y;
    }
    var a = 0.0;
    var fa = t1;
    var b = t1;
    var fb = g1.x;
    if (g1.x > 0.0) {
        let gr = travel(s, reach);
        if (gr.x >= 0.0) {
            return gr.y;
        }
        a = t1;
        fa = g1.x;
        b = reach;
        fb = gr.x;
    }
    var x = g1.y;
    var last = 0;
    for (var k = 0; k < 40; k = k + 1) {
        if (fb == fa) {
            break;
        }
        let t = (a * fb - b * fa) / (fb - fa);
        let g = travel(s, t);
        x = g.y;
        if (abs(g.x) <= 1e-4 * t || b - a <= 1e-6 * t) {
            break;
        }
        if (g.x > 0.0) {
            a = t;
            fa = g.x;
            if (last > 0) {
                fb = fb * 0.5;
            }
            last = 1;
        } else {
            b = t;
            fb = g.x;
            if (last < 0) {
                fa = fa * 0.5;
            }
            last = -1;
        }
    }
    return x;
}

// (n ⊗ n) a + (1 − n ⊗ n) b, a symmetric 3 × 3 block.
fn block(n: vec3<f32>, a: f32, b: f32) -> mat3x3<f32> {
    let nn = mat3x3<f32>(n * n.x, n * n.y, n * n.z);
    let i = mat3x3<f32>(vec3<f32>(1.0, 0.0, 0.0), vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(0.0, 0.0, 1.0));
    return nn * (a - b) + i * b;
}

// The inverse of a symmetric 3 × 3 block, as its rows.
fn put_inverse(i: u32, k: u32, m: mat3x3<f32>, flag: f32) {
    let c0 = cross(m[1], m[2]);
    let c1 = cross(m[2], m[0]);
    let c2 = cross(m[0], m[1]);
    let det = dot(m[0], c0);
    let at = 2u * VECTORS * params.n + 6u * i + k;
    solve[at] = vec4<f32>(c0 / det, flag);
    solve[at + 1u] = vec4<f32>(c1 / det, 0.0);
    solve[at + 2u] = vec4<f32>(c2 / det, 0.0);
}

// Collects bead i's films at the step's start (every listed pair in its film or entering it
// within the step), with the blocks of K and the step's q_n, P and u = q_n + Δt M⁻¹P.
@compute @workgroup_size(64)
fn films_build(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n) {
        return;
    }
    let ci = cells[i];
    let oi = offsets[i];
    let vi = velocities[i].xyz;
    let wi = spins[i].xyz;
    let m = mass(i);
    let ii = inertia(i);
    let eta = params.film.x;
    let s = ALPHA * params.dt;
    let f = params.pair_factors;
    var kv = mat3x3<f32>(vec3<f32>(m, 0.0, 0.0), vec3<f32>(0.0, m, 0.0), vec3<f32>(0.0, 0.0, m));
    var kw = mat3x3<f32>(vec3<f32>(ii, 0.0, 0.0), vec3<f32>(0.0, ii, 0.0), vec3<f32>(0.0, 0.0, ii));
    var films = 0u;
    let first = i * params.stride;
    for (var p = first; p < first + lengths[i].x; p = p + 1u) {
        film[p] = vec4<f32>(0.0);
        let j = partners[p];
        let cj = cells[j];
        let oj = offsets[j];
        // From the bead of lower id: both entries of a pair compute the same film.
        let lower = ci.w < cj.w;
        let d_ij = vec3<f32>((ci - cj).xyz) * params.cell + (oi.xyz - oj.xyz);
        let u_ij = vi - velocities[j].xyz;
        let d = select(-d_ij, d_ij, lower);
        let u = select(-u_ij, u_ij, lower);
        let aij = oi.w + oj.w;
        let r = length(d);
        if (r <= 1e-12 * aij) {
            continue;
        }
        let n = d / r;
        let h = r - aij;
        let h_out = params.film.z * aij;
        let un = dot(n, u);
        if (h >= h_out && h + min(un, 0.0) * params.dt >= h_out) {
            continue;
        }
        let h_in = params.film.y * aij;
        let mid = d + u * (0.5 * params.dt);
        var n_mid = n;
        if (dot(mid, mid) > 0.0) {
            n_mid = normalize(mid);
        }
        let xi = 2.0 * max(min(h, h_out), h_in) / aij;
        let ln = log(1.0 / xi);
        let m_red = m * mass(j) / (m + mass(j));
        let x0 = eta * (f[0].x / xi + f[0].y * ln) * params.dt / m_red;
        let x = swept_exponent(Sweep(un, h, m_red, x0, h_in, h_out, 0.5 * aij, f[0].x, f[0].y));
        let xa = x * m_red / (eta * params.dt);
        film[p] = vec4<f32>(n_mid * xa, ln);
        films = films + 1u;
        kv = kv + block(n_mid, xa, f[0].z * ln) * (eta * s);
        kw = kw + block(n_mid, 0.0, select(f[1].w, f[1].y, lower) * ln) * (eta * s);
    }
    // The films at the wetted walls of the bead's mask.
    var gv = vec3<f32>(0.0);
    var gw = vec3<f32>(0.0);
    var mask = select(0u, wall_mask[i], params.film.w > 0.0);
    let wf = params.wall_factors;
    let a = oi.w;
    let yz = vec2<f32>(ci.yz) * params.cell + oi.yz;
    // The stirrer halfway through the step.
    let half = 0.5 * turning.omega * params.dt;
    let dir = turning.dir;
    let dir_half = vec2<f32>(
        cos(half) * dir.x - sin(half) * dir.y,
        sin(half) * dir.x + cos(half) * dir.y
    );
    for (var k = 0u; k < params.walls; k = k + 1u) {
        solve[wall_film_at(i, k)] = vec4<f32>(0.0);
    }
    while (mask != 0u) {
        let k = firstTrailingBit(mask);
        mask = mask & (mask - 1u);
        let w = walls[k];
        let rel = relative(w, ci, oi.xyz);
        let q = query(w, rel, yz, dir, false);
        let h = q.distance - a;
        let h_in = params.film.y * 2.0 * a;
        let h_out = params.film.z * 2.0 * a;
        let un = dot(q.normal, vi - q.velocity);
        if (h >= h_out && h + min(un, 0.0) * params.dt >= h_out) {
            continue;
        }
        // The wall as the bead meets it at the middle of the step.
        let shift = vi * (0.5 * params.dt);
        let qm = query(w, rel + shift, yz + shift.yz, dir_half, false);
        let n = qm.normal;
        let hc = max(min(h, h_out), h_in);
        let ln = log(a / hc);
        let x0 = eta * (wf[0].x / hc + wf[0].y * ln) * params.dt / m;
        let x = swept_exponent(Sweep(un, h, m, x0, h_in, h_out, a, wf[0].x / a, wf[0].y));
        let xa = x * m / (eta * params.dt);
        let at = wall_film_at(i, k);
        solve[at] = vec4<f32>(n * xa, ln);
        solve[at + 1u] = vec4<f32>(qm.arm, select(0.0, 1.0, w.rotating != 0u), 0.0);
        films = films + 1u;
        kv = kv + block(n, xa, wf[0].z * ln) * (eta * s);
        kw = kw + block(n, 0.0, wf[1].x * ln) * (eta * s);
        // g = C_w (v_w, 0): the film's force on the bead at rest.
        let g = wall_resist(n, xa, ln, -qm.velocity, vec3<f32>(0.0));
        gv = gv - g[0];
        gw = gw - g[1];
    }
    let flag = select(0.0, 1.0, films > 0u);
    put_inverse(i, 0u, kv, flag);
    put_inverse(i, 3u, kw, 0.0);
    // P = G + g: the other forces of the last evaluation, gravity, and the walls' drag.
    let pv = forces[i].xyz + params.gravity.xyz * m + gv;
    let pw = torques[i].xyz + gw;
    put(Q0, i, vi, wi);
    put(P0, i, pv, pw);
    put(DRAG, i, gv, gw);
    put(U, i, vi + pv * (params.dt / m), wi + pw * (params.dt / ii));
}

// A wall film's resistance to a bead moving at u relative to the wall with spin w (the
// negative of `wall_film`'s force and torque), from its X11A times its normal and its ln(a/h).
fn wall_resist(n: vec3<f32>, xa: f32, ln: f32, u: vec3<f32>, w: vec3<f32>) -> array<vec3<f32>, 2> {
    let f = params.wall_factors;
    let eta = params.film.x;
    let un = dot(u, n);
    let ut = u - n * un;
    let w_t = w - n * dot(w, n);
    return array<vec3<f32>, 2>(
        eta * (n * (xa * un) + ut * (f[0].z * ln) - cross(n, w) * (f[0].w * ln)),
        eta * (cross(n, u) * (f[0].w * ln) + w_t * (f[1].x * ln))
    );
}

// Bead i's wall film at the wall of mask bit k: its normal, X11A and ln(a/h) (X11A 0: none).
fn wall_film_of(i: u32, k: u32) -> vec4<f32> {
    let m = solve[wall_film_at(i, k)];
    let xa = length(m.xyz);
    if (xa == 0.0) {
        return vec4<f32>(0.0);
    }
    return vec4<f32>(m.xyz / xa, xa);
}

// (C q)_i for the solver's vector k: the films' resistance to those velocities, the negative
// of their forces on bead i.
fn resist(k: u32, i: u32) -> array<vec3<f32>, 2> {
    let f = params.pair_factors;
    let eta = params.film.x;
    let idi = cells[i].w;
    let qv = vel(k, i);
    let qw = spin(k, i);
    var cv = vec3<f32>(0.0);
    var cw = vec3<f32>(0.0);
    let first = i * params.stride;
    for (var p = first; p < first + lengths[i].x; p = p + 1u) {
        let fc = film[p];
        let xa = length(fc.xyz);
        if (xa == 0.0) {
            continue;
        }
        let j = partners[p];
        let lower = idi < cells[j].w;
        let a_v = select(vel(k, j), qv, lower);
        let b_v = select(qv, vel(k, j), lower);
        let a_w = select(spin(k, j), qw, lower);
        let b_w = select(qw, spin(k, j), lower);
        let n = fc.xyz / xa;
        let ln = fc.w;
        let u = a_v - b_v;
        let un = dot(u, n);
        let ut = u - n * un;
        let nxu = cross(n, u);
        let wa_t = a_w - n * dot(a_w, n);
        let wb_t = b_w - n * dot(b_w, n);
        // The force on the bead of lower id; the other's is its opposite.
        let force = -eta * (n * (xa * un) + ut * (f[0].z * ln) - cross(n, a_w) * (f[0].w * ln)
            - cross(n, b_w) * (f[1].x * ln));
        if (lower) {
            cv = cv - force;
            cw = cw + eta * (nxu * (f[0].w * ln) + wa_t * (f[1].y * ln) + wb_t * (f[1].z * ln));
        } else {
            cv = cv + force;
            cw = cw + eta * (nxu * (f[1].x * ln) + wa_t * (f[1].z * ln) + wb_t * (f[1].w * ln));
        }
    }
    // The films at the walls (the walls' own motion is in the drag, not here).
    var mask = select(0u, wall_mask[i], params.film.w > 0.0);
    while (mask != 0u) {
        let k = firstTrailingBit(mask);
        mask = mask & (mask - 1u);
        let wf = wall_film_of(i, k);
        if (wf.w > 0.0) {
            let c = wall_resist(wf.xyz, wf.w, solve[wall_film_at(i, k)].w, qv, qw);
            cv = cv + c[0];
            cw = cw + c[1];
        }
    }
    return array<vec3<f32>, 2>(cv, cw);
}

// (K q)_i = M q_i + αΔt (C q)_i for the solver's vector k.
fn apply_k(k: u32, i: u32) -> array<vec3<f32>, 2> {
    let c = resist(k, i);
    let s = ALPHA * params.dt;
    return array<vec3<f32>, 2>(vel(k, i) * mass(i) + c[0] * s, spin(k, i) * inertia(i) + c[1] * s);
}

// z = P⁻¹ r for bead i: both blocks applied to the residual in R.
fn precondition(i: u32) -> array<vec3<f32>, 2> {
    let rv = vel(R, i);
    let rw = spin(R, i);
    return array<vec3<f32>, 2>(
        vec3<f32>(dot(pre(i, 0u).xyz, rv), dot(pre(i, 1u).xyz, rv), dot(pre(i, 2u).xyz, rv)),
        vec3<f32>(dot(pre(i, 3u).xyz, rw), dot(pre(i, 4u).xyz, rw), dot(pre(i, 5u).xyz, rw))
    );
}

// The right-hand side of the first solve: M q_n + ½Δt P + α²Δt C u.
@compute @workgroup_size(64)
fn films_rhs(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n) {
        return;
    }
    let c = resist(U, i);
    let s = ALPHA * ALPHA * params.dt;
    put(
        RHS,
        i,
        vel(Q0, i) * mass(i) + vel(P0, i) * (0.5 * params.dt) + c[0] * s,
        spin(Q0, i) * inertia(i) + spin(P0, i) * (0.5 * params.dt) + c[1] * s
    );
}

// K q_n, and the first solve's guess y = M⁻¹ K q_n (exact in a steady drift); a bead without a
// film has its answer, M⁻¹ rhs, at once.
@compute @workgroup_size(64)
fn films_guess(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n) {
        return;
    }
    let kq = apply_k(Q0, i);
    put(KQ0, i, kq[0], kq[1]);
    if (in_solve(i)) {
        put(Y, i, kq[0] / mass(i), kq[1] / inertia(i));
    } else {
        put(Y, i, vel(RHS, i) / mass(i), spin(RHS, i) / inertia(i));
    }
}

var<workgroup> bead_sums: array<vec2<f32>, 64>;

// The workgroup's sum of each invocation's `x`, into `partials` (invocations past the beads
// give zeros): a fixed tree, the same bits at every run.
fn share(id: vec3<u32>, t: u32, x: vec2<f32>) {
    bead_sums[t] = x;
    workgroupBarrier();
    for (var w = 32u; w > 0u; w = w >> 1u) {
        if (t < w) {
            bead_sums[t] = bead_sums[t] + bead_sums[t + w];
        }
        workgroupBarrier();
    }
    let g = bead(id) / 64u;
    if (t == 0u && g < (params.n + 63u) / 64u) {
        solve[partial(g)] = vec4<f32>(bead_sums[0], 0.0, 0.0);
    }
}

// A solve's start from the guess in x (its K x in kx, or computed here): r = rhs − K x,
// z = P⁻¹ r, p = z, and the shares of rhs·P⁻¹rhs and r·z. A bead without a film has its answer
// in x already and stays out.
fn start(i: u32, x: u32, known: bool) -> vec2<f32> {
    if (!in_solve(i)) {
        put(R, i, vec3<f32>(0.0), vec3<f32>(0.0));
        put(P, i, vec3<f32>(0.0), vec3<f32>(0.0));
        put(Z, i, vec3<f32>(0.0), vec3<f32>(0.0));
        return vec2<f32>(0.0);
    }
    var kx: array<vec3<f32>, 2>;
    if (known) {
        kx = array<vec3<f32>, 2>(vel(KQ0, i), spin(KQ0, i));
    } else {
        kx = apply_k(x, i);
    }
    let bv = vel(RHS, i);
    let bw = spin(RHS, i);
    // rhs·P⁻¹rhs, with the blocks applied to rhs in R's place first.
    put(R, i, bv, bw);
    let zb = precondition(i);
    put(R, i, bv - kx[0], bw - kx[1]);
    let z = precondition(i);
    put(Z, i, z[0], z[1]);
    put(P, i, z[0], z[1]);
    return vec2<f32>(
        dot(bv, zb[0]) + dot(bw, zb[1]),
        dot(bv - kx[0], z[0]) + dot(bw - kx[1], z[1])
    );
}

// The first solve, K y = rhs, from y = M⁻¹ K q_n.
@compute @workgroup_size(64)
fn films_start_drift(@builtin(global_invocation_id) id: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let i = bead(id);
    var x = vec2<f32>(0.0);
    if (i < params.n) {
        x = start(i, Y, false);
    }
    share(id, t, x);
}

// The second solve, K q_d = M y, from q_d = q_n, whose K q_n is known; a bead without a film
// has q_d = y.
@compute @workgroup_size(64)
fn films_start_velocity(@builtin(global_invocation_id) id: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let i = bead(id);
    var x = vec2<f32>(0.0);
    if (i < params.n) {
        put(RHS, i, vel(Y, i) * mass(i), spin(Y, i) * inertia(i));
        if (in_solve(i)) {
            put(QD, i, vel(Q0, i), spin(Q0, i));
        } else {
            put(QD, i, vel(Y, i), spin(Y, i));
        }
        x = start(i, QD, true);
    }
    share(id, t, x);
}

var<workgroup> film_sums: array<vec2<f32>, 256>;

// The sum of the workgroups' shares, by the one workgroup of 256 invocations (each its stride
// of the shares in order, then a fixed tree).
fn summed(t: u32) -> vec2<f32> {
    var s = vec2<f32>(0.0);
    let count = (params.n + 63u) / 64u;
    for (var g = t; g < count; g = g + 256u) {
        s = s + solve[partial(g)].xy;
    }
    film_sums[t] = s;
    workgroupBarrier();
    for (var w = 128u; w > 0u; w = w >> 1u) {
        if (t < w) {
            film_sums[t] = film_sums[t] + film_sums[t + w];
        }
        workgroupBarrier();
    }
    return film_sums[0];
}

// Whether the solve goes on; its iterations' workgroups planned accordingly.
fn plan_iterations(go: bool) {
    for (var k = 0u; k < 3u; k = k + 1u) {
        build_plan[CG_GRID + k] = select(0u, build_plan[CG_BEADS + k], go);
    }
    solve[scalars() + 1u].y = select(1.0, 0.0, go);
}

// A solve begins: rz and its target, tol² rhs·P⁻¹rhs, from the start's shares. `x` is the
// vector solved for, the first solve's y or the second's q_d.
fn begin(t: u32, x: u32) {
    let s = summed(t);
    if (t == 0u) {
        solve[scalars()] = vec4<f32>(s.y, params.implicit.y * s.x, 0.0, 0.0);
        solve[scalars() + 1u] = vec4<f32>(0.0, 0.0, f32(x), 0.0);
        plan_iterations(s.y > params.implicit.y * s.x);
    }
}

@compute @workgroup_size(256)
fn cg_begin_drift(@builtin(local_invocation_index) t: u32) {
    begin(t, Y);
}

@compute @workgroup_size(256)
fn cg_begin_velocity(@builtin(local_invocation_index) t: u32) {
    begin(t, QD);
}

// An iteration's K p, and the shares of p·Kp.
@compute @workgroup_size(64)
fn cg_kp(@builtin(global_invocation_id) id: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let i = bead(id);
    var x = vec2<f32>(0.0);
    if (i < params.n && in_solve(i)) {
        let kp = apply_k(P, i);
        put(KP, i, kp[0], kp[1]);
        x.x = dot(vel(P, i), kp[0]) + dot(spin(P, i), kp[1]);
    }
    share(id, t, x);
}

// α = rz / p·Kp; a direction of no curvature (p·Kp ≤ 0, rounding only) ends the solve.
@compute @workgroup_size(256)
fn cg_alpha(@builtin(local_invocation_index) t: u32) {
    if (done()) {
        return;
    }
    let s = summed(t);
    if (t == 0u) {
        if (s.x <= 0.0) {
            plan_iterations(false);
        } else {
            solve[scalars()].z = rz() / s.x;
        }
    }
}

// x += αp, r −= αKp, z = P⁻¹r, and the shares of the new r·z.
@compute @workgroup_size(64)
fn cg_update(@builtin(global_invocation_id) id: vec3<u32>, @builtin(local_invocation_index) t: u32) {
    let i = bead(id);
    var x = vec2<f32>(0.0);
    if (i < params.n && in_solve(i)) {
        let a = solve[scalars()].z;
        let xk = u32(solve[scalars() + 1u].z);
        put(xk, i, vel(xk, i) + vel(P, i) * a, spin(xk, i) + spin(P, i) * a);
        let rv = vel(R, i) - vel(KP, i) * a;
        let rw = spin(R, i) - spin(KP, i) * a;
        put(R, i, rv, rw);
        let z = precondition(i);
        put(Z, i, z[0], z[1]);
        x.x = dot(rv, z[0]) + dot(rw, z[1]);
    }
    share(id, t, x);
}

// β = rz_new / rz; the solve stops at its target or its iterations' limit.
@compute @workgroup_size(256)
fn cg_beta(@builtin(local_invocation_index) t: u32) {
    if (done()) {
        return;
    }
    let s = summed(t);
    if (t == 0u) {
        let it = iterations() + 1.0;
        solve[scalars()].w = s.x / rz();
        solve[scalars()].x = s.x;
        solve[scalars() + 1u].x = it;
        plan_iterations(s.x > solve[scalars()].y && it < params.implicit.z);
    }
}

// p = z + βp.
@compute @workgroup_size(64)
fn cg_direction(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n || !in_solve(i)) {
        return;
    }
    let b = solve[scalars()].w;
    put(P, i, vel(Z, i) + vel(P, i) * b, spin(Z, i) + spin(P, i) * b);
}

// A solve is done: its iterations counted, and whether it reached its target.
@compute @workgroup_size(1)
fn cg_end() {
    let it = u32(iterations());
    atomicAdd(&flags[8], 1u);
    atomicAdd(&flags[9], it);
    atomicMax(&flags[11], it);
    if (rz() > solve[scalars()].y) {
        atomicAdd(&flags[10], 1u);
    }
    solve[scalars() + 1u].y = 1.0;
}

// The step's velocities from the drift velocity q_d: the films' impulse J = −Δt C q_d (C q_d
// from the second solve's residual r = M y − K q_d, no pass over the films), the drift velocity
// into the beads' velocities for the drift, the end of the step predicted for the dashpots,
// and what the second half kick adds to q_d besides the new forces' half kick.
@compute @workgroup_size(64)
fn films_end(@builtin(global_invocation_id) id: vec3<u32>) {
    let i = bead(id);
    if (i >= params.n) {
        return;
    }
    let m = mass(i);
    let ii = inertia(i);
    let dt = params.dt;
    var jv = vec3<f32>(0.0);
    var jw = vec3<f32>(0.0);
    let qv = vel(QD, i);
    let qw = spin(QD, i);
    if (in_solve(i)) {
        // J = Δt (g − C q_d).
        let s = 1.0 / (ALPHA * dt);
        jv = (vel(DRAG, i) - (vel(RHS, i) - vel(R, i) - qv * m) * s) * dt;
        jw = (spin(DRAG, i) - (spin(RHS, i) - spin(R, i) - qw * ii) * s) * dt;
    }
    put(IMPULSE, i, jv, jw);
    // The forces' half kick: G, without the drag, which is in J.
    let gv = vel(P0, i) - vel(DRAG, i);
    let gw = spin(P0, i) - spin(DRAG, i);
    let hv = gv * (0.5 * dt) + jv;
    let hw = gw * (0.5 * dt) + jw;
    let v0 = vel(Q0, i);
    let w0 = spin(Q0, i);
    velocities[i] = vec4<f32>(qv, velocities[i].w);
    spins[i] = vec4<f32>(qw, spins[i].w);
    v_end[i] = vec4<f32>(v0 + (hv + gv * (0.5 * dt)) / m, 0.0);
    w_end[i] = vec4<f32>(w0 + (hw + gw * (0.5 * dt)) / ii, 0.0);
    put(KICK, i, v0 + hv / m - qv, w0 + hw / ii - qw);
    // The walls' films over the step, at the drift velocity: the work J_w · v_w the walls do
    // (which the films take besides the kinetic energy, in the kick), and their torques about x.
    var mask = select(0u, wall_mask[i], params.film.w > 0.0);
    var tally = sums[2u * i];
    var took = 0.0;
    while (mask != 0u) {
        let k = firstTrailingBit(mask);
        mask = mask & (mask - 1u);
        let wf = wall_film_of(i, k);
        if (wf.w == 0.0) {
            continue;
        }
        let at = solve[wall_film_at(i, k) + 1u];
        let arm = at.xy;
        let vw = select(vec3<f32>(0.0), vec3<f32>(0.0, -turning.omega * arm.y, turning.omega * arm.x), at.z > 0.0);
        let c = wall_resist(wf.xyz, wf.w, solve[wall_film_at(i, k)].w, qv - vw, qw);
        let j = -c[0] * dt;
        let work = dot(j, vw);
        tally.z = tally.z + work;
        took = took + work;
        let torque_x = (arm.x * j.z - arm.y * j.y) / dt;
        if (at.z > 0.0) {
            tally.x = tally.x + torque_x;
        } else {
            tally.y = tally.y - torque_x;
        }
    }
    if (params.film.w > 0.0) {
        sums[2u * i] = tally;
        sums[2u * i + 1u].z = sums[2u * i + 1u].z + took;
    }
}
