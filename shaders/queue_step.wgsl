// The stepping of the queue kernel's plain runs (`shaders/queue.wgsl`, appended after this
// file): what a lane keeps in registers between its steps (`Carry`: the state alone) and
// one RK4 step of it.
//
// Rust twin: `engine::simd`'s period stepper under `engine::run` (the `cpu-f32` engine), and
// `rk4_step_at` of rk4.wgsl for the step itself.

// No floats of its own in a point's completion record.
const SLOT_EXTRA: u32 = 0u;

struct Carry {
    s: State,
}

fn point_started(lane: u32) {}

fn point_finished(lane: u32, base: u32) {}

// The carry of a lane whose state is `s` (read from its state words).
fn carry_load(lane: u32, s: State) -> Carry {
    return Carry(s);
}

fn carry_state(c: Carry) -> State {
    return c.s;
}

fn carry_step(ln: Lane, f0: vec2<f32>, f1: vec2<f32>, f2: vec2<f32>, half_h: f32, sixth_h: f32, c: Carry) -> Carry {
    return Carry(rk4_step_at(ln.c, f0, f1, f2, ln.h, half_h, sixth_h, c.s));
}

// At the end of period `period` (0-based): nothing beyond the hit, which the caller stores.
fn carry_period_end(c: ptr<function, Carry>, period: u32) {}

// What the lane's own words keep beyond its state (which the caller stores): nothing.
fn carry_store(lane: u32, c: Carry) {}
