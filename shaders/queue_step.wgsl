// The stepping of the queue kernel's plain runs (`shaders/queue.wgsl`, appended after this
// file): a point's steps within one dispatch, RK4 of the state alone.
//
// Rust twin: `engine::simd`'s period stepper under `engine::run` (the `cpu-f32` engine), and
// `rk4_step_at` of rk4.wgsl for the step itself.

// No floats of its own in a point's ring slot.
const SLOT_EXTRA: u32 = 0u;

fn point_started(lane: u32) {}

fn point_finished(lane: u32, base: u32) {}

// Steps from `s` at step `j0` of period `period`, to the period's end or until `budget`
// (decremented per step) runs out. The loop holds the step and its two tests only, the
// period's hit stored by the caller (period-end work in rk4_lockstep's step loop had cost
// lavapipe 1.7x). A step's end phase is the next one's start, so a step reads one texel
// (its middle and end phases), not three table entries. Together these took a third of the
// kernel's CPU time on lavapipe, and the texel instead of storage reads 1.8-1.9x more
// (docs/performance.md).
fn advance(lane: u32, ln: Lane, s0: State, j0: u32, period: u32, budget: ptr<function, u32>) -> Advanced {
    let half_h = ln.h / 2.0;
    let sixth_h = ln.h / 6.0;
    var s = s0;
    var j = j0;
    var st = 0u;
    var ended = false;
    var f0 = forcing_start(ln.table, j);
    for (; *budget > 0u; *budget = *budget - 1u) {
        let f = forcing_step(ln.table + j);
        let f1 = f.xy;
        let f2 = f.zw;
        s = rk4_step_at(ln.c, f0, f1, f2, ln.h, half_h, sixth_h, s);
        f0 = f2;
        if (is_diverged(s)) {
            st = period + 1u;
            *budget = *budget - 1u;
            break;
        }
        j = j + 1u;
        if (j == ln.n) {
            j = 0u;
            *budget = *budget - 1u;
            ended = true;
            break;
        }
    }
    return Advanced(s, j, st, ended);
}
