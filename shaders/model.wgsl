// The rotor model's right-hand side, f32.
//
// Rust twin: `src/model.rs` (`Coeffs`, `magnet_pair`, `magnet_force`, `rhs`, `is_diverged`). Keep the
// operations and their order identical to the Rust code: the CPU f32 engine (`cpu-f32`) is
// checked against this shader to ~1e-5 (`tests/gpu/`). The dual-number form of `rhs` for
// `--lyapunov` is `drhs` in `tangent.wgsl`; change both together. Signs are MODEL.md's: keep the
// `+ alpha` coupling and the friction direction as written. Each `fma()` is the Rust twin's
// `Real::mul_add`, in the same places: WGSL does not promise that `fma` is fused, but on a
// GPU it is, and on lavapipe it is the processor's FMA, as on the CPU.
//
// This file has no entry point: it is prepended to `rk4.wgsl` (and validated alone too).

// Derived parameters of one point. Rust twin: `model::Coeffs<f32>` (field for field).
struct Coeffs {
    two_zeta_r: f32,
    r2: f32,
    r2_over_gamma: f32,
    r2_w: f32,
    u_omega2: f32,
    c_mag: f32,
    p: f32,
    d: f32,
    alpha: f32,
    k: f32,
    mu_k: f32,
    clearance: f32,
}

// State split as positions (xD, yD, xJ, yJ) and velocities (xD', yD', xJ', yJ').
struct State {
    pos: vec4<f32>,
    vel: vec4<f32>,
}

// (F+, F-) of one magnet pair; MODEL.md's FX+/FX- with x = displacement, v = velocity.
fn magnet_pair(c: Coeffs, x: f32, v: f32) -> vec2<f32> {
    let ctrl = fma(c.p, x, c.d * v);
    let num_p = 1.0 - ctrl;
    let num_m = 1.0 + ctrl;
    let den_p = 1.0 - x;
    let den_m = 1.0 + x;
    // One shared reciprocal instead of two divisions, as in the Rust twin.
    let inv = 1.0 / (den_p * den_m);
    let qp = num_p * den_m * inv;
    let qm = num_m * den_p * inv;
    return vec2<f32>(c.c_mag * qp * qp, c.c_mag * qm * qm);
}

// The magnetic bearing force (FX, FY) with the X/Y coupling: the twin of `model::magnet_force`.
fn magnet_force(c: Coeffs, xj: f32, yj: f32, vxj: f32, vyj: f32) -> vec2<f32> {
    let fxpm = magnet_pair(c, xj, vxj);
    let fypm = magnet_pair(c, yj, vyj);
    let fx = fma(c.alpha * xj, fypm.x + fypm.y, fxpm.x - fxpm.y);
    let fy = fma(c.alpha * yj, fxpm.x + fxpm.y, fypm.x - fypm.y);
    return vec2<f32>(fx, fy);
}

// s' = f(s) at forcing phase cs = (cos, sin) of Omega tau.
fn rhs(c: Coeffs, cs: vec2<f32>, s: State) -> State {
    let xd = s.pos.x;
    let yd = s.pos.y;
    let xj = s.pos.z;
    let yj = s.pos.w;
    let vxd = s.vel.x;
    let vyd = s.vel.y;
    let vxj = s.vel.z;
    let vyj = s.vel.w;

    let fxy = magnet_force(c, xj, yj, vxj, vyj);
    let fx = fxy.x;
    let fy = fxy.y;

    // Auxiliary bearing contact; direction cosines from x/rho, y/rho (never atan(y/x)).
    // Branch-free as the Rust twin's `contact`: penetration clamped at zero, rho kept off
    // zero. The twin skips it where every lane is out of contact (the forces are zero
    // either way); here it always runs: on lavapipe that branch was no faster and changed
    // the bits (docs/performance.md, "Skipping the contact").
    let rho = sqrt(fma(xj, xj, yj * yj));
    let pen = max(rho - c.clearance, 0.0);
    let inv_rho = 1.0 / max(rho, 1e-30);
    let cos_psi = xj * inv_rho;
    let sin_psi = yj * inv_rho;
    let fn_ = c.k * pen;
    let ft = c.mu_k * pen;
    let fax = fma(ft, sin_psi, -(fn_ * cos_psi));
    let fay = fma(-fn_, sin_psi, -(ft * cos_psi));

    let dx = xd - xj;
    let dy = yd - yj;
    let damp_x = fma(-c.two_zeta_r, vxd, -(c.r2 * dx));
    let damp_y = fma(-c.two_zeta_r, vyd, -(c.r2 * dy)) - c.r2_w;
    let axd = fma(c.u_omega2, cs.x, damp_x);
    let ayd = fma(c.u_omega2, cs.y, damp_y);
    let axj = fma(c.r2_over_gamma, dx, fx + fax);
    let ayj = fma(c.r2_over_gamma, dy, fy + fay) - c.r2_w;

    return State(vec4<f32>(vxd, vyd, vxj, vyj), vec4<f32>(axd, ayd, axj, ayj));
}

// Journal at a magnet pole, or a non-finite state (MODEL.md, "Validity and failure"),
// tested on the bits, not with float comparisons, which a Vulkan compiler may fold by
// assuming no NaN or Inf: |xJ| >= 1 (or NaN) is a magnitude of 1.0's bits or more, and a
// non-finite value has every exponent bit set. The same answer as the Rust twin's for every
// f32, denormals included.
fn is_diverged(s: State) -> bool {
    let j = bitcast<vec2<u32>>(s.pos.zw) & vec2<u32>(0x7fffffffu);
    let at_pole = any(j >= vec2<u32>(0x3f800000u));
    let e = vec4<u32>(0x7f800000u);
    let finite = all((bitcast<vec4<u32>>(s.pos) & e) != e) && all((bitcast<vec4<u32>>(s.vel) & e) != e);
    return at_pole || !finite;
}
