// The mill's walls as triangle meshes: the chamber (static, drawn translucent) and the
// stirrer (rotating about x with the simulation). Fragments beyond the cut plane are
// discarded so the plane cuts the walls open as well as the beads.

struct Globals {
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    cut: vec4<f32>,
    params: vec4<f32>,
    stirrer: vec4<f32>,
};

struct Part {
    colour: vec4<f32>,
    // x: 1 when the part turns with the stirrer.
    flags: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;
@group(1) @binding(0) var<uniform> part: Part;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
};

fn turn(p: vec3<f32>) -> vec3<f32> {
    if (part.flags.x == 0.0) {
        return p;
    }
    let c = g.stirrer.x;
    let s = g.stirrer.y;
    return vec3<f32>(p.x, c * p.y - s * p.z, s * p.y + c * p.z);
}

@vertex
fn vs_main(@location(0) pos: vec3<f32>, @location(1) normal: vec3<f32>) -> VsOut {
    var out: VsOut;
    let w = turn(pos);
    out.world = w;
    out.normal = (g.view * vec4<f32>(turn(normal), 0.0)).xyz;
    out.clip = g.proj * g.view * vec4<f32>(w, 1.0);
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let d = dot(g.cut.xyz, in.world) - g.cut.w;
    if ((g.params.x == 1.0 && d > 0.0) || (g.params.x == 2.0 && abs(d) > g.params.y)) {
        discard;
    }
    let n = normalize(in.normal);
    let shade = 0.35 + 0.65 * abs(n.z);
    return vec4<f32>(part.colour.rgb * shade, part.colour.a);
}
