// The CANDIDE-3 head: blendshape deformation, pose, shading and wireframe.
//
// Deformation runs once per vertex and frame, in the compute pass `cs_positions`:
// p = base[v] + Σ_k weight_k · delta[unit_k · n + v] over the active units (AUs and SUs
// with a non-zero weight). The draws read those positions, recompute each vertex's normal
// from its triangle fan (so lighting follows the shape) and apply the pose matrix.
//
// No loop here runs inside another: lavapipe (Mesa 22.3) leaks about 200 KB on every
// draw or dispatch of a shader with nested loops over storage buffers, which is what the
// per-vertex deformation inside the fan walk used to be.

struct Uniforms {
    view_proj: mat4x4<f32>,
    model: mat4x4<f32>,
    eye: vec4<f32>,
    // Direction toward the key light (world space), w unused.
    light: vec4<f32>,
    skin: vec4<f32>,
    hair: vec4<f32>,
    // x: vertices, y: active units, z and w unused (padding).
    counts: vec4<u32>,
    wire_colour: vec4<f32>,
    // The hair/skin border (see `candide::Hairline`): centre and softness, knot angles,
    // heights and slopes.
    hair_centre: vec4<f32>,
    hair_angles: vec4<f32>,
    hair_heights: vec4<f32>,
    hair_slopes: vec4<f32>,
};

struct ActiveUnit {
    unit: u32,
    weight: f32,
};

@group(0) @binding(0) var<uniform> u: Uniforms;
@group(0) @binding(1) var<storage, read> base: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> deltas: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> active_units: array<ActiveUnit>;
@group(0) @binding(4) var<storage, read> fan_offsets: array<u32>;
@group(0) @binding(5) var<storage, read> fan_pairs: array<vec2<u32>>;
@group(0) @binding(6) var face_texture: texture_2d<f32>;
@group(0) @binding(7) var face_sampler: sampler;

// Pass outputs: positions written by `cs_positions`, read by the draws and `cs_deform`.
@group(1) @binding(0) var<storage, read_write> positions_out: array<vec4<f32>>;
@group(1) @binding(1) var<storage, read> positions: array<vec4<f32>>;

fn local_position(v: u32) -> vec3<f32> {
    let n = u.counts.x;
    var p = base[v].xyz;
    for (var k = 0u; k < u.counts.y; k++) {
        let a = active_units[k];
        p += a.weight * deltas[a.unit * n + v].xyz;
    }
    return p;
}

fn local_normal(v: u32, p: vec3<f32>) -> vec3<f32> {
    var s = vec3<f32>(0.0);
    for (var i = fan_offsets[v]; i < fan_offsets[v + 1u]; i++) {
        let pair = fan_pairs[i];
        s += cross(positions[pair.x].xyz - p, positions[pair.y].xyz - p);
    }
    let l = length(s);
    if l < 1e-12 {
        return vec3<f32>(0.0, 0.0, 1.0);
    }
    return s / l;
}

struct Deformed {
    world: vec3<f32>,
    normal: vec3<f32>,
};

@compute @workgroup_size(64)
fn cs_positions(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    if v >= u.counts.x {
        return;
    }
    positions_out[v] = vec4<f32>(local_position(v), 1.0);
}

fn deform(v: u32) -> Deformed {
    let p = positions[v].xyz;
    let n = local_normal(v, p);
    var out: Deformed;
    out.world = (u.model * vec4<f32>(p, 1.0)).xyz;
    out.normal = normalize((u.model * vec4<f32>(n, 0.0)).xyz);
    return out;
}

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) surface: vec4<f32>,
    // The neutral point on the unsmoothed triangles, where the hairline is decided per
    // pixel (as the painted texture decides it on the mask).
    @location(4) neutral: vec3<f32>,
};

@vertex
fn vs_main(
    @builtin(vertex_index) v: u32,
    @location(0) uv: vec2<f32>,
    @location(1) surface: vec4<f32>,
    @location(2) flat: vec3<f32>,
) -> VsOut {
    let d = deform(v);
    var out: VsOut;
    out.clip = u.view_proj * vec4<f32>(d.world, 1.0);
    out.world = d.world;
    out.normal = d.normal;
    out.uv = uv;
    out.surface = surface;
    out.neutral = flat;
    return out;
}

// `Hairline::coverage`: the border's height, a monotone cubic Hermite curve over |φ|
// around the skull's vertical axis through the knots, then a soft step across it.
fn hair_coverage(p: vec3<f32>) -> f32 {
    let d = p - u.hair_centre.xyz;
    let phi = atan2(abs(d.x), d.z);
    let a = u.hair_angles;
    let y = u.hair_heights;
    let m = u.hair_slopes;
    var h = y.w;
    if phi <= a.w {
        var i = 0u;
        if phi > a.y {
            i = 1u;
        }
        if phi > a.z {
            i = 2u;
        }
        let dx = a[i + 1u] - a[i];
        let s = clamp((phi - a[i]) / dx, 0.0, 1.0);
        let s2 = s * s;
        let s3 = s2 * s;
        h = (2.0 * s3 - 3.0 * s2 + 1.0) * y[i] + (s3 - 2.0 * s2 + s) * dx * m[i]
            + (3.0 * s2 - 2.0 * s3) * y[i + 1u] + (s3 - s2) * dx * m[i + 1u];
    }
    let w = u.hair_centre.w;
    return smoothstep(-w, w, p.y - h);
}

const MOUTH: vec3<f32> = vec3<f32>(0.09, 0.015, 0.02);
const TEETH: vec3<f32> = vec3<f32>(0.42, 0.39, 0.32);

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let tex = textureSample(face_texture, face_sampler, in.uv).rgb;
    // Hair may grow on the mask and the shell (surface.y); the border decides where it
    // does. On the mask the texture shows it, painted from the same border, but it still
    // shines as hair.
    let hair = in.surface.y * hair_coverage(in.neutral);
    var material = mix(u.skin.rgb, u.hair.rgb, hair);
    material = mix(material, MOUTH, in.surface.z);
    material = mix(material, TEETH, in.surface.w);
    let albedo = mix(tex, material, in.surface.x);

    let n = normalize(in.normal);
    let view = normalize(u.eye.xyz - in.world);
    let key = normalize(u.light.xyz);
    // A fill light from the other side and a sky/ground ambient keep the shadow side readable.
    let fill = normalize(vec3<f32>(-key.x, 0.2, key.z));
    let diffuse = max(dot(n, key), 0.0) * 0.85 + max(dot(n, fill), 0.0) * 0.25;
    let ambient = mix(0.10, 0.22, n.y * 0.5 + 0.5);
    let half_vec = normalize(key + view);
    // Skin is only a little glossy; hair and the mouth's inside less so.
    let gloss = 0.22 * (1.0 - 0.8 * hair) * (1.0 - in.surface.z);
    let specular = gloss * pow(max(dot(n, half_vec), 0.0), 32.0);
    let colour = albedo * (ambient + diffuse) + vec3<f32>(specular);
    return vec4<f32>(colour, 1.0);
}

@vertex
fn vs_wire(@builtin(vertex_index) v: u32) -> @builtin(position) vec4<f32> {
    let d = deform(v);
    var clip = u.view_proj * vec4<f32>(d.world, 1.0);
    // Pull the lines a little toward the camera so they win the depth test on their faces.
    clip.z -= 0.002 * clip.w;
    return clip;
}

@fragment
fn fs_wire() -> @location(0) vec4<f32> {
    return u.wire_colour;
}

// The same deformation for the CPU/GPU agreement test: world position, normal and
// clip-space position of every vertex.
struct DeformedOut {
    world: vec4<f32>,
    normal: vec4<f32>,
    clip: vec4<f32>,
};

@group(1) @binding(2) var<storage, read_write> deformed: array<DeformedOut>;

@compute @workgroup_size(64)
fn cs_deform(@builtin(global_invocation_id) id: vec3<u32>) {
    let v = id.x;
    if v >= u.counts.x {
        return;
    }
    let d = deform(v);
    deformed[v].world = vec4<f32>(d.world, 1.0);
    deformed[v].normal = vec4<f32>(d.normal, 0.0);
    deformed[v].clip = u.view_proj * vec4<f32>(d.world, 1.0);
}
