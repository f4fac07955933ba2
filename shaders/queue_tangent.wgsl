// The stepping of the queue kernel's `--lyapunov` runs (`shaders/queue.wgsl`, appended after
// this file; tangent.wgsl before it): a point's steps within one dispatch, RK4 of the state
// and its tangent vector, with Benettin renormalisation at every period end, as the
// lockstep tangent kernel `rk4_tangent` does (the same `drk4_step` and `renormalise`).
//
// Rust twins: `engine::cpu::TangentRk4` (`src/integrate/tangent.rs`), and the plain
// stepping `queue_step.wgsl` for everything but the tangent.
//
// Bindings of tangent.wgsl, laid out for lanes in flight: `tangent[0..2]` is the start
// vector every point begins from (`integrate::tangent::start_vector`, written once by the
// host), lane l's tangent at `tangent[2 + 2 l ..]`, its sum of ln |v| and the periods counted
// in `lnsum[l]`.

// A point's ring slot ends with its (sum of ln |v|, periods counted).
const SLOT_EXTRA: u32 = 2u;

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

// `advance` of queue_step.wgsl on duals; the tangent renormalised (and ln |v| counted, from
// the first recorded period on) when the period ends.
fn advance(lane: u32, ln: Lane, s0: State, j0: u32, period: u32, budget: ptr<function, u32>) -> Advanced {
    let half_h = ln.h / 2.0;
    let sixth_h = ln.h / 6.0;
    let t = 2u + 2u * lane;
    var s = dual_of(s0, tangent[t], tangent[t + 1u]);
    var acc = lnsum[lane];
    var j = j0;
    var st = 0u;
    var ended = false;
    var f0 = forcing_start(ln.table, j);
    for (; *budget > 0u; *budget = *budget - 1u) {
        let f = forcing_step(ln.table + j);
        let f1 = f.xy;
        let f2 = f.zw;
        s = drk4_step(ln.c, f0, f1, f2, ln.h, half_h, sixth_h, s);
        f0 = f2;
        if (is_diverged(values(s))) {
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
    if (ended) {
        renormalise(&s, &acc, period);
    }
    let tv = tangent_of(s);
    tangent[t] = tv[0];
    tangent[t + 1u] = tv[1];
    lnsum[lane] = acc;
    return Advanced(values(s), j, st, ended);
}
