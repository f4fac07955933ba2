// Persistent lanes over a work queue: fixed-step RK4, f32, one continuation chain at a time
// per lane (one point when starting fresh), each lane taking the next chain as soon as its
// own ends.
//
// Rust twin: the point driver `src/engine/run.rs` (`drive_observed`, `Slot`: per-lane clocks,
// a freed lane refilled) over the SIMD lane queues of `src/engine/simd.rs`, run in f32 by the
// `cpu-f32` engine, and `engine::run::next_start` for where a chain's next point starts;
// host side `src/engine/gpu/queue/` (its memory `buffers.rs`, its submissions `rounds.rs`). Appended to model.wgsl, rk4.wgsl and a stepping
// file: it uses rk4.wgsl's `settle_jump` and the `params`, `state` and `clock` bindings (the
// state and clock of a lane in flight; early exit's per-lane words lie where rk4.wgsl puts
// them, with `params.lanes` lanes in flight). The stepping file supplies `Carry` (what a
// lane keeps in registers from step to step) with `carry_load`, `carry_step`,
// `carry_state`, `carry_period_end` and `carry_store`, and `point_started`,
// `point_finished` and `SLOT_EXTRA`: `queue_step.wgsl` for plain runs,
// `queue_tangent.wgsl` (after tangent.wgsl) for `--lyapunov`, which steps each lane's
// tangent vector along and puts the point's sum of ln |v| in its slot. The queue logic is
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
// A point's outputs go to a ring slot of its own: `queue[1]` hands out the next sequence
// number, and the point's slot is seq % `params.hit_slots`. A point starts only when its
// slot is free (seq < params.limit, which the host raises as it drains the ring in sequence
// order); until then its lane waits. Lane l's four words at `queue[4 + 4 l]`: its chain
// (0 = none, claim one; QUEUE_EMPTY = nothing left; else chain + 1), the position in the
// chain, seq + 1 of its point (0 = none yet) with RUNNING set once the point has started,
// and 1 when the next position continues from the lane's state.
//
// In a slot: in `hits`, the point's `record` section hits then its final state (8 floats
// each), its `METRIC_WORDS` metric words (metrics.wgsl), then `SLOT_EXTRA` floats; in `done`, four words: seq + 1 (written last: the host's sign that the slot is
// complete), 1 + the period it diverged in (0 if not), 1 + the period it settled at (0 if
// it ran the whole transient), and the job's index.
//
// A dispatch gives every lane `params.steps` steps of work across as many points as that
// covers. Mesa's software drivers silently stop a shader's loops after 65535 iterations
// per invocation; every iteration of either loop here takes at least one step, and the
// host keeps `steps` far below that cap.
//
// One loop, one step an iteration: the work of a period's end (its hit, the settling test)
// and of a point's end (its slot, the next claim and start) are branches inside it, not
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
const RUNNING: u32 = 0x80000000u;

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

// Base of point `p`'s slot in the hits ring (record hits, the final state, then
// `SLOT_EXTRA` floats of the stepping file's own).
fn ring_base(p: u32) -> u32 {
    let record = params.period_end - params.record_from;
    return (p % params.hit_slots) * ((record + 1u) * 8u + METRIC_WORDS + SLOT_EXTRA);
}

fn ring_store(base: u32, s: State) {
    hits[base] = s.pos.x;
    hits[base + 1u] = s.pos.y;
    hits[base + 2u] = s.pos.z;
    hits[base + 3u] = s.pos.w;
    hits[base + 4u] = s.vel.x;
    hits[base + 5u] = s.vel.y;
    hits[base + 6u] = s.vel.z;
    hits[base + 7u] = s.vel.w;
}

// Job `job`, sequence number `p`, ended with state `s` (the diverged one when st != 0) and
// metrics `m`: its final state, its metric words and the stepping file's floats
// (`point_finished`), then its done words, the tag last.
fn finish_point(lane: u32, p: u32, job: u32, s: State, st: u32, m: Metrics) {
    let record = params.period_end - params.record_from;
    let base = ring_base(p) + record * 8u;
    ring_store(base, s);
    metrics_store(base + 8u, m);
    point_finished(lane, base + 8u + METRIC_WORDS);
    let c = clock[lane];
    let d = 4u * (p % params.hit_slots);
    done[d + 1u] = st;
    done[d + 2u] = select(0u, c.z + 1u, (c.w >> 31u) == 1u);
    done[d + 3u] = job;
    done[d] = p + 1u;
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
    let words = 4u + 4u * lane;
    var chain = atomicLoad(&queue[words]);
    var k = atomicLoad(&queue[words + 1u]);
    var w = atomicLoad(&queue[words + 2u]);
    var continues = atomicLoad(&queue[words + 3u]);
    var budget = params.steps;
    // The running point, in registers while `live`: its job, sequence number, record, clock
    // and continues, and the phase at its next step's start.
    var live = false;
    var p = 0u;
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
            if (w == 0u) {
                w = atomicAdd(&queue[1u], 1u) + 1u;
            }
            p = (w & ~RUNNING) - 1u;
            job = (chain - 1u) * params.chain_len + k;
            if ((w & RUNNING) == 0u) {
                if (p >= params.limit) {
                    break; // its ring slot is not drained yet: wait for the next round
                }
                var start = jobs[job].start;
                if (k > 0u && continues == 1u) {
                    start = array<vec4<f32>, 2>(state[2u * lane], state[2u * lane + 1u]);
                }
                start_point(lane, start);
                w = w | RUNNING;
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
            if (st == 0u && j == ln.n) {
                j = 0u;
                carry_period_end(&c, period);
                m = metrics_fold(m);
                if (period >= params.record_from) {
                    ring_store(ring_base(p) + (period - params.record_from) * 8u, s);
                }
                period = settle_jump(lane, period + 1u, s);
                if (period == params.record_from) {
                    m = metrics_begin(s);
                }
            }
            clock[lane].x = j;
            clock[lane].y = period;
            if (st == 0u) {
                // The state carried: to the next dispatch, or to the chain's next position.
                state[2u * lane] = s.pos;
                state[2u * lane + 1u] = s.vel;
            }
            carry_store(lane, c);
            metrics_save(lane, m);
            if (st != 0u || period >= params.period_end) {
                finish_point(lane, p, job, s, st, m);
                continues = select(0u, 1u, st == 0u);
                w = 0u;
                k = k + 1u;
                if (k == params.chain_len) {
                    chain = 0u;
                }
                live = false;
            } else if (budget == 0u) {
                break;
            }
        }
    }
    atomicStore(&queue[words], chain);
    atomicStore(&queue[words + 1u], k);
    atomicStore(&queue[words + 2u], w);
    atomicStore(&queue[words + 3u], continues);
}
