// RK4 of the state and its tangent vector (variational equations), f32, and Benettin
// renormalisation at a period end: the helpers of the GPU half of `--lyapunov`, which
// `queue_tangent.wgsl` steps with.
//
// Rust twins: `src/integrate/tangent.rs` (`Dual`, `Benettin`) and `engine::cpu::TangentRk4`,
// which evaluate `src/model.rs::rhs` (and its `magnet_pair`) on dual numbers. Here a dual
// number is a vec2: x = value, y = derivative along the tangent. `drhs` and `dmagnet` are
// `rhs` and `magnet_pair` of model.wgsl written out on duals, operation for operation: the third
// copy of the physics, pinned to `model.rs` by `tests/gpu/probe.rs`
// (`drhs_matches_the_dual_rhs_of_model_rs`), which evaluates them on the GPU. `dmax` takes
// the derivative of the branch it takes, as `Dual::max` does.
//
// Uses `Coeffs`/`State` of model.wgsl and the bindings of rk4.wgsl (this file is appended to
// model.wgsl + rk4.wgsl), plus the tangent vectors and the per-lane sums of ln |v| (laid out
// by queue_tangent.wgsl).

@group(0) @binding(7) var<storage, read_write> tangent: array<vec4<f32>>;
@group(0) @binding(8) var<storage, read_write> lnsum: array<vec2<f32>>;

fn dmul(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(a.x * b.x, a.y * b.x + a.x * b.y);
}

fn ddiv(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    let q = a.x / b.x;
    return vec2<f32>(q, (a.y - q * b.y) / b.x);
}

fn dsqrt(a: vec2<f32>) -> vec2<f32> {
    let r = sqrt(a.x);
    return vec2<f32>(r, select(0.0, a.y / (2.0 * r), r > 0.0));
}

fn dmax(a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return select(b, a, a.x > b.x);
}

// A constant (zero derivative) times a dual.
fn cmul(c: f32, a: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(c * a.x, c * a.y);
}

// `a b + c` fused, on duals: `Dual::mul_add`, value and derivative each one `fma` chain.
fn dfma(a: vec2<f32>, b: vec2<f32>, c: vec2<f32>) -> vec2<f32> {
    return vec2<f32>(fma(a.x, b.x, c.x), fma(a.x, b.y, fma(a.y, b.x, c.y)));
}

// `dfma` with a constant `c` first: its zero derivative drops out exactly.
fn cfma(c: f32, a: vec2<f32>, b: vec2<f32>) -> vec2<f32> {
    return fma(vec2<f32>(c), a, b);
}

// The state as duals: component i is (value, tangent).
struct DState {
    s: array<vec2<f32>, 8>,
}

fn dmagnet(c: Coeffs, x: vec2<f32>, v: vec2<f32>) -> array<vec2<f32>, 2> {
    let one = vec2<f32>(1.0, 0.0);
    let ctrl = cfma(c.p, x, cmul(c.d, v));
    let num_p = one - ctrl;
    let num_m = one + ctrl;
    let den_p = one - x;
    let den_m = one + x;
    let inv = ddiv(one, dmul(den_p, den_m));
    let qp = dmul(dmul(num_p, den_m), inv);
    let qm = dmul(dmul(num_m, den_p), inv);
    return array<vec2<f32>, 2>(dmul(cmul(c.c_mag, qp), qp), dmul(cmul(c.c_mag, qm), qm));
}

fn drhs(c: Coeffs, cs: vec2<f32>, st: DState) -> DState {
    let xd = st.s[0];
    let yd = st.s[1];
    let xj = st.s[2];
    let yj = st.s[3];
    let vxd = st.s[4];
    let vyd = st.s[5];
    let vxj = st.s[6];
    let vyj = st.s[7];

    let fxpm = dmagnet(c, xj, vxj);
    let fypm = dmagnet(c, yj, vyj);
    let fx = dfma(cmul(c.alpha, xj), fypm[0] + fypm[1], fxpm[0] - fxpm[1]);
    let fy = dfma(cmul(c.alpha, yj), fxpm[0] + fxpm[1], fypm[0] - fypm[1]);

    let rho = dsqrt(dfma(xj, xj, dmul(yj, yj)));
    let pen = dmax(rho - vec2<f32>(c.clearance, 0.0), vec2<f32>(0.0, 0.0));
    let inv_rho = ddiv(vec2<f32>(1.0, 0.0), dmax(rho, vec2<f32>(1e-30, 0.0)));
    let cos_psi = dmul(xj, inv_rho);
    let sin_psi = dmul(yj, inv_rho);
    let fn_ = cmul(c.k, pen);
    let ft = cmul(c.mu_k, pen);
    let fax = dfma(ft, sin_psi, -dmul(fn_, cos_psi));
    let fay = dfma(-fn_, sin_psi, -dmul(ft, cos_psi));

    let dx = xd - xj;
    let dy = yd - yj;
    let damp_x = cfma(-c.two_zeta_r, vxd, -cmul(c.r2, dx));
    let damp_y = cfma(-c.two_zeta_r, vyd, -cmul(c.r2, dy)) - vec2<f32>(c.r2_w, 0.0);
    // The forcing term is a constant: it adds to the value only.
    let axd = vec2<f32>(fma(c.u_omega2, cs.x, damp_x.x), damp_x.y);
    let ayd = vec2<f32>(fma(c.u_omega2, cs.y, damp_y.x), damp_y.y);
    let axj = cfma(c.r2_over_gamma, dx, fx + fax);
    let ayj = cfma(c.r2_over_gamma, dy, fy + fay) - vec2<f32>(c.r2_w, 0.0);

    return DState(array<vec2<f32>, 8>(vxd, vyd, vxj, vyj, axd, ayd, axj, ayj));
}

// The values of a dual state (its derivatives dropped).
fn values(d: DState) -> State {
    return State(
        vec4<f32>(d.s[0].x, d.s[1].x, d.s[2].x, d.s[3].x),
        vec4<f32>(d.s[4].x, d.s[5].x, d.s[6].x, d.s[7].x),
    );
}

// Unrolled on purpose: Mesa's software drivers count every loop iteration against one
// 65535 cap per invocation, so the kernels loop over steps and points only.
fn daxpy(a: f32, x: DState, y: DState) -> DState {
    return DState(array<vec2<f32>, 8>(
        cfma(a, x.s[0], y.s[0]), cfma(a, x.s[1], y.s[1]), cfma(a, x.s[2], y.s[2]), cfma(a, x.s[3], y.s[3]),
        cfma(a, x.s[4], y.s[4]), cfma(a, x.s[5], y.s[5]), cfma(a, x.s[6], y.s[6]), cfma(a, x.s[7], y.s[7])));
}

// One RK4 step of the state and its tangent, the forcing at the step's start, middle and
// end given: `rk4_step_at` of rk4.wgsl on duals.
fn drk4_step(
    c: Coeffs,
    f0: vec2<f32>,
    f1: vec2<f32>,
    f2: vec2<f32>,
    h: f32,
    half_h: f32,
    sixth_h: f32,
    s: DState,
) -> DState {
    let k1 = drhs(c, f0, s);
    let k2 = drhs(c, f1, daxpy(half_h, k1, s));
    let k3 = drhs(c, f1, daxpy(half_h, k2, s));
    let k4 = drhs(c, f2, daxpy(h, k3, s));
    var n: DState;
    n.s[0] = cfma(sixth_h, k1.s[0] + 2.0 * k2.s[0] + 2.0 * k3.s[0] + k4.s[0], s.s[0]);
    n.s[1] = cfma(sixth_h, k1.s[1] + 2.0 * k2.s[1] + 2.0 * k3.s[1] + k4.s[1], s.s[1]);
    n.s[2] = cfma(sixth_h, k1.s[2] + 2.0 * k2.s[2] + 2.0 * k3.s[2] + k4.s[2], s.s[2]);
    n.s[3] = cfma(sixth_h, k1.s[3] + 2.0 * k2.s[3] + 2.0 * k3.s[3] + k4.s[3], s.s[3]);
    n.s[4] = cfma(sixth_h, k1.s[4] + 2.0 * k2.s[4] + 2.0 * k3.s[4] + k4.s[4], s.s[4]);
    n.s[5] = cfma(sixth_h, k1.s[5] + 2.0 * k2.s[5] + 2.0 * k3.s[5] + k4.s[5], s.s[5]);
    n.s[6] = cfma(sixth_h, k1.s[6] + 2.0 * k2.s[6] + 2.0 * k3.s[6] + k4.s[6], s.s[6]);
    n.s[7] = cfma(sixth_h, k1.s[7] + 2.0 * k2.s[7] + 2.0 * k3.s[7] + k4.s[7], s.s[7]);
    return n;
}

// The dual state of values `v` and tangent (`t1`, `t2`).
fn dual_of(v: State, t1: vec4<f32>, t2: vec4<f32>) -> DState {
    return DState(array<vec2<f32>, 8>(
        vec2<f32>(v.pos.x, t1.x), vec2<f32>(v.pos.y, t1.y), vec2<f32>(v.pos.z, t1.z), vec2<f32>(v.pos.w, t1.w),
        vec2<f32>(v.vel.x, t2.x), vec2<f32>(v.vel.y, t2.y), vec2<f32>(v.vel.z, t2.z), vec2<f32>(v.vel.w, t2.w)));
}

// The tangent of a dual state, as two vec4 (position, velocity components).
fn tangent_of(d: DState) -> array<vec4<f32>, 2> {
    return array<vec4<f32>, 2>(
        vec4<f32>(d.s[0].y, d.s[1].y, d.s[2].y, d.s[3].y),
        vec4<f32>(d.s[4].y, d.s[5].y, d.s[6].y, d.s[7].y));
}

// Benettin at a period end: the tangent renormalised to unit length; `ln |v|` (and one period)
// added to `acc` when the period is recorded.
fn renormalise(s: ptr<function, DState>, acc: ptr<function, vec2<f32>>, period: u32) {
    let t1 = vec4<f32>((*s).s[0].y, (*s).s[1].y, (*s).s[2].y, (*s).s[3].y);
    let t2 = vec4<f32>((*s).s[4].y, (*s).s[5].y, (*s).s[6].y, (*s).s[7].y);
    let norm = sqrt(dot(t1, t1) + dot(t2, t2));
    if (norm > 0.0 && norm < 1e30) {
        let inv_n = 1.0 / norm;
        (*s).s[0].y = (*s).s[0].y * inv_n;
        (*s).s[1].y = (*s).s[1].y * inv_n;
        (*s).s[2].y = (*s).s[2].y * inv_n;
        (*s).s[3].y = (*s).s[3].y * inv_n;
        (*s).s[4].y = (*s).s[4].y * inv_n;
        (*s).s[5].y = (*s).s[5].y * inv_n;
        (*s).s[6].y = (*s).s[6].y * inv_n;
        (*s).s[7].y = (*s).s[7].y * inv_n;
        if (period >= params.record_from) {
            *acc = *acc + vec2<f32>(log(norm), 1.0);
        }
    }
}
