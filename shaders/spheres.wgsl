// Beads as ray-cast sphere impostors: one instanced draw of camera-facing quads; each
// fragment intersects the view ray with the exact sphere, writes its true depth and shades it
// with a headlight, coloured by the bead's value through the colour-map texture.

struct Globals {
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    // World-space cut plane: normal (xyz) and offset (w); a bead is beyond it when
    // dot(normal, centre) > offset.
    cut: vec4<f32>,
    // x: cut mode (0 none, 1 hide the far side, 2 show only the slab |d| <= y), y: slab
    // half-thickness, z/w: the value range mapped onto the colour map.
    params: vec4<f32>,
    // Rotation of the stirrer (cos, sin) about x, for the rotating meshes; unused here.
    stirrer: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;
@group(0) @binding(1) var colour_map: texture_2d<f32>;
@group(0) @binding(2) var colour_sampler: sampler;

struct Bead {
    @location(0) centre_radius: vec4<f32>,
    @location(1) value: f32,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) view_pos: vec3<f32>,
    @location(1) centre: vec3<f32>,
    @location(2) radius: f32,
    @location(3) value: f32,
};

fn hidden(p: vec3<f32>) -> bool {
    let d = dot(g.cut.xyz, p) - g.cut.w;
    if (g.params.x == 1.0) {
        return d > 0.0;
    }
    if (g.params.x == 2.0) {
        return abs(d) > g.params.y;
    }
    return false;
}

@vertex
fn vs_main(@builtin(vertex_index) vi: u32, bead: Bead) -> VsOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    var out: VsOut;
    let r = bead.centre_radius.w;
    let c = (g.view * vec4<f32>(bead.centre_radius.xyz, 1.0)).xyz;
    out.centre = c;
    out.radius = r;
    out.value = bead.value;
    if (hidden(bead.centre_radius.xyz)) {
        out.clip = vec4<f32>(2.0, 2.0, 2.0, 1.0);
        out.view_pos = c;
        return out;
    }
    // The silhouette of a sphere seen in perspective is larger than r on the plane through
    // its centre; the quad is sized to enclose it (the margin covers off-axis stretching).
    let d2 = max(dot(c, c) - r * r, 1e-12);
    let s = 1.25 * r * sqrt(dot(c, c) / d2);
    let corner = corners[vi];
    let p = c + vec3<f32>(corner * s, 0.0);
    out.view_pos = p;
    out.clip = g.proj * vec4<f32>(p, 1.0);
    return out;
}

struct FsOut {
    @location(0) colour: vec4<f32>,
    @builtin(frag_depth) depth: f32,
};

@fragment
fn fs_main(in: VsOut) -> FsOut {
    let dir = normalize(in.view_pos);
    let b = dot(dir, in.centre);
    let disc = b * b - (dot(in.centre, in.centre) - in.radius * in.radius);
    if (disc < 0.0) {
        discard;
    }
    let t = b - sqrt(disc);
    let hit = t * dir;
    let n = (hit - in.centre) / in.radius;
    let clip = g.proj * vec4<f32>(hit, 1.0);
    let span = g.params.w - g.params.z;
    var u = 0.0;
    if (span > 0.0) {
        u = clamp((in.value - g.params.z) / span, 0.0, 1.0);
    }
    let base = textureSampleLevel(colour_map, colour_sampler, vec2<f32>(u, 0.5), 0.0).rgb;
    // Headlight: a surface facing the camera shows the colour map's colour exactly.
    let shade = 0.3 + 0.7 * max(n.z, 0.0);
    var out: FsOut;
    out.colour = vec4<f32>(base * shade, 1.0);
    out.depth = clip.z / clip.w;
    return out;
}
