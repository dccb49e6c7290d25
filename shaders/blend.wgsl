// Screened-Poisson re-blend for one frame (see `chad::synth::blend`): a per-frequency blend of the kept DCT-II
// spectra, then the inverse 2-D DCT as two matrix products with precomputed DCT-III bases that already carry
// the `4 / (h w)` scale: `basis` holds the `h × h` column basis `B_h[n * h + k]`, then the `w × w` row basis
// transposed, `B_w[k * w + n]` (so that neighbouring threads read neighbouring values), with
// `B[n][k] = (2 / N) · (k = 0 ? ½ : cos(π k (n + ½) / N))`.

struct Params {
    c: u32,
    h: u32,
    w: u32,
    // 1 when λ = +∞: the result is the target.
    lambda_inf: u32,
    lambda: f32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> s_hat: array<f32>;
@group(0) @binding(2) var<storage, read> t_hat: array<f32>;
@group(0) @binding(3) var<storage, read> mu: array<f32>;
@group(0) @binding(4) var<storage, read> basis: array<f32>;
@group(0) @binding(5) var<storage, read_write> f_hat: array<f32>;
@group(0) @binding(6) var<storage, read_write> tmp: array<f32>;
@group(0) @binding(7) var<storage, read_write> result: array<f32>;
@group(0) @binding(8) var out_tex: texture_storage_2d<rgba8unorm, write>;

// f̂ = (μ ŝ + λ t̂) / (μ + λ); t̂ where λ = ∞ or μ + λ = 0 (the DC term at λ = 0).
@compute @workgroup_size(256, 1, 1)
fn blend(@builtin(global_invocation_id) gid: vec3<u32>) {
    let hw = params.h * params.w;
    let idx = gid.x;
    if (idx >= params.c * hw) {
        return;
    }
    let m = mu[idx % hw];
    let lambda = params.lambda;
    let denom = m + lambda;
    if (params.lambda_inf != 0u || denom == 0.0) {
        f_hat[idx] = t_hat[idx];
    } else {
        f_hat[idx] = (m * s_hat[idx] + lambda * t_hat[idx]) / denom;
    }
}

// Is (x, y) inside the frame?
fn in_frame(x: u32, y: u32) -> bool {
    return x < params.w && y < params.h;
}

// Along rows: tmp[ch][k][x] = Σ_l f̂[ch][k][l] · B_w[x][l], one thread per (x, k, ch).
@compute @workgroup_size(16, 16, 1)
fn rows(@builtin(global_invocation_id) gid: vec3<u32>) {
    if (!in_frame(gid.x, gid.y) || gid.z >= params.c) {
        return;
    }
    let w = params.w;
    let src = (gid.z * params.h + gid.y) * w;
    let b = params.h * params.h + gid.x;
    var acc = 0.0;
    for (var l = 0u; l < w; l = l + 1u) {
        acc = acc + f_hat[src + l] * basis[b + l * w];
    }
    tmp[src + gid.x] = acc;
}

// Along columns, every channel of one pixel: result[ch][y][x] = Σ_k B_h[y][k] · tmp[ch][k][x]; also writes
// the pixel, clamped to [0, 1], to the RGBA8 texture (1 channel: grey; 2: red-green; alpha 1).
@compute @workgroup_size(16, 16, 1)
fn cols(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y = gid.y;
    if (!in_frame(x, y)) {
        return;
    }
    let h = params.h;
    let w = params.w;
    var px = vec4<f32>(0.0, 0.0, 0.0, 1.0);
    let b = y * h;
    for (var ch = 0u; ch < params.c; ch = ch + 1u) {
        let o = ch * h * w;
        var acc = 0.0;
        for (var k = 0u; k < h; k = k + 1u) {
            acc = acc + basis[b + k] * tmp[o + k * w + x];
        }
        result[o + y * w + x] = acc;
        if (ch < 4u) {
            px[ch] = acc;
        }
    }
    if (params.c == 1u) {
        px = vec4<f32>(px.x, px.x, px.x, 1.0);
    }
    textureStore(out_tex, vec2<u32>(x, y), clamp(px, vec4<f32>(0.0), vec4<f32>(1.0)));
}
