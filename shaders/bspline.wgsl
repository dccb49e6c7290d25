// Cubic B-spline interpolation, as `chad::model::warp::Bspline`: Unser's recursive prefilter along
// every row, then every column (mirror boundaries, in place on `coeffs`), and the four-tap
// sampling of the coefficients at p + field(p) (clamped into the frame), the taps mirrored at the
// borders; optionally the result clamped to [0, 1] (what the in-between's keys need).

// `dims` = (c, h, w, flags: bit 0 clamp the samples to [0, 1]); `planes` = (first output plane, unused…).
struct Params {
    dims: vec4<u32>,
    planes: vec4<u32>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<f32>;
@group(0) @binding(2) var<storage, read> field: array<f32>;
@group(0) @binding(3) var<storage, read_write> dst: array<f32>;

const POLE: f32 = -0.2679492;

// One line of `n` values at `base`, `stride` apart, prefiltered in place (`bspline_prefilter`).
fn prefilter(base: u32, stride: u32, n: u32) {
    if (n < 2u) {
        return;
    }
    let z = POLE;
    for (var k = 0u; k < n; k = k + 1u) {
        dst[base + k * stride] = dst[base + k * stride] * 6.0;
    }
    let horizon = min(n, 13u);
    var sum = dst[base];
    var zk = z;
    for (var k = 1u; k < horizon; k = k + 1u) {
        sum = sum + zk * dst[base + k * stride];
        zk = zk * z;
    }
    dst[base] = sum;
    for (var k = 1u; k < n; k = k + 1u) {
        dst[base + k * stride] = dst[base + k * stride] + z * dst[base + (k - 1u) * stride];
    }
    let last = base + (n - 1u) * stride;
    dst[last] = (z / (z * z - 1.0)) * (dst[last] + z * dst[last - stride]);
    for (var k = n - 1u; k > 0u; k = k - 1u) {
        let at = base + (k - 1u) * stride;
        dst[at] = z * (dst[at + stride] - dst[at]);
    }
}

// Row `gid.x` of plane `gid.y`.
@compute @workgroup_size(64, 1, 1)
fn prefilter_rows(@builtin(global_invocation_id) gid: vec3<u32>) {
    let h = params.dims.y;
    let w = params.dims.z;
    if (gid.x >= h || gid.y >= params.dims.x) {
        return;
    }
    prefilter(gid.y * h * w + gid.x * w, 1u, w);
}

// Column `gid.x` of plane `gid.y`.
@compute @workgroup_size(64, 1, 1)
fn prefilter_cols(@builtin(global_invocation_id) gid: vec3<u32>) {
    let h = params.dims.y;
    let w = params.dims.z;
    if (gid.x >= w || gid.y >= params.dims.x) {
        return;
    }
    prefilter(gid.y * h * w + gid.x, w, h);
}

fn weights(s: f32) -> vec4<f32> {
    let s2 = s * s;
    let s3 = s * s * s;
    let t = 1.0 - s;
    return vec4<f32>(t * t * t / 6.0, (4.0 - 6.0 * s2 + 3.0 * s3) / 6.0, (1.0 + 3.0 * s + 3.0 * s2 - 3.0 * s3) / 6.0, s3 / 6.0);
}

// A tap index mirrored into 0..n (…, 1, 0, 1, …, n − 2, n − 1, n − 2, …).
fn mirror(k: i32, n: u32) -> u32 {
    let m = i32(n);
    let a = abs(k);
    var r = a;
    if (a >= m) {
        r = 2 * (m - 1) - a;
    }
    return u32(clamp(r, 0, m - 1));
}

// The coefficients in `src` sampled at p + field(p), every channel, into `dst` from plane `planes.x`.
@compute @workgroup_size(16, 16, 1)
fn sample(@builtin(global_invocation_id) gid: vec3<u32>) {
    let j = gid.x;
    let i = gid.y;
    let c = params.dims.x;
    let h = params.dims.y;
    let w = params.dims.z;
    if (i >= h || j >= w) {
        return;
    }
    let hw = h * w;
    let p = i * w + j;
    let px = clamp(f32(j) + field[p], 0.0, f32(w - 1u));
    let py = clamp(f32(i) + field[hw + p], 0.0, f32(h - 1u));
    let x0 = floor(px);
    let y0 = floor(py);
    let wx = weights(px - x0);
    let wy = weights(py - y0);
    let xi = i32(x0);
    let yi = i32(y0);
    let xs = vec4<u32>(mirror(xi - 1, w), mirror(xi, w), mirror(xi + 1, w), mirror(xi + 2, w));
    let ys = vec4<u32>(mirror(yi - 1, h), mirror(yi, h), mirror(yi + 1, h), mirror(yi + 2, h));
    for (var ch = 0u; ch < c; ch = ch + 1u) {
        let o = ch * hw;
        var cols = vec4<f32>(0.0);
        for (var ky = 0u; ky < 4u; ky = ky + 1u) {
            let r = o + ys[ky] * w;
            cols = cols + wy[ky] * vec4<f32>(src[r + xs.x], src[r + xs.y], src[r + xs.z], src[r + xs.w]);
        }
        var v = wx.x * cols.x + wx.y * cols.y + wx.z * cols.z + wx.w * cols.w;
        if ((params.dims.w & 1u) != 0u) {
            v = clamp(v, 0.0, 1.0);
        }
        dst[(params.planes.x + ch) * hw + p] = v;
    }
}
