// Screened-Poisson re-blend for one frame (see `chad::synth::blend`): a per-frequency blend of the kept DCT-II
// spectra, then the inverse 2-D DCT (`x = B X` per dimension, `B[n][k] = (2 / N) · (k = 0 ? ½ : cos(π k (n + ½) / N))`,
// the inverse of the unnormalised DCT-II).
//
// Two ways, chosen by the host (`src/gpu/blend.rs`):
// - sides that are powers of two in [2, 256]: `rows_fft` (blend on the fly + inverse DCT along rows), `cols_fft`
//   (along columns), `pack` (texture write); each line an N-point complex inverse FFT (Makhoul 1980:
//   V[k] = e^{iπk/2N}·(X[k] − i·X[N − k]), v = IFFT(V), x[2n] = v[n], x[2n + 1] = v[N − 1 − n]), two lines per
//   invocation, with no barriers (each invocation on its own entries of workgroup memory): a CPU driver
//   (lavapipe) runs that well, and compiles it quickly; `basis` then holds the twiddle tables (`fft_tables` in
//   blend.rs);
// - any other size: `blend`, then `rows` and `cols` as matrix products with the DCT-III bases, `basis` holding
//   the `h × h` column basis `B_h[n * h + k]`, then the `w × w` row basis transposed, `B_w[k * w + n]` (so that
//   neighbouring threads read neighbouring values).

struct Params {
    c: u32,
    h: u32,
    w: u32,
    // 1 when λ = +∞: the result is the target.
    lambda_inf: u32,
    lambda: f32,
    // log₂ h and log₂ w (the FFT path only).
    log_h: u32,
    log_w: u32,
    _pad: u32,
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

// f̂ = (μ ŝ + λ t̂) / (μ + λ) at `idx`, μ at `m_idx`; t̂ where λ = ∞ or μ + λ = 0 (the DC term at λ = 0).
fn blended(idx: u32, m_idx: u32) -> f32 {
    let m = mu[m_idx];
    let lambda = params.lambda;
    let denom = m + lambda;
    if (params.lambda_inf != 0u || denom == 0.0) {
        return t_hat[idx];
    }
    return (m * s_hat[idx] + lambda * t_hat[idx]) / denom;
}

@compute @workgroup_size(256, 1, 1)
fn blend(@builtin(global_invocation_id) gid: vec3<u32>) {
    let idx = gid.x;
    if (idx >= params.c * params.h * params.w) {
        return;
    }
    f_hat[idx] = blended(idx, idx % (params.h * params.w));
}

// ---- FFT path ----

// One invocation per line, each on its own entries of workgroup memory (no barriers: an entry is never shared):
// entry i of invocation l at i · LINES + l, so that the invocations of a workgroup, which run side by side,
// touch neighbouring entries.
const LINES: u32 = 8u;

var<workgroup> buf: array<vec2<f32>, 2048>;

fn cmul(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x);
}

fn table(i: u32) -> vec2<f32> {
    return vec2<f32>(basis[2u * i], basis[2u * i + 1u]);
}

fn src_of(y: u32, n: u32) -> u32 {
    if ((y & 1u) == 1u) {
        return n - 1u - y / 2u;
    }
    return y / 2u;
}

// In place on invocation `lid`'s entries: v[j] ← Σ_k v[k] e^{+2πi k j / n} (input in bit-reversed order), radix-2
// decimation in time; `tw` indexes the table of e^{2πi j / n}, j < n / 2.
fn inverse_fft(lid: u32, n: u32, logn: u32, tw: u32) {
    var half = 1u;
    for (var s = 0u; s < logn; s = s + 1u) {
        let m = 2u * half;
        let stride = n / m;
        for (var g = 0u; g < n; g = g + m) {
            for (var j = 0u; j < half; j = j + 1u) {
                let i0 = (g + j) * LINES + lid;
                let i1 = i0 + half * LINES;
                let t = cmul(table(tw + j * stride), buf[i1]);
                let u = buf[i0];
                buf[i0] = u + t;
                buf[i1] = u - t;
            }
        }
        half = m;
    }
}

// Two lines per invocation: the inverse DCT of a line is real, so one complex FFT of V_a + i·V_b gives line a in
// its real part and line b in its imaginary part.

// Two rows per invocation (c · h / 2 of them): tmp[ch][k][·] = B_w f̂[ch][k][·], f̂ blended on the fly. The
// tables: e^{iπq/2w} at 0, e^{2πij/w} at w (complex entries).
@compute @workgroup_size(8, 1, 1)
fn rows_fft(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let n = params.w;
    let logn = params.log_w;
    if (2u * gid.x >= params.c * params.h) {
        return;
    }
    let a = 2u * gid.x * n;
    let b = a + n;
    let ma = ((2u * gid.x) % params.h) * n;
    let mb = ((2u * gid.x + 1u) % params.h) * n;
    for (var q = 0u; q < n; q = q + 1u) {
        var mirror = vec2<f32>(0.0);
        if (q > 0u) {
            mirror = vec2<f32>(blended(a + n - q, ma + n - q), blended(b + n - q, mb + n - q));
        }
        let x = vec2<f32>(blended(a + q, ma + q), blended(b + q, mb + q));
        // V_a + i·V_b with V = e^{iπq/2N}·(X[q] − i·X[N − q]).
        let pair = vec2<f32>(x.x + mirror.y, x.y - mirror.x);
        buf[(reverseBits(q) >> (32u - logn)) * LINES + lid] = cmul(table(q), pair);
    }
    inverse_fft(lid, n, logn, n);
    for (var y = 0u; y < n; y = y + 1u) {
        let v = buf[src_of(y, n) * LINES + lid] / f32(n);
        tmp[a + y] = v.x;
        tmp[b + y] = v.y;
    }
}

// Two neighbouring columns of one channel per invocation (c · w / 2 of them): result[ch][·][x] = B_h
// tmp[ch][·][x]. The tables: e^{iπq/2h} at 3w / 2, e^{2πij/h} at 3w / 2 + h (complex entries).
@compute @workgroup_size(8, 1, 1)
fn cols_fft(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(local_invocation_index) lid: u32) {
    let n = params.h;
    let w = params.w;
    let logn = params.log_h;
    if (2u * gid.x >= params.c * w) {
        return;
    }
    let o = ((2u * gid.x) / w) * n * w + (2u * gid.x) % w;
    let pre = 3u * w / 2u;
    for (var q = 0u; q < n; q = q + 1u) {
        var mirror = vec2<f32>(0.0);
        if (q > 0u) {
            let r = o + (n - q) * w;
            mirror = vec2<f32>(tmp[r], tmp[r + 1u]);
        }
        let r = o + q * w;
        let pair = vec2<f32>(tmp[r] + mirror.y, tmp[r + 1u] - mirror.x);
        buf[(reverseBits(q) >> (32u - logn)) * LINES + lid] = cmul(table(pre + q), pair);
    }
    inverse_fft(lid, n, logn, pre + n);
    for (var y = 0u; y < n; y = y + 1u) {
        let v = buf[src_of(y, n) * LINES + lid] / f32(n);
        result[o + y * w] = v.x;
        result[o + y * w + 1u] = v.y;
    }
}

// The result's pixels, clamped to [0, 1], to the RGBA8 texture (1 channel: grey; 2: red-green; alpha 1).
@compute @workgroup_size(16, 16, 1)
fn pack(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y = gid.y;
    if (!in_frame(x, y)) {
        return;
    }
    let hw = params.h * params.w;
    var p = vec4<f32>(0.0, 0.0, 0.0, 1.0);
    for (var ch = 0u; ch < min(params.c, 4u); ch = ch + 1u) {
        p[ch] = result[ch * hw + y * params.w + x];
    }
    store_pixel(x, y, p);
}

// Writes a pixel's channels (the first four; alpha 1 unless there are four) to the RGBA8 texture,
// clamped to [0, 1]; one channel as grey.
fn store_pixel(x: u32, y: u32, channels: vec4<f32>) {
    var p = channels;
    if (params.c == 1u) {
        p = vec4<f32>(p.x, p.x, p.x, 1.0);
    }
    textureStore(out_tex, vec2<u32>(x, y), clamp(p, vec4<f32>(0.0), vec4<f32>(1.0)));
}

// ---- matrix-product path ----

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
    store_pixel(x, y, px);
}
