// Persistent lanes over a work queue: fixed-step RK4, f32, one point at a time per lane,
// each lane taking the next point as soon as its point ends.
//
// Rust twin: the point driver `src/engine/run.rs` (`drive_observed`, `Slot`: per-lane clocks,
// a freed lane refilled) over the SIMD lane queues of `src/engine/simd.rs`, run in f32 by the
// `cpu-f32` engine; host side `src/engine/gpu/queue.rs`. Appended to model.wgsl and
// rk4.wgsl: it uses their `rk4_step`, `is_diverged`, `tick`, `settle_jump` and the `params`,
// `forcing`, `state` and `clock` bindings (the state and clock of a lane in flight; early
// exit's per-lane words lie where rk4.wgsl puts them, with `params.lanes` lanes in flight).
//
// The queue: `jobs` holds every point of the run, sorted by N (steps per period) on the
// host, longest first, so lanes that claim at about the same time, neighbours in a
// subgroup, have similar N. `queue[0]` is the next unclaimed point; `queue[1 + lane]` is the lane's word: 0 = no
// point (claim one), QUEUE_EMPTY = nothing left, else (point + 1), with RUNNING set once
// the point has started. A claimed point starts only when its ring slot is free
// (point < params.limit, which the host raises as it drains the ring); until then its lane
// waits.
//
// Outputs go to per-point slots of a ring of `params.hit_slots` slots (slot = point % ring):
// in `hits`, the point's `record` section hits then its final state (8 floats each); in
// `done`, four words: point + 1 (written last: the host's sign that the slot is complete),
// 1 + the period it diverged in (0 if not), 1 + the period it settled at (0 if it ran the
// whole transient), and 0.
//
// A dispatch gives every lane `params.steps` steps of work across as many points as that
// covers. Mesa's software drivers silently stop a shader's loops after 65535 iterations
// per invocation; every iteration of both loops here takes at least one step, and the host
// keeps `steps` far below that cap.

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

// The lane's word after a claim: the next unclaimed point, or QUEUE_EMPTY.
fn claim() -> u32 {
    let p = atomicAdd(&queue[0], 1u);
    if (p >= params.points) {
        return QUEUE_EMPTY;
    }
    return p + 1u;
}

// Start point `p` on `lane`: its start state, a fresh clock and fresh early-exit words
// (the reference and span hits are the start state, as `Settle::new`).
fn start_point(lane: u32, p: u32) {
    let s = jobs[p].start;
    let l = params.lanes;
    state[2u * lane] = s[0];
    state[2u * lane + 1u] = s[1];
    state[2u * l + 2u * lane] = s[0];
    state[2u * l + 2u * lane + 1u] = s[1];
    state[4u * l + lane] = vec4<f32>(0.0);
    state[5u * l + 2u * lane] = s[0];
    state[5u * l + 2u * lane + 1u] = s[1];
    clock[lane] = vec4<u32>(0u);
}

// Base of point `p`'s slot in the hits ring (record hits, then the final state).
fn ring_base(p: u32) -> u32 {
    let record = params.period_end - params.record_from;
    return (p % params.hit_slots) * (record + 1u) * 8u;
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

// Point `p` ended with state `s` (the diverged one when st != 0): its final state, then
// its done words, the tag last.
fn finish_point(lane: u32, p: u32, s: State, st: u32) {
    let record = params.period_end - params.record_from;
    ring_store(ring_base(p) + record * 8u, s);
    let c = clock[lane];
    let d = 4u * (p % params.hit_slots);
    done[d + 1u] = st;
    done[d + 2u] = select(0u, c.z + 1u, (c.w >> 31u) == 1u);
    done[d + 3u] = 0u;
    done[d] = p + 1u;
}

@compute @workgroup_size(64)
fn rk4_queue(@builtin(global_invocation_id) gid: vec3<u32>) {
    let lane = gid.x;
    if (lane >= params.lanes) {
        return;
    }
    var w = atomicLoad(&queue[1u + lane]);
    var budget = params.steps;
    loop {
        if (w == 0u) {
            w = claim();
        }
        if (w == QUEUE_EMPTY) {
            break;
        }
        let p = (w & ~RUNNING) - 1u;
        if ((w & RUNNING) == 0u) {
            if (p >= params.limit) {
                break; // its ring slot is not drained yet: wait for the next round
            }
            start_point(lane, p);
            w = w | RUNNING;
        }
        let ln = jobs[p].lane;
        let half_h = ln.h / 2.0;
        let sixth_h = ln.h / 6.0;
        var s = State(state[2u * lane], state[2u * lane + 1u]);
        var j = clock[lane].x;
        var period = clock[lane].y;
        var st = 0u;
        var ended = false;
        // Steps to this period's end or the budget's, as rk4_lockstep.
        for (; budget > 0u; budget = budget - 1u) {
            s = rk4_step(ln.c, ln.table + 2u * j, ln.h, half_h, sixth_h, s);
            if (is_diverged(s)) {
                st = period + 1u;
                budget = budget - 1u;
                break;
            }
            let t = tick(j, period, ln.n);
            j = t.x;
            if (t.y != period) {
                if (period >= params.record_from) {
                    ring_store(ring_base(p) + (period - params.record_from) * 8u, s);
                }
                period = t.y;
                budget = budget - 1u;
                ended = true;
                break;
            }
        }
        if (ended && params.settle_max_period != 0u) {
            period = settle_jump(lane, period, s);
        }
        clock[lane].x = j;
        clock[lane].y = period;
        if (st != 0u || period >= params.period_end) {
            finish_point(lane, p, s, st);
            w = 0u;
            continue;
        }
        state[2u * lane] = s.pos;
        state[2u * lane + 1u] = s.vel;
        if (budget == 0u) {
            break;
        }
    }
    atomicStore(&queue[1u + lane], w);
}
