// Persistent lanes over a work queue: fixed-step RK4, f32, one continuation chain at a time
// per lane (one point when starting fresh), each lane taking the next chain as soon as its
// own ends.
//
// Rust twin: the point driver `src/engine/run.rs` (`drive_observed`, `Slot`: per-lane clocks,
// a freed lane refilled) over the SIMD lane queues of `src/engine/simd.rs`, run in f32 by the
// `cpu-f32` engine, and `engine::run::next_start` for where a chain's next point starts;
// host side `src/engine/gpu/queue/` (its memory `buffers.rs`, its submissions `rounds.rs`).
// Appended to model.wgsl, rk4.wgsl and a stepping file: it uses rk4.wgsl's `settle_jump`
// and the `params`, `state` and `clock` bindings (the state and clock of a lane in flight;
// early exit's per-lane words lie where rk4.wgsl puts them, with `params.lanes` lanes in
// flight). The stepping file supplies `Carry` (what a
// lane keeps in registers from step to step) with `carry_load`, `carry_step`,
// `carry_state`, `carry_period_end` and `carry_store`, and `point_started`,
// `point_finished` and `SLOT_EXTRA`: `queue_step.wgsl` for plain runs,
// `queue_tangent.wgsl` (after tangent.wgsl) for `--lyapunov`, which steps each lane's
// tangent vector along and puts the point's sum of ln |v| in its completion record. The queue logic is
// written once, for both.
//
// The queue: `jobs` holds every point of the run, chain by chain: `params.chain_len`
// consecutive jobs are one continuation chain's positions in order (1 when starting fresh).
// The host sorts the chains by their steps per period, longest first, so lanes that claim
// at about the same time, neighbours in a subgroup, have similar N. A lane claims a whole
// chain (`queue[0]`, the next unclaimed chain) and runs its positions one after another,
// each from the previous one's final state, still in the lane (from the job's own start,
// the chain's initial state, at the chain's first position or after a divergence): no
// position waits for the other chains' points.
//
// A point's outputs are appended to two lists, each through an atomic counter: a hit, tagged
// with its job and recorded period, at each recorded period's end, and the point's
// completion record (its final state, `METRIC_WORDS` metric words, `SLOT_EXTRA` floats of the
// stepping file's own, and in `done` its job, 1 + the period it diverged in (0 if not) and
// 1 + the period it settled at (0 if it ran the whole transient)) when it ends. Each list
// has two halves, used by rounds in turn (`params.half`); the host copies a round's used
// parts in the round after next, before that one's dispatches reuse them, so nothing waits
// for a slot and only what was written crosses to the host. A lane that finds a list full
// keeps what it could not append in its own words and stops for this dispatch; it appends
// that first when it next runs (the round after, in the other half). So a lane's hits reach
// the lists in order, and before its point's completion record.
//
// Lane l's five words at `queue[QUEUE_HEAD + 5 l]`: its chain (0 = none, claim one;
// QUEUE_EMPTY = nothing left; else chain + 1), the position in the chain, its point's state
// (0 = not started, 1 = running, 2 + the diverged word = ended, its completion record not
// appended yet), 1 when the next position continues from the lane's state, and 1 + the
// recorded period of a hit not appended yet (0 = none; the hit is the lane's state).
// `queue[0]` is the next unclaimed chain; `queue[2 + 2 h]` and `queue[3 + 2 h]` count the
// hits and completion records appended to half h this round (the host clears them).
//
// In half h of `hits` (floats): `hit_cap` hits of 8 floats, then `done_cap` completion
// records of 8 + METRIC_WORDS + SLOT_EXTRA floats; of `done` (words): each hit's (job,
// recorded period), then each completion record's three words.
//
// A dispatch gives every lane `params.steps` steps of work across as many points as that
// covers. Mesa's software drivers silently stop a shader's loops after 65535 iterations
// per invocation; every iteration of either loop here takes at least one step, and the
// host keeps `steps` far below that cap.
//
// One loop, one step an iteration: the work of a period's end (its hit, the settling test)
// and of a point's end (its completion record, the next claim and start) are branches inside it, not
// the exits of an inner step loop. On a SIMT device a subgroup reconverges at the end of a
// loop, so with an inner loop to each period's end a lane that reached its own waited there
// for its subgroup's longest N, every period (`schedule::held_slots`, docs/performance.md
// "Lanes held at period ends"); here it waits only through the branch. A software adapter
// (llvmpipe) runs every branch of a loop's body under a mask, taken or not, so there that
// work would cost every step (8x slower on map48): its pipeline sets `PERIOD_LOOP`, and the
// steps to a period's end run as an inner loop, as they did before (`queue::LoopShape`).
override PERIOD_LOOP: bool = false;

// Rust twin: `engine::gpu::queue::Job`.
struct Job {
    lane: Lane,
    start: array<vec4<f32>, 2>,
}

const QUEUE_EMPTY: u32 = 0xffffffffu;
// Words of `queue` before the lanes' (Rust twin: `QUEUE_HEAD_WORDS`), and a lane's.
const QUEUE_HEAD: u32 = 8u;
const LANE_WORDS: u32 = 5u;
// A lane's point state: not started, running; 2 + the diverged word once it ended.
const RUNNING: u32 = 1u;
const ENDED: u32 = 2u;

@group(0) @binding(9) var<storage, read> jobs: array<Job>;
@group(0) @binding(10) var<storage, read_write> queue: array<atomic<u32>>;
@group(0) @binding(11) var<storage, read_write> done: array<u32>;

// The lane's chain word after a claim: the next unclaimed chain + 1, or QUEUE_EMPTY.
fn claim() -> u32 {
    let c = atomicAdd(&queue[0], 1u);
    if (c >= params.points / params.chain_len) {
        return QUEUE_EMPTY;
    }
    return c + 1u;
}

// Start a point on `lane` from `s`: a fresh clock and fresh early-exit words (the
// reference and span hits are the start state, as `Settle::new`).
fn start_point(lane: u32, s: array<vec4<f32>, 2>) {
    let l = params.lanes;
    state[2u * lane] = s[0];
    state[2u * lane + 1u] = s[1];
    state[2u * l + 2u * lane] = s[0];
    state[2u * l + 2u * lane + 1u] = s[1];
    settle_restart_span(lane, State(s[0], s[1]));
    clock[lane] = vec4<u32>(0u);
    // With no transient the recorded periods begin here (else at the transient's end).
    metrics_save(lane, metrics_begin(State(s[0], s[1])));
    point_started(lane);
}

// Floats of a completion record, and of one half of `hits`; words of one half of `done`.
fn record_floats() -> u32 {
    return 8u + METRIC_WORDS + SLOT_EXTRA;
}

fn half_floats() -> u32 {
    return params.hit_cap * 8u + params.done_cap * record_floats();
}

fn half_words() -> u32 {
    return params.hit_cap * 2u + params.done_cap * 3u;
}

fn store_state(base: u32, s: State) {
    hits[base] = s.pos.x;
    hits[base + 1u] = s.pos.y;
    hits[base + 2u] = s.pos.z;
    hits[base + 3u] = s.pos.w;
    hits[base + 4u] = s.vel.x;
    hits[base + 5u] = s.vel.y;
    hits[base + 6u] = s.vel.z;
    hits[base + 7u] = s.vel.w;
}

// Append hit `s` of job `job`'s recorded period `r` to this round's half; false where the
// half's hits are full.
fn append_hit(job: u32, r: u32, s: State) -> bool {
    let h = params.half;
    let i = atomicAdd(&queue[2u + 2u * h], 1u);
    if (i >= params.hit_cap) {
        return false;
    }
    store_state(h * half_floats() + 8u * i, s);
    let d = h * half_words() + 2u * i;
    done[d] = job;
    done[d + 1u] = r;
    return true;
}

// Append job `job`'s completion record (ended with state `s`, the diverged one when
// st != 0, and metrics `m`; the stepping file's floats from `point_finished`); false where
// the half's completion records are full.
fn append_done(lane: u32, job: u32, s: State, st: u32, m: Metrics) -> bool {
    let h = params.half;
    let i = atomicAdd(&queue[3u + 2u * h], 1u);
    if (i >= params.done_cap) {
        return false;
    }
    let base = h * half_floats() + params.hit_cap * 8u + i * record_floats();
    store_state(base, s);
    metrics_store(base + 8u, m);
    point_finished(lane, base + 8u + METRIC_WORDS);
    let c = clock[lane];
    let d = h * half_words() + params.hit_cap * 2u + 3u * i;
    done[d] = job;
    done[d + 1u] = st;
    done[d + 2u] = select(0u, c.z + 1u, (c.w >> 31u) == 1u);
    return true;
}

// A workgroup holds `params.group_lanes` live lanes (fewer than 64 where a software
// adapter spreads a few lanes over its cores).
@compute @workgroup_size(64)
fn rk4_queue(
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(local_invocation_id) lid: vec3<u32>,
) {
    let lane = wid.x * params.group_lanes + lid.x;
    if (lid.x >= params.group_lanes || lane >= params.lanes) {
        return;
    }
    let words = QUEUE_HEAD + LANE_WORDS * lane;
    var chain = atomicLoad(&queue[words]);
    var k = atomicLoad(&queue[words + 1u]);
    var w = atomicLoad(&queue[words + 2u]);
    var continues = atomicLoad(&queue[words + 3u]);
    var pending = atomicLoad(&queue[words + 4u]);
    var budget = params.steps;
    // The running point, in registers while `live`: its job, record, clock and the phase
    // at its next step's start.
    var live = false;
    var job = 0u;
    var ln: Lane;
    var c: Carry;
    var m: Metrics;
    var j = 0u;
    var period = 0u;
    var f0 = vec2<f32>(0.0);
    var half_h = 0.0;
    var sixth_h = 0.0;
    loop {
        if (!live) {
            // What a full list refused in an earlier dispatch: a hit, then the record of
            // an ended point (both the lane's state).
            if (pending != 0u || w >= ENDED) {
                job = (chain - 1u) * params.chain_len + k;
                let s = State(state[2u * lane], state[2u * lane + 1u]);
                if (pending != 0u) {
                    if (!append_hit(job, pending - 1u, s)) {
                        break;
                    }
                    pending = 0u;
                }
                if (w >= ENDED) {
                    if (!append_done(lane, job, s, w - ENDED, metrics_load(lane))) {
                        break;
                    }
                    continues = select(0u, 1u, w == ENDED);
                    w = 0u;
                    k = k + 1u;
                    if (k == params.chain_len) {
                        chain = 0u;
                    }
                }
            }
            if (budget == 0u) {
                break;
            }
            if (chain == 0u) {
                chain = claim();
                k = 0u;
            }
            if (chain == QUEUE_EMPTY) {
                break;
            }
            job = (chain - 1u) * params.chain_len + k;
            if (w == 0u) {
                var start = jobs[job].start;
                if (k > 0u && continues == 1u) {
                    start = array<vec4<f32>, 2>(state[2u * lane], state[2u * lane + 1u]);
                }
                start_point(lane, start);
                w = RUNNING;
            }
            ln = jobs[job].lane;
            c = carry_load(lane, State(state[2u * lane], state[2u * lane + 1u]));
            m = metrics_load(lane);
            j = clock[lane].x;
            period = clock[lane].y;
            f0 = forcing_start(ln.table, j);
            half_h = ln.h * 0.5;
            sixth_h = ln.sixth_h;
            live = true;
        }
        // The steps: one (the rare work below is then a branch of the one loop), or with
        // `PERIOD_LOOP` as many as reach the period's end. A step's end phase is the next
        // one's start, so a step reads one texel (its middle and end phases), not three
        // table entries (docs/performance.md).
        var s: State;
        var st = 0u;
        loop {
            let f = forcing_step(ln.table + j);
            c = carry_step(ln, f0, f.xy, f.zw, half_h, sixth_h, c);
            f0 = f.zw;
            budget = budget - 1u;
            j = j + 1u;
            s = carry_state(c);
            st = select(0u, period + 1u, is_diverged(s));
            if (period >= params.record_from) {
                m = metrics_step(ln.c, f.zw, s, m);
            }
            if (!PERIOD_LOOP || st != 0u || j == ln.n || budget == 0u) {
                break;
            }
        }
        if (st != 0u || j == ln.n || budget == 0u) {
            // A period's end, a divergence or the dispatch's last step.
            var stored = true;
            if (st == 0u && j == ln.n) {
                j = 0u;
                carry_period_end(&c, period);
                m = metrics_fold(m);
                if (period >= params.record_from) {
                    let r = period - params.record_from;
                    stored = append_hit(job, r, s);
                    pending = select(r + 1u, 0u, stored);
                }
                period = settle_jump(lane, period + 1u, s);
                if (period == params.record_from) {
                    m = metrics_begin(s);
                }
            }
            clock[lane].x = j;
            clock[lane].y = period;
            // The state carried: to the next dispatch, to the chain's next position (not
            // after a divergence), or to what a full list refused.
            state[2u * lane] = s.pos;
            state[2u * lane + 1u] = s.vel;
            carry_store(lane, c);
            metrics_save(lane, m);
            if (st != 0u || period >= params.period_end) {
                live = false;
                if (!stored || !append_done(lane, job, s, st, m)) {
                    w = ENDED + st;
                    break;
                }
                continues = select(0u, 1u, st == 0u);
                w = 0u;
                k = k + 1u;
                if (k == params.chain_len) {
                    chain = 0u;
                }
            } else if (!stored || budget == 0u) {
                break;
            }
        }
    }
    atomicStore(&queue[words], chain);
    atomicStore(&queue[words + 1u], k);
    atomicStore(&queue[words + 2u], w);
    atomicStore(&queue[words + 3u], continues);
    atomicStore(&queue[words + 4u], pending);
}
