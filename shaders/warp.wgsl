// Bilinear backward warp D(f, u)(p) = f(p + u(p)); same arithmetic as `chad::model::warp::warp_cpu`.
// The field is `2 × fh × fw` (x offsets, then y offsets, in output pixels). When `fh × fw` differs from
// `h × w` it is first upsampled bilinearly (half-pixel convention, edge-clamped), as
// `chad::model::upsample::upsample_cpu` does.

// `image` = (c, h, w, unused), `field` = (fh, fw, unused, unused).
struct Params {
    image: vec4<u32>,
    field: vec4<u32>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> image: array<f32>;
@group(0) @binding(2) var<storage, read> field: array<f32>;
@group(0) @binding(3) var<storage, read_write> out_image: array<f32>;

// One axis of `bilinear_matrix(n_out, n_in)`: the two source indices and the weight of the second.
struct Tap {
    i0: u32,
    i1: u32,
    w: f32,
}

fn tap(o: u32, n_out: u32, n_in: u32) -> Tap {
    let src = clamp((f32(o) + 0.5) * f32(n_in) / f32(n_out) - 0.5, 0.0, f32(n_in - 1u));
    let i0 = u32(floor(src));
    let i1 = min(i0 + 1u, n_in - 1u);
    return Tap(i0, i1, src - f32(i0));
}

fn field_at(comp: u32, i: u32, j: u32) -> f32 {
    let fh = params.field.x;
    let fw = params.field.y;
    let base = comp * fh * fw;
    if (fh == params.image.y && fw == params.image.z) {
        return field[base + i * fw + j];
    }
    let r = tap(i, params.image.y, fh);
    let q = tap(j, params.image.z, fw);
    let a = (1.0 - q.w) * field[base + r.i0 * fw + q.i0] + q.w * field[base + r.i0 * fw + q.i1];
    let b = (1.0 - q.w) * field[base + r.i1 * fw + q.i0] + q.w * field[base + r.i1 * fw + q.i1];
    return (1.0 - r.w) * a + r.w * b;
}

@compute @workgroup_size(16, 16, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let j = gid.x;
    let i = gid.y;
    let h = params.image.y;
    let w = params.image.z;
    if (i >= h || j >= w) {
        return;
    }
    let hw = h * w;
    let p = i * w + j;
    let px = clamp(f32(j) + field_at(0u, i, j), 0.0, f32(w - 1u));
    let py = clamp(f32(i) + field_at(1u, i, j), 0.0, f32(h - 1u));
    let x0 = min(floor(px), f32(w - 2u));
    let y0 = min(floor(py), f32(h - 2u));
    let wx = px - x0;
    let wy = py - y0;
    let q = u32(y0) * w + u32(x0);
    for (var ch = 0u; ch < params.image.x; ch = ch + 1u) {
        let o = ch * hw;
        let top = (1.0 - wx) * image[o + q] + wx * image[o + q + 1u];
        let bottom = (1.0 - wx) * image[o + q + w] + wx * image[o + q + w + 1u];
        out_image[o + p] = (1.0 - wy) * top + wy * bottom;
    }
}
