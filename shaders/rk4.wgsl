// Fixed-step RK4 of one parameter point per lane, f32: the helpers and bindings every
// kernel is built on (the queue kernel, `queue.wgsl`, appends its stepping file and itself
// to this).
//
// Rust twin: `src/integrate/rk4.rs` (`step`, `ForcingTable`, `period_steps`) under the point
// driver `src/engine/run.rs` (transient, then recorded periods, divergence), run in
// f32 by the `cpu-f32` engine. Same stage order, same update expression
// `y + h/6 (k1 + 2 k2 + 2 k3 + k4)`, same forcing table: the phase at half step m of a period
// is pi m / N, read from the lane's table in the `forcing` texture (`forcing_step`), indexed
// by the lane's integer step counter `j` — never from an accumulated float time.
//
// Each lane carries its own clock (step j within the period, period index) and its own N and
// h = T / N, so its section hits land exactly on period boundaries.
//
// Early exit (`settle_jump`): a point whose hits repeat during the transient jumps its clock
// to the first recorded period.

// Rust twin: `engine::gpu::Lane`.
struct Lane {
    c: Coeffs,
    h: f32,
    n: u32,
    table: u32,
    // h / 6 from the host (the cpu-f32 twin's correctly rounded f32 division).
    sixth_h: f32,
}

// Rust twin: `engine::gpu::DispatchParams`.
struct DispatchParams {
    // Lanes in flight, and steps a lane takes per dispatch.
    lanes: u32,
    steps: u32,
    // Periods a point runs (transient + record), and the first one recorded.
    period_end: u32,
    record_from: u32,
    // Hits one half of the queue's hit list holds (queue.wgsl).
    hit_cap: u32,
    // Early exit (`engine::settle`, the f32 rule): the bound on a span's drift, max_period
    // (0 = off) and the closeness band.
    settle_eps: f32,
    settle_max_period: u32,
    settle_band: f32,
    // The queue (queue.wgsl): points of the run, completion records one half of its list
    // holds, the positions of a chain, live lanes per workgroup, and the half this round
    // appends to.
    points: u32,
    done_cap: u32,
    chain_len: u32,
    group_lanes: u32,
    half: u32,
    _pad1: u32,
    _pad2: u32,
    _pad3: u32,
}

// Bindings 1 and 5 were the removed lockstep kernel's (per-lane records, status words):
// the queue keeps its records in `jobs` and a point's status in its completion record.
@group(0) @binding(0) var<uniform> params: DispatchParams;
// Each lane's forcing table, N texels from texel `Lane::table`, FORCING_WIDTH to a row:
// texel j holds step j's phases at its middle and end, (cos, sin) twice. A texture, not a
// storage array: on lavapipe a storage read at a per-lane index is a loop over the lanes,
// a texel fetch is vector code (docs/performance.md). Rust twin: `kernel::lane_records`.
@group(0) @binding(2) var forcing: texture_2d<f32>;
const FORCING_WIDTH: u32 = 2048u;
const FORCING_SHIFT: u32 = 11u;
@group(0) @binding(3) var<storage, read_write> state: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> clock: array<vec4<u32>>;
@group(0) @binding(6) var<storage, read_write> hits: array<f32>;

// Texel `t` of the forcing texture: a step's (cos, sin) at its middle, then at its end.
fn forcing_step(t: u32) -> vec4<f32> {
    return textureLoad(forcing, vec2<u32>(t & (FORCING_WIDTH - 1u), t >> FORCING_SHIFT), 0);
}

// The phase at the start of step `j` of the table at texel `table`: the previous step's
// end, or (1, 0) at a period's start (`ForcingTable` entry 0, cos 0 and sin 0).
fn forcing_start(table: u32, j: u32) -> vec2<f32> {
    let prev = forcing_step(table + max(j, 1u) - 1u).zw;
    return select(prev, vec2<f32>(1.0, 0.0), j == 0u);
}

fn axpy(a: f32, x: State, y: State) -> State {
    return State(fma(vec4<f32>(a), x.pos, y.pos), fma(vec4<f32>(a), x.vel, y.vel));
}

// One RK4 step from `s`, the forcing at the step's start, middle and end given (table
// entries 2j, 2j + 1 and 2j + 2 for step j; the caller carries the end's to the next
// step): the twin of `integrate::rk4::step`.
fn rk4_step_at(
    c: Coeffs,
    f0: vec2<f32>,
    f1: vec2<f32>,
    f2: vec2<f32>,
    h: f32,
    half_h: f32,
    sixth_h: f32,
    s: State,
) -> State {
    let k1 = rhs(c, f0, s);
    let k2 = rhs(c, f1, axpy(half_h, k1, s));
    let k3 = rhs(c, f1, axpy(half_h, k2, s));
    let k4 = rhs(c, f2, axpy(h, k3, s));
    return State(
        fma(vec4<f32>(sixth_h), k1.pos + 2.0 * k2.pos + 2.0 * k3.pos + k4.pos, s.pos),
        fma(vec4<f32>(sixth_h), k1.vel + 2.0 * k2.vel + 2.0 * k3.vel + k4.vel, s.vel),
    );
}

// Early exit, the twin of `engine::settle` (`SettleRule::distance`, `Trend`,
// `Settle::observe`, the f32 rule), in the same f32 operations. Per lane the state buffer
// holds, after all lanes' states: the reference hit (2L + 2 lane), the hit the verified span
// started at (4L + 2 lane), and the span's trend sums of y and of j y (6L + 2 lane, 8L + 2
// lane). clock.z holds the period the reference was taken at, clock.w the candidate lag (low
// 16 bits) and the verified span (bits 16..30; max-period <= 8191 keeps it below 2^15).
// (distance, scale) of hit h from the reference r: `SettleRule::distance`.
fn settle_distance(r: State, h: State) -> vec2<f32> {
    let d = max(abs(h.pos - r.pos), abs(h.vel - r.vel));
    let a = max(abs(r.pos), abs(r.vel));
    let dm = max(max(d.x, d.y), max(d.z, d.w));
    let am = max(1.0, max(max(a.x, a.y), max(a.z, a.w)));
    return vec2<f32>(dm, am);
}

// `Settle::restart_span`: a new verified span from hit `h`, its trend sums zero.
fn settle_restart_span(lane: u32, h: State) {
    let l = params.lanes;
    state[4u * l + 2u * lane] = h.pos;
    state[4u * l + 2u * lane + 1u] = h.vel;
    state[6u * l + 2u * lane] = vec4<f32>(0.0);
    state[6u * l + 2u * lane + 1u] = vec4<f32>(0.0);
    state[8u * l + 2u * lane] = vec4<f32>(0.0);
    state[8u * l + 2u * lane + 1u] = vec4<f32>(0.0);
}

// `Trend::add`: return `j` of the span that started at `start`.
fn settle_trend_add(lane: u32, j: f32, start: State, h: State) {
    let l = params.lanes;
    let yp = h.pos - start.pos;
    let yv = h.vel - start.vel;
    state[6u * l + 2u * lane] = state[6u * l + 2u * lane] + yp;
    state[6u * l + 2u * lane + 1u] = state[6u * l + 2u * lane + 1u] + yv;
    state[8u * l + 2u * lane] = state[8u * l + 2u * lane] + j * yp;
    state[8u * l + 2u * lane + 1u] = state[8u * l + 2u * lane + 1u] + j * yv;
}

// `Trend::drift`: the largest component's least-squares drift over `returns` returns.
fn settle_drift(lane: u32, returns: u32) -> f32 {
    let l = params.lanes;
    let nm1 = f32(returns);
    let n = nm1 + 1.0;
    let sj = nm1 * n * 0.5;
    let sjj = nm1 * n * (2.0 * n - 1.0) / 6.0;
    let q = nm1 / (n * sjj - sj * sj);
    let dp = abs(n * state[8u * l + 2u * lane] - sj * state[6u * l + 2u * lane]) * q;
    let dv = abs(n * state[8u * l + 2u * lane + 1u] - sj * state[6u * l + 2u * lane + 1u]) * q;
    let d = max(dp, dv);
    return max(max(d.x, d.y), max(d.z, d.w));
}

// The hit `h` after `done` completed periods; true once the lane has settled.
fn settle_observe(lane: u32, done: u32, h: State) -> bool {
    let pmax = params.settle_max_period;
    let c = clock[lane];
    let k = done - c.z;
    var lag = c.w & 0xffffu;
    var span = c.w >> 16u;
    let rb = 2u * params.lanes + 2u * lane;
    let sb = 4u * params.lanes + 2u * lane;
    let ds = settle_distance(State(state[rb], state[rb + 1u]), h);
    let close = ds.x < params.settle_band * ds.y;
    var moved = true;
    if (lag == 0u) {
        if (close) {
            settle_restart_span(lane, h);
            lag = k;
            span = 0u;
        } else if (k < pmax) {
            moved = false;
        }
    } else if (k == lag) {
        if (close) {
            span = span + k;
            settle_trend_add(lane, f32(span / k), State(state[sb], state[sb + 1u]), h);
        } else {
            lag = 0u;
            span = 0u;
        }
    } else {
        moved = false;
    }
    if (moved) {
        state[rb] = h.pos;
        state[rb + 1u] = h.vel;
        clock[lane].z = done;
    }
    // Whole cycles skipped only: recording starts at the phase the full transient gives.
    var settled = lag != 0u && span >= 2u * pmax && (params.record_from - done) % lag == 0u;
    if (settled) {
        let scale = settle_distance(State(state[sb], state[sb + 1u]), h).y;
        settled = settle_drift(lane, span / lag) < params.settle_eps * scale;
        if (!settled) {
            // A trend: the orbit still moves. Verify a fresh span from here.
            settle_restart_span(lane, h);
            span = 0u;
        }
    }
    clock[lane].w = lag | (span << 16u);
    return settled;
}

// The period a lane goes on with after completing period `done - 1` with hit `h`: the
// first recorded one if it settled during the transient (then clock.z keeps the period it
// settled at and bit 31 of clock.w says so), else `done`.
fn settle_jump(lane: u32, done: u32, h: State) -> u32 {
    if (params.settle_max_period != 0u && done < params.record_from && settle_observe(lane, done, h)) {
        clock[lane].z = done;
        clock[lane].w = clock[lane].w | 0x80000000u;
        return params.record_from;
    }
    return done;
}
