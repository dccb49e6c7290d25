// Keep texture and the fallback's mix, as `chad::synth::texture::{fine_energy, preserving_blend_to}`
// and `chad::inbetween::warp::WarpPart::blend`: clipped box means (rows, then columns, each window
// summed in order and multiplied by 1/n as `box_blur_small` does), the fine bands, their local
// energies and correlation, the per-pixel gain and the blend, the plain blend, and the mix
// keep·warped + (1 − keep)·dissolve.

// `dims` = (planes or channels, h, w, box radius); `opts` = (flags: bit 0 the band (x − mean), bit 1
// targets given; the support's plane in the carried planes; unused ×2); `t` = (t, unused ×3).
struct Params {
    dims: vec4<u32>,
    opts: vec4<u32>,
    t: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> in1: array<f32>;
@group(0) @binding(2) var<storage, read> in2: array<f32>;
@group(0) @binding(3) var<storage, read> in3: array<f32>;
@group(0) @binding(4) var<storage, read> in4: array<f32>;
@group(0) @binding(5) var<storage, read> in5: array<f32>;
@group(0) @binding(6) var<storage, read_write> dst: array<f32>;

const MAX_GAIN: f32 = 1.5;

// Row means of `in1` (every plane, gid.z) into `dst`.
@compute @workgroup_size(16, 16, 1)
fn box_rows(@builtin(global_invocation_id) gid: vec3<u32>) {
    let h = params.dims.y;
    let w = params.dims.z;
    let r = params.dims.w;
    if (gid.x >= w || gid.y >= h || gid.z >= params.dims.x) {
        return;
    }
    let row = gid.z * h * w + gid.y * w;
    let a = max(i32(gid.x) - i32(r), 0);
    let b = min(gid.x + r + 1u, w);
    var sum = 0.0;
    for (var k = u32(a); k < b; k = k + 1u) {
        sum = sum + in1[row + k];
    }
    dst[row + gid.x] = sum * (1.0 / f32(b - u32(a)));
}

// Column means of `in1` into `dst`; with bit 0 of `opts.x`, `in2` minus them (the fine band).
@compute @workgroup_size(16, 16, 1)
fn box_cols(@builtin(global_invocation_id) gid: vec3<u32>) {
    let h = params.dims.y;
    let w = params.dims.z;
    let r = params.dims.w;
    if (gid.x >= w || gid.y >= h || gid.z >= params.dims.x) {
        return;
    }
    let plane = gid.z * h * w;
    let a = max(i32(gid.y) - i32(r), 0);
    let b = min(gid.y + r + 1u, h);
    var sum = 0.0;
    for (var k = u32(a); k < b; k = k + 1u) {
        sum = sum + in1[plane + k * w + gid.x];
    }
    let mean = sum * (1.0 / f32(b - u32(a)));
    let at = plane + gid.y * w + gid.x;
    if ((params.opts.x & 1u) != 0u) {
        dst[at] = in2[at] - mean;
    } else {
        dst[at] = mean;
    }
}

// From the fine bands of a (c planes) and b (c planes) in `in1`: Σ a², Σ b², Σ a·b over the channels.
@compute @workgroup_size(16, 16, 1)
fn stats(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = params.dims.x;
    let hw = params.dims.y * params.dims.z;
    let p = gid.y * params.dims.z + gid.x;
    if (gid.x >= params.dims.z || gid.y >= params.dims.y) {
        return;
    }
    var va = 0.0;
    var vb = 0.0;
    var cab = 0.0;
    for (var ch = 0u; ch < c; ch = ch + 1u) {
        let ha = in1[ch * hw + p];
        let hb = in1[(c + ch) * hw + p];
        va = va + ha * ha;
        vb = vb + hb * hb;
        cab = cab + ha * hb;
    }
    dst[p] = va;
    dst[hw + p] = vb;
    dst[2u * hw + p] = cab;
}

fn power(x: f32, y: f32) -> f32 {
    if (x <= 0.0) {
        return select(0.0, 1.0, y == 0.0);
    }
    return pow(x, y);
}

// The preserving blend: bands (`in1`), pixels a|b (`in2`), blurred stats (`in3`), targets e_a, e_b
// (plane 0 of `in4`, `in5`, with bit 1 of `opts.x`).
@compute @workgroup_size(16, 16, 1)
fn gain_blend(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = params.dims.x;
    let hw = params.dims.y * params.dims.z;
    let p = gid.y * params.dims.z + gid.x;
    if (gid.x >= params.dims.z || gid.y >= params.dims.y) {
        return;
    }
    let wb = params.t.x;
    let wa = 1.0 - wb;
    let va = in3[p];
    let vb = in3[hw + p];
    let blended = wa * wa * va + wb * wb * vb + 2.0 * wa * wb * in3[2u * hw + p];
    var ea = va;
    var eb = vb;
    if ((params.opts.x & 2u) != 0u) {
        ea = in4[p];
        eb = in5[p];
    }
    let wanted = power(max(ea, 0.0), wa) * power(max(eb, 0.0), wb);
    var gain = 1.0;
    if (blended > 1e-12) {
        gain = clamp(sqrt(wanted / blended), 1.0, MAX_GAIN);
    }
    for (var ch = 0u; ch < c; ch = ch + 1u) {
        let plain = wa * in2[ch * hw + p] + wb * in2[(c + ch) * hw + p];
        let band = wa * in1[ch * hw + p] + wb * in1[(c + ch) * hw + p];
        dst[ch * hw + p] = clamp(plain + (gain - 1.0) * band, 0.0, 1.0);
    }
}

// (1 − t)·a + t·b of the pixels a|b in `in2`.
@compute @workgroup_size(16, 16, 1)
fn plain(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = params.dims.x;
    let hw = params.dims.y * params.dims.z;
    let p = gid.y * params.dims.z + gid.x;
    if (gid.x >= params.dims.z || gid.y >= params.dims.y) {
        return;
    }
    let t = params.t.x;
    for (var ch = 0u; ch < c; ch = ch + 1u) {
        dst[ch * hw + p] = (1.0 - t) * in2[ch * hw + p] + t * in2[(c + ch) * hw + p];
    }
}

// The fallback, in place: keep = (1 − t)·g_A + t·g_B (the warped supports, plane `opts.y` of `in3`,
// `in4`), dissolve = (1 − t)·A + t·B (the unwarped keys a|b in `in1`), dst = keep·dst + (1 − keep)·dissolve.
@compute @workgroup_size(16, 16, 1)
fn fallback(@builtin(global_invocation_id) gid: vec3<u32>) {
    let c = params.dims.x;
    let hw = params.dims.y * params.dims.z;
    let p = gid.y * params.dims.z + gid.x;
    if (gid.x >= params.dims.z || gid.y >= params.dims.y) {
        return;
    }
    let t = params.t.x;
    let g = params.opts.y * hw + p;
    let keep = (1.0 - t) * in3[g] + t * in4[g];
    for (var ch = 0u; ch < c; ch = ch + 1u) {
        let dissolve = (1.0 - t) * in1[ch * hw + p] + t * in1[(c + ch) * hw + p];
        dst[ch * hw + p] = keep * dst[ch * hw + p] + (1.0 - keep) * dissolve;
    }
}
