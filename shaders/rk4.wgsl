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
    _pad: u32,
}

// Rust twin: `engine::gpu::DispatchParams`.
struct DispatchParams {
    // Lanes in flight, and steps a lane takes per dispatch.
    lanes: u32,
    steps: u32,
    // Periods a point runs (transient + record), and the first one recorded.
    period_end: u32,
    record_from: u32,
    // Slots of the hits ring.
    hit_slots: u32,
    // Early exit (`engine::settle`): the tolerance, and max_period (0 = off), the rounding
    // floor and the bound on the error left.
    settle_eps: f32,
    settle_max_period: u32,
    settle_floor: f32,
    settle_rem: f32,
    // The queue (queue.wgsl): points of the run, the first sequence number whose ring slot
    // is not free yet, the positions of a chain, and live lanes per workgroup.
    points: u32,
    limit: u32,
    chain_len: u32,
    group_lanes: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Bindings 1 and 5 were the removed lockstep kernel's (per-lane records, status words):
// the queue keeps its records in `jobs` and a point's status in its ring slot.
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

// Early exit, the twin of `engine::settle` (`SettleRule::distance`, `converged`,
// `Settle::observe`), in the same f32 operations. Per lane: the reference hit at
// state[2 lanes + 2 lane ..], the last return's distance at state[4 lanes + lane].x, the
// period it was taken at in clock.z, and in clock.w the candidate lag (low 16 bits) and the
// verified span (bits 16..30; max-period <= 8191 keeps it below 2^15).
// (distance, scale) of hit h from the reference r: `SettleRule::distance`.
fn settle_distance(r: State, h: State) -> vec2<f32> {
    let d = max(abs(h.pos - r.pos), abs(h.vel - r.vel));
    let a = max(abs(r.pos), abs(r.vel));
    let dm = max(max(d.x, d.y), max(d.z, d.w));
    let am = max(1.0, max(max(a.x, a.y), max(a.z, a.w)));
    return vec2<f32>(dm, am);
}

// `SettleRule::converged`: at the rounding floor, or contracting with little error left.
fn settle_converged(d: f32, prev: f32, s: f32) -> bool {
    if (d <= params.settle_floor * s) {
        return true;
    }
    let r = d / prev;
    return prev > 0.0 && r < 1.0 && d * r / (1.0 - r) < params.settle_rem * s;
}

// `SettleRule::still`: has the orbit stayed within the tolerance of the hit its verified
// span started at (the drift test of the f32 rule)?
fn settle_still(start: State, h: State) -> bool {
    let ds = settle_distance(start, h);
    return ds.x < params.settle_eps * ds.y;
}

// The hit `h` after `done` completed periods; true once the lane has settled. Per lane the
// state buffer holds, after all lanes' states: the reference hit (2L + 2 lane), the last
// return's distance (4L + lane, .x) and the hit the verified span started at (5L + 2 lane).
fn settle_observe(lane: u32, done: u32, h: State) -> bool {
    let pmax = params.settle_max_period;
    let c = clock[lane];
    let k = done - c.z;
    var lag = c.w & 0xffffu;
    var span = c.w >> 16u;
    let rb = 2u * params.lanes + 2u * lane;
    let pb = 4u * params.lanes + lane;
    let sb = 5u * params.lanes + 2u * lane;
    let ds = settle_distance(State(state[rb], state[rb + 1u]), h);
    let close = ds.x < params.settle_eps * ds.y;
    let prev = state[pb].x;
    var moved = true;
    if (lag == 0u) {
        if (close) {
            lag = k;
            span = select(0u, k, settle_converged(ds.x, 0.0, ds.y));
            state[pb].x = ds.x;
            state[sb] = h.pos;
            state[sb + 1u] = h.vel;
        } else if (k < pmax) {
            moved = false;
        }
    } else if (k == lag) {
        if (close) {
            let counted = settle_converged(ds.x, prev, ds.y)
                || settle_still(State(state[sb], state[sb + 1u]), h);
            span = select(0u, span + k, counted);
            if (!counted) {
                state[sb] = h.pos;
                state[sb + 1u] = h.vel;
            }
            state[pb].x = ds.x;
        } else {
            lag = 0u;
            span = 0u;
            state[pb].x = 0.0;
        }
    } else {
        moved = false;
    }
    if (moved) {
        state[rb] = h.pos;
        state[rb + 1u] = h.vel;
        clock[lane].z = done;
    }
    clock[lane].w = lag | (span << 16u);
    // Whole cycles skipped only: recording starts at the phase the full transient gives.
    return lag != 0u && span >= 2u * pmax && (params.record_from - done) % lag == 0u;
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
