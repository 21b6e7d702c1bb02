// A coarse-grained field (speed or spin of the beads, averaged on a grid) drawn as a texture
// on a rectangle of the cut plane. The rectangle's corners come in a uniform, in texture
// order (top left, top right, bottom right, bottom left). The texture holds the values (one
// texel per grid node, negative where there are no beads: transparent); they are coloured
// through the beads' colour map and range, so one legend serves both. It is an overlay: drawn
// after the beads and the stirrer without a depth test, so the map stays readable whichever
// side the camera looks from.

struct Globals {
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    cut: vec4<f32>,
    params: vec4<f32>,
    stirrer: vec4<f32>,
};

struct Quad {
    corners: array<vec4<f32>, 4>,
};

@group(0) @binding(0) var<uniform> g: Globals;
@group(0) @binding(1) var colour_map: texture_2d<f32>;
@group(0) @binding(2) var colour_sampler: sampler;
@group(1) @binding(0) var<uniform> quad: Quad;
@group(1) @binding(1) var field: texture_2d<f32>;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> VsOut {
    var corner = array<u32, 6>(0u, 1u, 2u, 0u, 2u, 3u);
    var uvs = array<vec2<f32>, 4>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    let k = corner[vi];
    var out: VsOut;
    out.clip = g.proj * g.view * vec4<f32>(quad.corners[k].xyz, 1.0);
    out.uv = uvs[k];
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let size = vec2<f32>(textureDimensions(field));
    let texel = vec2<i32>(clamp(floor(in.uv * size), vec2<f32>(0.0), size - 1.0));
    let v = textureLoad(field, texel, 0).r;
    if (v < 0.0) {
        discard;
    }
    let t = clamp((v - g.params.z) / max(g.params.w - g.params.z, 1e-30), 0.0, 1.0);
    return vec4<f32>(textureSampleLevel(colour_map, colour_sampler, vec2<f32>(t, 0.5), 0.0).rgb, 1.0);
}
