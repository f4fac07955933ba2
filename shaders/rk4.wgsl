// Lockstep fixed-step RK4 over many lanes (one parameter point per lane), f32.
//
// Rust twin: `src/integrate/rk4.rs` (`step`, `ForcingTable`, `period_steps`) under the point
// driver `src/engine/run.rs` (transient, then recorded periods, divergence), run in
// f32 by the `cpu-f32` engine. Same stage order, same update expression
// `y + h/6 (k1 + 2 k2 + 2 k3 + k4)`, same forcing table: the phase at half step m of a period
// is pi m / N, read from the lane's table at `forcing[table + m]`, indexed by the lane's
// integer step counter `j` — never from an accumulated float time.
//
// Each lane carries its own clock (step j within the period, period index) and its own N and
// h = T / N, so its section hits land exactly on period boundaries. The host buckets lanes
// whose N are equal or close (`engine::gpu::BUCKET_SPREAD`) into one dispatch stream, so a
// lane at Omega = 5 never waits for the steps of a lane at Omega = 0.05. A dispatch advances
// every live lane by `params.steps` steps, or until it completes period `period_end`, the end
// of the current readback chunk, where it waits (idle) for the slower lanes of its bucket.
//
// Hits (the state at the end of each recorded period) go to `hits`, slot = period - hit_base,
// laid out [slot][component][lane] so neighbouring lanes write neighbouring words.
//
// Mesa's software drivers silently stop a shader's loops after 65535 iterations per
// invocation; the host keeps `steps` far below that (`engine::gpu::MAX_STEPS_PER_DISPATCH`).
//
// A lane that diverges stops at that step with status = 1 + the period it diverged in; later
// dispatches skip it. No other lane is affected.
//
// A lane whose hits repeat during the transient (early exit, `settle_jump`) jumps its clock
// to the first recorded period and idles until the recorded chunks begin.
//
// `lane_active`, `steps_of`, `load_state`, `tick`, `store_hit`, `settle_jump` and `save_lane`
// are shared with the tangent kernel (`tangent.wgsl`, appended to this file).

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
    lanes: u32,
    steps: u32,
    period_end: u32,
    record_from: u32,
    hit_base: u32,
    hit_slots: u32,
    // Early exit (`engine::settle`): the tolerance, and max_period (0 = off), the rounding
    // floor and the bound on the error left.
    settle_eps: f32,
    settle_max_period: u32,
    settle_floor: f32,
    settle_rem: f32,
    // The queue kernel's (queue.wgsl): points of the run, the first sequence number whose
    // ring slot is not free yet, the positions of a chain, and live lanes per workgroup.
    // Unused here.
    points: u32,
    limit: u32,
    chain_len: u32,
    group_lanes: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<uniform> params: DispatchParams;
@group(0) @binding(1) var<storage, read> lanes: array<Lane>;
@group(0) @binding(2) var<storage, read> forcing: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read_write> state: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> clock: array<vec4<u32>>;
@group(0) @binding(5) var<storage, read_write> status: array<u32>;
@group(0) @binding(6) var<storage, read_write> hits: array<f32>;

fn axpy(a: f32, x: State, y: State) -> State {
    return State(fma(vec4<f32>(a), x.pos, y.pos), fma(vec4<f32>(a), x.vel, y.vel));
}

// One RK4 step from `s` at forcing-table entry `m` (the step's start phase): the twin of
// `integrate::rk4::step`, shared by the lockstep and queue kernels.
fn rk4_step(c: Coeffs, m: u32, h: f32, half_h: f32, sixth_h: f32, s: State) -> State {
    return rk4_step_at(c, forcing[m], forcing[m + 1u], forcing[m + 2u], h, half_h, sixth_h, s);
}

// The same step with the forcing at its start, middle and end (`forcing[m]`, `[m + 1]`,
// `[m + 2]`) given: the queue kernel carries the end's to the next step.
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

// Does this invocation's lane have work in this dispatch? Lanes past the count, diverged
// lanes (status != 0) and lanes already at the chunk's end (`period_end`) do not.
fn lane_active(lane: u32) -> bool {
    return lane < params.lanes && status[lane] == 0u && clock[lane].y < params.period_end;
}

// The lane's state as the host uploaded it or the last dispatch left it.
fn load_state(lane: u32) -> State {
    return State(state[2u * lane], state[2u * lane + 1u]);
}

// Store the section hit of `period` if it is recorded and in this chunk: slot =
// period - hit_base, laid out [slot][component][lane].
fn store_hit(lane: u32, period: u32, s: State) {
    if (period < params.record_from) {
        return;
    }
    let slot = period - params.hit_base;
    if (slot < params.hit_slots) {
        let stride = params.lanes;
        let base = slot * 8u * stride + lane;
        hits[base] = s.pos.x;
        hits[base + stride] = s.pos.y;
        hits[base + 2u * stride] = s.pos.z;
        hits[base + 3u * stride] = s.pos.w;
        hits[base + 4u * stride] = s.vel.x;
        hits[base + 5u * stride] = s.vel.y;
        hits[base + 6u * stride] = s.vel.z;
        hits[base + 7u * stride] = s.vel.w;
    }
}

// Save where the lane stopped: state, clock, and status when it diverged (st != 0).
fn save_lane(lane: u32, s: State, j: u32, period: u32, st: u32) {
    state[2u * lane] = s.pos;
    state[2u * lane + 1u] = s.vel;
    clock[lane].x = j;
    clock[lane].y = period;
    if (st != 0u) {
        status[lane] = st;
    }
}

// What an invocation steps with: its lane's record, the step fractions, and its clock.
struct Steps {
    ln: Lane,
    half_h: f32,
    sixth_h: f32,
    j: u32,
    period: u32,
}

fn steps_of(lane: u32) -> Steps {
    let ln = lanes[lane];
    let clk = clock[lane];
    return Steps(ln, ln.h / 2.0, ln.h / 6.0, clk.x, clk.y);
}

// The clock after a step that did not diverge: the next step, or step 0 of the next period.
fn tick(j: u32, period: u32, n: u32) -> vec2<u32> {
    if (j + 1u == n) {
        return vec2<u32>(0u, period + 1u);
    }
    return vec2<u32>(j + 1u, period);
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

@compute @workgroup_size(64)
fn rk4_lockstep(@builtin(global_invocation_id) gid: vec3<u32>) {
    let lane = gid.x;
    if (!lane_active(lane)) {
        return;
    }
    let k = steps_of(lane);
    let ln = k.ln;
    let c = ln.c;
    var s = load_state(lane);
    var j = k.j;
    var period = k.period;
    var st = 0u;

    // The step loop runs to a period's end; the period-end work (early exit) sits in the
    // outer loop, out of the hot one: inside it, it made lavapipe's code 1.7x slower. Both
    // loops' iterations count against Mesa's cap; together they stay far below it.
    var i = 0u;
    loop {
        var ended = false;
        for (; i < params.steps; i = i + 1u) {
            s = rk4_step(c, ln.table + 2u * j, ln.h, k.half_h, k.sixth_h, s);
            if (is_diverged(s)) {
                st = period + 1u;
                break;
            }
            let t = tick(j, period, ln.n);
            if (t.y != period) {
                store_hit(lane, period, s);
            }
            j = t.x;
            period = t.y;
            if (j == 0u) {
                i = i + 1u;
                ended = true;
                break;
            }
        }
        if (!ended || st != 0u) {
            break;
        }
        period = settle_jump(lane, period, s);
        if (period >= params.period_end) {
            break;
        }
    }
    save_lane(lane, s, j, period, st);
}
