//! Every shader parses and validates with naga (no GPU needed), and the buffer structs of the
//! Rust side have the sizes and field offsets the WGSL declares.

use std::mem::{offset_of, size_of};

use rotorsweep::engine::gpu::{
    DispatchParams, Job, Lane, FORCING_WIDTH, MONODROMY_SHADER_SOURCE, QUEUE_SHADER_SOURCE,
    QUEUE_TANGENT_SHADER_SOURCE, SHADER_SOURCE, TANGENT_SHADER_SOURCE,
};
use rotorsweep::model::Coeffs;

fn parse_and_validate(name: &str, src: &str) -> naga::Module {
    let module = naga::front::wgsl::parse_str(src)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(src)));
    module
}

/// (size, [(member, offset)]) of a WGSL struct.
fn wgsl_struct(module: &naga::Module, name: &str) -> (u32, Vec<(String, u32)>) {
    for (_, ty) in module.types.iter() {
        if ty.name.as_deref() == Some(name) {
            if let naga::TypeInner::Struct { members, span } = &ty.inner {
                let m = members
                    .iter()
                    .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
                    .collect();
                return (*span, m);
            }
        }
    }
    panic!("struct {name} not found in the shader");
}

#[test]
fn every_shader_validates() {
    // Each source as the engine compiles it, with the entry point it runs.
    let sources = [
        ("model source", include_str!("../shaders/model.wgsl"), None),
        ("engine source", SHADER_SOURCE, None),
        ("tangent source", TANGENT_SHADER_SOURCE, None),
        ("queue source", QUEUE_SHADER_SOURCE, Some("rk4_queue")),
        (
            "queue tangent source",
            QUEUE_TANGENT_SHADER_SOURCE,
            Some("rk4_queue"),
        ),
        (
            "monodromy source",
            MONODROMY_SHADER_SOURCE,
            Some("monodromy"),
        ),
    ];
    for (name, src, entry) in sources {
        let m = parse_and_validate(name, src);
        if let Some(e) = entry {
            assert!(m.entry_points.iter().any(|p| p.name == e), "{name}: no {e}");
        }
    }
    // And every file in shaders/ is part of one of them: none is left unchecked.
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/shaders");
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "wgsl") {
            let src = std::fs::read_to_string(&path).unwrap();
            assert!(
                sources.iter().any(|(_, s, _)| s.contains(src.as_str())),
                "{} is in no compiled source",
                path.display()
            );
            n += 1;
        }
    }
    assert!(n >= 6, "found only {n} shaders");
}

/// The value of the WGSL `const` `name` (a u32 literal).
fn wgsl_u32_const(module: &naga::Module, name: &str) -> u32 {
    let (_, c) = module
        .constants
        .iter()
        .find(|(_, c)| c.name.as_deref() == Some(name))
        .unwrap_or_else(|| panic!("const {name} not found in the shader"));
    match module.global_expressions[c.init] {
        naga::Expression::Literal(naga::Literal::U32(v)) => v,
        ref e => panic!("const {name} is {e:?}, not a u32 literal"),
    }
}

#[test]
fn forcing_texture_rows_match_wgsl() {
    // The host lays the tables out FORCING_WIDTH texels to a row; the shader splits a
    // texel index with a mask and a shift, so the width must be 2^shift on both sides.
    let m = parse_and_validate("queue source", QUEUE_SHADER_SOURCE);
    assert_eq!(wgsl_u32_const(&m, "FORCING_WIDTH"), FORCING_WIDTH);
    assert_eq!(1 << wgsl_u32_const(&m, "FORCING_SHIFT"), FORCING_WIDTH);
}

#[test]
fn queue_job_layout_matches_wgsl() {
    let m = parse_and_validate("queue source", QUEUE_SHADER_SOURCE);
    let (size, members) = wgsl_struct(&m, "Job");
    assert_eq!(size as usize, size_of::<Job>());
    let rust = [
        ("lane", offset_of!(Job, lane)),
        ("start", offset_of!(Job, start)),
    ];
    assert_eq!(members.len(), rust.len());
    for ((wn, wo), (rn, ro)) in members.iter().zip(rust) {
        assert_eq!((wn.as_str(), *wo as usize), (rn, ro), "Job member");
    }
}

#[test]
fn struct_layouts_match_wgsl() {
    let m = parse_and_validate("engine source", SHADER_SOURCE);

    let (size, members) = wgsl_struct(&m, "Coeffs");
    assert_eq!(size as usize, size_of::<Coeffs<f32>>());
    let rust = [
        ("two_zeta_r", offset_of!(Coeffs<f32>, two_zeta_r)),
        ("r2", offset_of!(Coeffs<f32>, r2)),
        ("r2_over_gamma", offset_of!(Coeffs<f32>, r2_over_gamma)),
        ("r2_w", offset_of!(Coeffs<f32>, r2_w)),
        ("u_omega2", offset_of!(Coeffs<f32>, u_omega2)),
        ("c_mag", offset_of!(Coeffs<f32>, c_mag)),
        ("p", offset_of!(Coeffs<f32>, p)),
        ("d", offset_of!(Coeffs<f32>, d)),
        ("alpha", offset_of!(Coeffs<f32>, alpha)),
        ("k", offset_of!(Coeffs<f32>, k)),
        ("mu_k", offset_of!(Coeffs<f32>, mu_k)),
        ("clearance", offset_of!(Coeffs<f32>, clearance)),
    ];
    assert_eq!(members.len(), rust.len());
    for ((wn, wo), (rn, ro)) in members.iter().zip(rust) {
        assert_eq!((wn.as_str(), *wo as usize), (rn, ro), "Coeffs member");
    }

    let (size, members) = wgsl_struct(&m, "Lane");
    assert_eq!(size as usize, size_of::<Lane>());
    let rust = [
        ("c", offset_of!(Lane, c)),
        ("h", offset_of!(Lane, h)),
        ("n", offset_of!(Lane, n)),
        ("table", offset_of!(Lane, table)),
        ("sixth_h", offset_of!(Lane, sixth_h)),
    ];
    for ((wn, wo), (rn, ro)) in members.iter().zip(rust) {
        assert_eq!((wn.as_str(), *wo as usize), (rn, ro), "Lane member");
    }

    let (size, members) = wgsl_struct(&m, "DispatchParams");
    assert_eq!(size as usize, size_of::<DispatchParams>());
    let rust = [
        ("lanes", offset_of!(DispatchParams, lanes)),
        ("steps", offset_of!(DispatchParams, steps)),
        ("period_end", offset_of!(DispatchParams, period_end)),
        ("record_from", offset_of!(DispatchParams, record_from)),
        ("hit_cap", offset_of!(DispatchParams, hit_cap)),
        ("settle_eps", offset_of!(DispatchParams, settle_eps)),
        (
            "settle_max_period",
            offset_of!(DispatchParams, settle_max_period),
        ),
        ("settle_band", offset_of!(DispatchParams, settle_band)),
        ("points", offset_of!(DispatchParams, points)),
        ("done_cap", offset_of!(DispatchParams, done_cap)),
        ("chain_len", offset_of!(DispatchParams, chain_len)),
        ("group_lanes", offset_of!(DispatchParams, group_lanes)),
        ("half", offset_of!(DispatchParams, half)),
        ("_pad1", offset_of!(DispatchParams, _pad)),
        ("_pad2", offset_of!(DispatchParams, _pad) + 4),
        ("_pad3", offset_of!(DispatchParams, _pad) + 8),
    ];
    assert_eq!(members.len(), rust.len());
    for ((wn, wo), (rn, ro)) in members.iter().zip(rust) {
        assert_eq!(
            (wn.as_str(), *wo as usize),
            (rn, ro),
            "DispatchParams member"
        );
    }
}
