// Forward splatting of the keys' flows to the in-between, as `chad::inbetween::flow::splatted_flows`
// and `curved_splatted_flows`: every pixel p of key k (0: A, 1: B) moves to
// q = p + ms·F(p) + md·D(p) and lands bilinearly on its four neighbours with weight share × W(p),
// carrying what it says of F_t→0 (c0f·F + c0d·D) and of F_t→1 (c1f·F + c1d·D). F is the key's flow
// to the other key, D its displacement on a curved path (unused on the straight line), W its match
// weight. The sums use a compare-and-swap float add on `atomic<u32>` (WGSL has no float atomics):
// the same terms as the CPU's, in another order, so the results agree to f32 rounding. Then each
// output is the weighted mean over the splats over the Super SloMo prior at weight PRIOR.

// `dims` = (h, w, unused, unused); `mv`, `to0`, `to1` = (key A's F coefficient, A's D, B's F, B's D);
// the prior of F_t→0 = p0·(F₀₁, F₁₀, D_A, D_B), of F_t→1 = p1·(…).
struct Params {
    dims: vec4<u32>,
    mv: vec4<f32>,
    to0: vec4<f32>,
    to1: vec4<f32>,
    p0: vec4<f32>,
    p1: vec4<f32>,
}

@group(0) @binding(0) var<uniform> params: Params;
// F₀₁ (2 planes) then F₁₀.
@group(0) @binding(1) var<storage, read> flows: array<f32>;
// D_A (2 planes) then D_B.
@group(0) @binding(2) var<storage, read> disp: array<f32>;
// W₀₁ then W₁₀.
@group(0) @binding(3) var<storage, read> weights: array<f32>;
// Per key and target pixel: Σ weight, Σ weight·(F_t→0 u, v, F_t→1 u, v), as f32 bits.
@group(0) @binding(4) var<storage, read_write> acc: array<atomic<u32>>;
// F_t→0 (2 planes) then F_t→1.
@group(0) @binding(5) var<storage, read_write> out_flows: array<f32>;

const PRIOR: f32 = 0.01;

fn add(i: u32, v: f32) {
    var old = atomicLoad(&acc[i]);
    loop {
        let r = atomicCompareExchangeWeak(&acc[i], old, bitcast<u32>(bitcast<f32>(old) + v));
        if (r.exchanged) {
            break;
        }
        old = r.old_value;
    }
}

fn land(at: u32, kw: f32, to: vec4<f32>) {
    add(at, kw);
    add(at + 1u, kw * to.x);
    add(at + 2u, kw * to.y);
    add(at + 3u, kw * to.z);
    add(at + 4u, kw * to.w);
}

@compute @workgroup_size(16, 16, 1)
fn accumulate(@builtin(global_invocation_id) gid: vec3<u32>) {
    let j = gid.x;
    let i = gid.y;
    let key = gid.z;
    let h = params.dims.x;
    let w = params.dims.y;
    if (i >= h || j >= w || key > 1u) {
        return;
    }
    let hw = h * w;
    let p = i * w + j;
    let o = key * 2u * hw + p;
    let f = vec2<f32>(flows[o], flows[o + hw]);
    let d = vec2<f32>(disp[o], disp[o + hw]);
    let c = 2u * key;
    let qx = f32(j) + (params.mv[c] * f.x + params.mv[c + 1u] * d.x);
    let qy = f32(i) + (params.mv[c] * f.y + params.mv[c + 1u] * d.y);
    if (!(qx >= 0.0 && qx <= f32(w - 1u) && qy >= 0.0 && qy <= f32(h - 1u))) {
        return;
    }
    let t0 = params.to0[c] * f + params.to0[c + 1u] * d;
    let t1 = params.to1[c] * f + params.to1[c + 1u] * d;
    let to = vec4<f32>(t0, t1);
    let x0 = min(u32(floor(qx)), w - 1u);
    let y0 = min(u32(floor(qy)), h - 1u);
    let fx = qx - f32(x0);
    let fy = qy - f32(y0);
    let wp = weights[key * hw + p];
    let base = key * hw;
    land(5u * (base + y0 * w + x0), (1.0 - fx) * (1.0 - fy) * wp, to);
    if (x0 + 1u < w) {
        land(5u * (base + y0 * w + x0 + 1u), fx * (1.0 - fy) * wp, to);
    }
    if (y0 + 1u < h) {
        land(5u * (base + (y0 + 1u) * w + x0), (1.0 - fx) * fy * wp, to);
    }
    if (x0 + 1u < w && y0 + 1u < h) {
        land(5u * (base + (y0 + 1u) * w + x0 + 1u), fx * fy * wp, to);
    }
}

@compute @workgroup_size(16, 16, 1)
fn combine(@builtin(global_invocation_id) gid: vec3<u32>) {
    let j = gid.x;
    let i = gid.y;
    let h = params.dims.x;
    let w = params.dims.y;
    if (i >= h || j >= w) {
        return;
    }
    let hw = h * w;
    let p = i * w + j;
    let a = 5u * p;
    let b = 5u * (hw + p);
    let total = PRIOR + bitcast<f32>(atomicLoad(&acc[a])) + bitcast<f32>(atomicLoad(&acc[b]));
    for (var k = 0u; k < 4u; k = k + 1u) {
        let comp = (k % 2u) * hw + p;
        let at = vec4<f32>(flows[comp], flows[2u * hw + comp], disp[comp], disp[2u * hw + comp]);
        var coef = params.p0;
        if (k >= 2u) {
            coef = params.p1;
        }
        let prior = coef.x * at.x + coef.y * at.y + coef.z * at.z + coef.w * at.w;
        let num = PRIOR * prior + bitcast<f32>(atomicLoad(&acc[a + 1u + k])) + bitcast<f32>(atomicLoad(&acc[b + 1u + k]));
        out_flows[k * hw + p] = num / total;
    }
}
