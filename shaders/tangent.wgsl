// Lockstep RK4 of the state and its tangent vector (variational equations), f32, with
// Benettin renormalisation at every period end: the GPU half of `--lyapunov`.
//
// Rust twin: `src/integrate/tangent.rs` (`Dual`, `Benettin`) applied to `src/model.rs::rhs`
// as `engine::cpu::run_point_tangent` does. A dual number is a vec2: x = value, y = derivative
// along the tangent. `drhs` is `rhs` of model.wgsl evaluated on duals, operation for
// operation; `max` takes the derivative of the branch it takes, as `Dual::max` does.
//
// Uses the bindings and `Lane`/`DispatchParams` of rk4.wgsl (this file is appended to
// model.wgsl + rk4.wgsl), plus the tangent vectors and the per-lane sum of ln |v|.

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

// The state as duals: component i is (value, tangent).
struct DState {
    s: array<vec2<f32>, 8>,
}

fn dmagnet(c: Coeffs, x: vec2<f32>, v: vec2<f32>) -> array<vec2<f32>, 2> {
    let one = vec2<f32>(1.0, 0.0);
    let ctrl = cmul(c.p, x) + cmul(c.d, v);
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
    let fx = fxpm[0] - fxpm[1] + dmul(cmul(c.alpha, xj), fypm[0] + fypm[1]);
    let fy = fypm[0] - fypm[1] + dmul(cmul(c.alpha, yj), fxpm[0] + fxpm[1]);

    let rho = dsqrt(dmul(xj, xj) + dmul(yj, yj));
    let pen = dmax(rho - vec2<f32>(c.clearance, 0.0), vec2<f32>(0.0, 0.0));
    let inv_rho = ddiv(vec2<f32>(1.0, 0.0), dmax(rho, vec2<f32>(1e-30, 0.0)));
    let cos_psi = dmul(xj, inv_rho);
    let sin_psi = dmul(yj, inv_rho);
    let fn_ = cmul(c.k, pen);
    let ft = cmul(c.mu_k, pen);
    let fax = dmul(-fn_, cos_psi) + dmul(ft, sin_psi);
    let fay = dmul(-fn_, sin_psi) - dmul(ft, cos_psi);

    let dx = xd - xj;
    let dy = yd - yj;
    let axd = cmul(-c.two_zeta_r, vxd) - cmul(c.r2, dx) + vec2<f32>(c.u_omega2 * cs.x, 0.0);
    let ayd = cmul(-c.two_zeta_r, vyd) - cmul(c.r2, dy) - vec2<f32>(c.r2_w, 0.0) + vec2<f32>(c.u_omega2 * cs.y, 0.0);
    let axj = fx + fax + cmul(c.r2_over_gamma, dx);
    let ayj = fy + fay + cmul(c.r2_over_gamma, dy) - vec2<f32>(c.r2_w, 0.0);

    return DState(array<vec2<f32>, 8>(vxd, vyd, vxj, vyj, axd, ayd, axj, ayj));
}

// Unrolled on purpose: Mesa's software drivers count every loop iteration against one
// 65535 cap per invocation, so the kernel keeps a single loop (over steps).
fn daxpy(a: f32, x: DState, y: DState) -> DState {
    return DState(array<vec2<f32>, 8>(
        y.s[0] + a * x.s[0], y.s[1] + a * x.s[1], y.s[2] + a * x.s[2], y.s[3] + a * x.s[3],
        y.s[4] + a * x.s[4], y.s[5] + a * x.s[5], y.s[6] + a * x.s[6], y.s[7] + a * x.s[7]));
}

@compute @workgroup_size(64)
fn rk4_tangent(@builtin(global_invocation_id) gid: vec3<u32>) {
    let lane = gid.x;
    if (lane >= params.lanes || status[lane] != 0u) {
        return;
    }
    var clk = clock[lane];
    if (clk.y >= params.period_end) {
        return;
    }
    let ln = lanes[lane];
    let c = ln.c;
    let h = ln.h;
    let half_h = h / 2.0;
    let sixth_h = h / 6.0;
    let p0 = state[2u * lane];
    let v0 = state[2u * lane + 1u];
    let tp = tangent[2u * lane];
    let tv = tangent[2u * lane + 1u];
    var s = DState(array<vec2<f32>, 8>(
        vec2<f32>(p0.x, tp.x), vec2<f32>(p0.y, tp.y), vec2<f32>(p0.z, tp.z), vec2<f32>(p0.w, tp.w),
        vec2<f32>(v0.x, tv.x), vec2<f32>(v0.y, tv.y), vec2<f32>(v0.z, tv.z), vec2<f32>(v0.w, tv.w)));
    var acc = lnsum[lane];
    var j = clk.x;
    var period = clk.y;
    var st = 0u;

    // One loop only (see daxpy): the 8-component operations inside are unrolled by hand.
    for (var i = 0u; i < params.steps; i = i + 1u) {
        let m = ln.table + 2u * j;
        let k1 = drhs(c, forcing[m], s);
        let k2 = drhs(c, forcing[m + 1u], daxpy(half_h, k1, s));
        let k3 = drhs(c, forcing[m + 1u], daxpy(half_h, k2, s));
        let k4 = drhs(c, forcing[m + 2u], daxpy(h, k3, s));
        var n: DState;
        n.s[0] = s.s[0] + sixth_h * (k1.s[0] + 2.0 * k2.s[0] + 2.0 * k3.s[0] + k4.s[0]);
        n.s[1] = s.s[1] + sixth_h * (k1.s[1] + 2.0 * k2.s[1] + 2.0 * k3.s[1] + k4.s[1]);
        n.s[2] = s.s[2] + sixth_h * (k1.s[2] + 2.0 * k2.s[2] + 2.0 * k3.s[2] + k4.s[2]);
        n.s[3] = s.s[3] + sixth_h * (k1.s[3] + 2.0 * k2.s[3] + 2.0 * k3.s[3] + k4.s[3]);
        n.s[4] = s.s[4] + sixth_h * (k1.s[4] + 2.0 * k2.s[4] + 2.0 * k3.s[4] + k4.s[4]);
        n.s[5] = s.s[5] + sixth_h * (k1.s[5] + 2.0 * k2.s[5] + 2.0 * k3.s[5] + k4.s[5]);
        n.s[6] = s.s[6] + sixth_h * (k1.s[6] + 2.0 * k2.s[6] + 2.0 * k3.s[6] + k4.s[6]);
        n.s[7] = s.s[7] + sixth_h * (k1.s[7] + 2.0 * k2.s[7] + 2.0 * k3.s[7] + k4.s[7]);
        s = n;
        let pos = vec4<f32>(s.s[0].x, s.s[1].x, s.s[2].x, s.s[3].x);
        let vel = vec4<f32>(s.s[4].x, s.s[5].x, s.s[6].x, s.s[7].x);
        if (is_diverged(State(pos, vel))) {
            st = period + 1u;
            break;
        }
        j = j + 1u;
        if (j == ln.n) {
            // Benettin: renormalise the tangent, accumulate ln |v| over recorded periods.
            let t1 = vec4<f32>(s.s[0].y, s.s[1].y, s.s[2].y, s.s[3].y);
            let t2 = vec4<f32>(s.s[4].y, s.s[5].y, s.s[6].y, s.s[7].y);
            let norm = sqrt(dot(t1, t1) + dot(t2, t2));
            if (norm > 0.0 && norm < 1e30) {
                let inv_n = 1.0 / norm;
                s.s[0].y = s.s[0].y * inv_n;
                s.s[1].y = s.s[1].y * inv_n;
                s.s[2].y = s.s[2].y * inv_n;
                s.s[3].y = s.s[3].y * inv_n;
                s.s[4].y = s.s[4].y * inv_n;
                s.s[5].y = s.s[5].y * inv_n;
                s.s[6].y = s.s[6].y * inv_n;
                s.s[7].y = s.s[7].y * inv_n;
                if (period >= params.record_from) {
                    acc = acc + vec2<f32>(log(norm), 1.0);
                }
            }
            if (period >= params.record_from) {
                let slot = period - params.hit_base;
                if (slot < params.hit_slots) {
                    let stride = params.lanes;
                    let base = slot * 8u * stride + lane;
                    hits[base] = s.s[0].x;
                    hits[base + stride] = s.s[1].x;
                    hits[base + 2u * stride] = s.s[2].x;
                    hits[base + 3u * stride] = s.s[3].x;
                    hits[base + 4u * stride] = s.s[4].x;
                    hits[base + 5u * stride] = s.s[5].x;
                    hits[base + 6u * stride] = s.s[6].x;
                    hits[base + 7u * stride] = s.s[7].x;
                }
            }
            j = 0u;
            period = period + 1u;
            if (period >= params.period_end) {
                break;
            }
        }
    }
    state[2u * lane] = vec4<f32>(s.s[0].x, s.s[1].x, s.s[2].x, s.s[3].x);
    state[2u * lane + 1u] = vec4<f32>(s.s[4].x, s.s[5].x, s.s[6].x, s.s[7].x);
    tangent[2u * lane] = vec4<f32>(s.s[0].y, s.s[1].y, s.s[2].y, s.s[3].y);
    tangent[2u * lane + 1u] = vec4<f32>(s.s[4].y, s.s[5].y, s.s[6].y, s.s[7].y);
    lnsum[lane] = acc;
    clock[lane] = vec2<u32>(j, period);
    if (st != 0u) {
        status[lane] = st;
    }
}
