// The monodromy of a periodic run on the device (`--floquet`): one lane per (point,
// direction), RK4 of the state and one tangent direction for the point's p periods from its
// section state, with no renormalisation, so the tangent that comes back is one column of
// the p-period map's derivative, in f32.
//
// Rust twin: `floquet::monodromy` (f64 dual numbers, one direction at a time, the same
// steps on the same forcing table), host side `src/engine/gpu/monodromy.rs`. Appended to
// model.wgsl, rk4.wgsl and tangent.wgsl: it steps with tangent.wgsl's `drk4_step` and uses
// the `params` (lanes, steps a dispatch), `state`, `clock` and `tangent` bindings of those
// files, laid out here: lane i's values at `state[2 i ..]`, its tangent at
// `tangent[2 i ..]`, and in `clock[i]` the steps taken, the steps to take (p N) and 1 once
// it diverged. Lanes 8 q .. 8 q + 7 are point q's directions and share its `Lane` record.
//
// A dispatch gives every lane `params.steps` steps at most (the host keeps it below Mesa's
// loop cap, as for the queue); the host dispatches until the longest lane is done. The
// divergence test runs at each period's end, as the twin's does.

@group(0) @binding(9) var<storage, read> points: array<Lane>;

@compute @workgroup_size(64)
fn monodromy(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= params.lanes) {
        return;
    }
    var k = clock[i];
    if (k.z != 0u || k.x >= k.y) {
        return;
    }
    let ln = points[i / 8u];
    var d = dual_of(State(state[2u * i], state[2u * i + 1u]), tangent[2u * i], tangent[2u * i + 1u]);
    var j = k.x % ln.n;
    var f0 = forcing_start(ln.table, j);
    let half_h = ln.h * 0.5;
    let end = min(k.y, k.x + params.steps);
    loop {
        if (k.x >= end) {
            break;
        }
        let f = forcing_step(ln.table + j);
        d = drk4_step(ln.c, f0, f.xy, f.zw, ln.h, half_h, ln.sixth_h, d);
        f0 = f.zw;
        k.x = k.x + 1u;
        j = j + 1u;
        if (j == ln.n) {
            j = 0u;
            if (is_diverged(values(d))) {
                k.z = 1u;
                break;
            }
        }
    }
    let v = values(d);
    let t = tangent_of(d);
    state[2u * i] = v.pos;
    state[2u * i + 1u] = v.vel;
    tangent[2u * i] = t[0];
    tangent[2u * i + 1u] = t[1];
    clock[i] = k;
}
