// Orbit metrics of the recorded periods, f32: a lane's accumulators, one step of them, the
// fold at a period's end, and their words in a point's completion record.
//
// Rust twin: `src/engine/metrics.rs` (`Accum::start`, `Accum::step`, `Accum::end_period`,
// `Accum::words`), run in f32 by the `cpu-f32` engine: the same operations in the same
// order, so the words are the same bits (`tests/gpu/main.rs`). The host turns the words into the
// columns (`Metrics::finish`). Appended after rk4.wgsl and before queue.wgsl, which calls
// these; a lane's accumulators lie in the `state` binding from vec4 10 L + 10 lane (L =
// `params.lanes`), after early exit's words.

// The fibre directions of `bending_reversal`, k pi / 8 (`metrics::FIBRE_DIRS`, rounded once).
const FIBRE_C0 = vec4<f32>(1.0, 0.9238795325112867, 0.7071067811865476, 0.3826834323650898);
const FIBRE_S0 = vec4<f32>(0.0, 0.3826834323650898, 0.7071067811865476, 0.9238795325112867);
const FIBRE_C1 = vec4<f32>(0.0, -0.3826834323650898, -0.7071067811865476, -0.9238795325112867);
const FIBRE_S1 = vec4<f32>(1.0, 0.9238795325112867, 0.7071067811865476, 0.3826834323650898);
const METRICS_VEC4S: u32 = 10u;
// Floats of a point's metric words in its completion record (`metrics::WORDS`).
const METRIC_WORDS: u32 = 32u;

// `Accum`'s fields: the peaks (rho_J, rho_D^2, |F|^2, |control|), the origin with this
// period's and the total contact steps, this period's sums, the totals, the fibres' highs
// and lows.
struct Metrics {
    peak: vec4<f32>,
    origin: vec4<f32>,
    p0: vec4<f32>,
    p1: vec4<f32>,
    t0: vec4<f32>,
    t1: vec4<f32>,
    h0: vec4<f32>,
    h1: vec4<f32>,
    l0: vec4<f32>,
    l1: vec4<f32>,
}

// `Accum::start`: fresh words, the sums about the journal's position in `s`.
fn metrics_begin(s: State) -> Metrics {
    let z = vec4<f32>(0.0);
    let far = vec4<f32>(1e30);
    return Metrics(z, vec4<f32>(s.pos.z, s.pos.w, 0.0, 0.0), z, z, z, z, -far, -far, far, far);
}

// `Accum::step`: the state `s` after a step ending at phase `f` = (cos, sin) of Omega tau.
fn metrics_step(c: Coeffs, f: vec2<f32>, s: State, m: Metrics) -> Metrics {
    let xd = s.pos.x;
    let yd = s.pos.y;
    let xj = s.pos.z;
    let yj = s.pos.w;
    let vxj = s.vel.z;
    let vyj = s.vel.w;
    let rho = sqrt(fma(xj, xj, yj * yj));
    let fxy = magnet_force(c, xj, yj, vxj, vyj);
    let cx = fma(c.p, xj, c.d * vxj);
    let cy = fma(c.p, yj, c.d * vyj);
    let ctrl = max(max(cx, -cx), max(cy, -cy));
    let peaks = vec4<f32>(rho, fma(xd, xd, yd * yd), fma(fxy.x, fxy.x, fxy.y * fxy.y), ctrl);
    let touch = select(0.0, 1.0, rho > c.clearance);
    let u = xj - m.origin.x;
    let v = yj - m.origin.y;
    let bx = xd - xj;
    let by = yd - yj;
    let rx = vec4<f32>(fma(f.x, bx, f.y * by));
    let ry = vec4<f32>(fma(f.x, by, -(f.y * bx)));
    let g0 = fma(FIBRE_C0, rx, FIBRE_S0 * ry);
    let g1 = fma(FIBRE_C1, rx, FIBRE_S1 * ry);
    return Metrics(
        max(m.peak, peaks),
        vec4<f32>(m.origin.x, m.origin.y, m.origin.z + touch, m.origin.w),
        m.p0 + vec4<f32>(u, v, vxj, vyj),
        fma(vec4<f32>(u, v, u, v), vec4<f32>(vyj, vxj, u, v), m.p1),
        m.t0,
        m.t1,
        max(m.h0, g0),
        max(m.h1, g1),
        min(m.l0, g0),
        min(m.l1, g1),
    );
}

// `Accum::end_period`: this period's sums into the totals.
fn metrics_fold(m: Metrics) -> Metrics {
    let z = vec4<f32>(0.0);
    let o = vec4<f32>(m.origin.x, m.origin.y, 0.0, m.origin.w + m.origin.z);
    return Metrics(m.peak, o, z, z, m.t0 + m.p0, m.t1 + m.p1, m.h0, m.h1, m.l0, m.l1);
}

fn metrics_base(lane: u32) -> u32 {
    return METRICS_VEC4S * (params.lanes + lane);
}

fn metrics_load(lane: u32) -> Metrics {
    let b = metrics_base(lane);
    return Metrics(
        state[b], state[b + 1u], state[b + 2u], state[b + 3u], state[b + 4u],
        state[b + 5u], state[b + 6u], state[b + 7u], state[b + 8u], state[b + 9u],
    );
}

fn metrics_save(lane: u32, m: Metrics) {
    let b = metrics_base(lane);
    state[b] = m.peak;
    state[b + 1u] = m.origin;
    state[b + 2u] = m.p0;
    state[b + 3u] = m.p1;
    state[b + 4u] = m.t0;
    state[b + 5u] = m.t1;
    state[b + 6u] = m.h0;
    state[b + 7u] = m.h1;
    state[b + 8u] = m.l0;
    state[b + 9u] = m.l1;
}

fn ring_store4(base: u32, v: vec4<f32>) {
    hits[base] = v.x;
    hits[base + 1u] = v.y;
    hits[base + 2u] = v.z;
    hits[base + 3u] = v.w;
}

// `Accum::words` at a period's end: peaks, origin, totals, highs, lows.
fn metrics_store(base: u32, m: Metrics) {
    ring_store4(base, m.peak);
    ring_store4(base + 4u, m.origin);
    ring_store4(base + 8u, m.t0);
    ring_store4(base + 12u, m.t1);
    ring_store4(base + 16u, m.h0);
    ring_store4(base + 20u, m.h1);
    ring_store4(base + 24u, m.l0);
    ring_store4(base + 28u, m.l1);
}
