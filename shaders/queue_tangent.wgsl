// The stepping of the queue kernel's `--lyapunov` runs (`shaders/queue.wgsl`, appended after
// this file; tangent.wgsl before it): what a lane keeps in registers between its steps
// (`Carry`: the state and its tangent vector as duals, and the sum of ln |v|), one RK4 step
// of both, and Benettin renormalisation at every period end, as the CPU tangent runs do
// (the same `drk4_step` and `renormalise`).
//
// Rust twins: `engine::cpu::TangentRk4` (`src/integrate/tangent.rs`), and the plain
// stepping `queue_step.wgsl` for everything but the tangent.
//
// Bindings of tangent.wgsl, laid out for lanes in flight: `tangent[0..2]` is the start
// vector every point begins from (`integrate::tangent::start_vector`, written once by the
// host), lane l's tangent at `tangent[2 + 2 l ..]`, its sum of ln |v| and the periods counted
// in `lnsum[l]`.

// A point's completion record ends with its (sum of ln |v|, periods counted).
const SLOT_EXTRA: u32 = 2u;

struct Carry {
    d: DState,
    acc: vec2<f32>,
}

fn point_started(lane: u32) {
    tangent[2u + 2u * lane] = tangent[0];
    tangent[3u + 2u * lane] = tangent[1];
    lnsum[lane] = vec2<f32>(0.0);
}

fn point_finished(lane: u32, base: u32) {
    let acc = lnsum[lane];
    hits[base] = acc.x;
    hits[base + 1u] = acc.y;
}

// The carry of a lane whose state is `s`: its tangent and sum from its own words.
fn carry_load(lane: u32, s: State) -> Carry {
    let t = 2u + 2u * lane;
    return Carry(dual_of(s, tangent[t], tangent[t + 1u]), lnsum[lane]);
}

fn carry_state(c: Carry) -> State {
    return values(c.d);
}

fn carry_step(ln: Lane, f0: vec2<f32>, f1: vec2<f32>, f2: vec2<f32>, half_h: f32, sixth_h: f32, c: Carry) -> Carry {
    return Carry(drk4_step(ln.c, f0, f1, f2, ln.h, half_h, sixth_h, c.d), c.acc);
}

// At the end of period `period` (0-based): the tangent renormalised, ln |v| counted from the
// first recorded period on.
fn carry_period_end(c: ptr<function, Carry>, period: u32) {
    // Through locals: naga 30's SPIR-V writer fails on pointers to a pointee's fields.
    var d = (*c).d;
    var acc = (*c).acc;
    renormalise(&d, &acc, period);
    *c = Carry(d, acc);
}

// The tangent and the sum back to the lane's words (its state the caller stores).
fn carry_store(lane: u32, c: Carry) {
    let t = 2u + 2u * lane;
    let tv = tangent_of(c.d);
    tangent[t] = tv[0];
    tangent[t + 1u] = tv[1];
    lnsum[lane] = c.acc;
}
