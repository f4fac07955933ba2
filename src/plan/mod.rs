//! A scan plan: which parameter points, from which initial states, with which numerics.
//!
//! Points form a grid of 0 to 3 axes over any of the twelve parameters, the rest fixed. The
//! point index runs with the **first axis fastest**: `index = i0 + n0 (i1 + n1 i2)`.
//!
//! Each point runs from one or more starts ([`starts`]: initial-state axes and `--starts`).
//! The engines integrate **runs**: one start of one point, in one direction for
//! `--continuation both`. Runs form chains (state carried from position to position), and the
//! run index is `chain * chain_len + position`, where chain `c` is start `c % S` of grid chain
//! `c / S` (S starts a point). A grid chain is one point when starting fresh, else all points
//! along the first axis for fixed values of the others: `n0` positions forward, and for
//! `both` `n0` more backward (position `n0 + j` is axis index `n0 - 1 - j`). So a chain is a
//! contiguous run range and all starts of a point are S consecutive chains: tiles and shards
//! cut on S-chain boundaries by arithmetic, and a tile holds every start of its points. With
//! one start and one direction, run index = point index.

pub mod axes;
pub mod coverage;
pub mod errors;
pub mod layout;
pub mod numerics;
pub mod points;
pub mod request;
pub mod starts;

pub use crate::model::STATE_NAMES;
pub use axes::{
    check_initial, parse_initial, parse_pair, parse_set, parse_sets, snap_decimal, Axis, Scale,
};
pub use coverage::Coverage;
pub use errors::{
    Limit, PlanError, MAX_AXES, MAX_PERIODS, MAX_POINTS, MAX_RECORD, MAX_STEPS_PER_PERIOD,
};
pub use layout::{Plan, RunPoint, StartMode, Tile};
pub use numerics::{default_chaos_threshold, Numerics, DEFAULT_TOL, EARLY_EXIT_MAX_PERIOD};
pub use points::{PointSet, Sample, SampleMethod, SampleRange};
pub use request::{PlanRequest, DEFAULT_SWEEP};
pub use starts::{StartRange, Starts};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Params, DEFAULT_INITIAL, PARAM_NAMES};

    #[test]
    fn axis_parse() {
        let a: Axis = "omega=0.05:5:200".parse().unwrap();
        assert_eq!(a, Axis::linear("omega", 0.05, 5.0, 200));
        assert_eq!(a.value(0), 0.05);
        assert_eq!(a.value(199), 5.0);
        assert!("omega=0:1".parse::<Axis>().is_err());
        assert!("omega0:1:3".parse::<Axis>().is_err());
        assert!(matches!(
            "omega=0:1:0".parse::<Axis>(),
            Err(PlanError::AxisCount(_))
        ));
        assert!(matches!(
            "bogus=0:1:3".parse::<Axis>(),
            Err(PlanError::AxisName(_))
        ));
        assert!(matches!(
            "k=a:1:3".parse::<Axis>(),
            Err(PlanError::AxisNumber { .. })
        ));
        let one: Axis = "k=2.5:9:1".parse().unwrap();
        assert_eq!(one.value(0), 2.5);
    }

    #[test]
    fn log_list_and_exact_axes() {
        // Values print as the decimals they are meant to be.
        let a: Axis = "mu=0:0.4:401".parse().unwrap();
        assert_eq!(a.value(60).to_string(), "0.06");
        let a: Axis = "k=0:5:501".parse().unwrap();
        let shown: Vec<String> = (0..501).map(|i| a.value(i).to_string()).collect();
        assert!(shown.iter().all(|v| v.len() <= 4), "{shown:?}");
        let a: Axis = "omega=0:1:4".parse().unwrap();
        // No short decimal: kept as computed.
        assert_eq!(a.value(1), 1.0 / 3.0);
        // Log: geometric, ends exact, round trip through Display.
        let l: Axis = "omega=0.1:10:5:log".parse().unwrap();
        let v: Vec<f64> = (0..5).map(|i| l.value(i)).collect();
        assert_eq!((v[0], v[2], v[4]), (0.1, 1.0, 10.0));
        for (i, x) in v.iter().enumerate() {
            let want = 10f64.powf(i as f64 / 2.0 - 1.0);
            assert!(
                (x - want).abs() <= 4.0 * f64::EPSILON * want,
                "{x} vs {want}"
            );
        }
        assert_eq!(l.to_string().parse::<Axis>().unwrap(), l);
        assert!(matches!(
            "omega=0:10:5:log".parse::<Axis>(),
            Err(PlanError::AxisLog(_))
        ));
        assert!(matches!(
            "omega=1:10:5:lin".parse::<Axis>(),
            Err(PlanError::AxisSyntax(_))
        ));
        // Lists: any order, extent over all values, round trip.
        let list: Axis = "k=2,0.5,4".parse().unwrap();
        assert_eq!(
            (list.count, list.value(1), list.extent()),
            (3, 0.5, (0.5, 4.0))
        );
        assert_eq!(list.to_string(), "k=2,0.5,4");
        assert_eq!(list.to_string().parse::<Axis>().unwrap(), list);
        assert_eq!(list.subsample(2).values, [2.0, 4.0]);
        assert!(matches!(
            "k=1,x".parse::<Axis>(),
            Err(PlanError::AxisNumber { .. })
        ));
        // A list value outside a parameter's range is caught like an end.
        let mut plan = Plan::new(vec!["omega=1,-2,3".parse().unwrap()]);
        assert!(matches!(plan.validate(), Err(PlanError::AxisParam { .. })));
        plan.axes = vec!["omega=1,2,3".parse().unwrap()];
        plan.validate().unwrap();
    }

    #[test]
    fn index_is_first_axis_fastest() {
        let plan = Plan::new(vec![
            "omega=1:2:3".parse().unwrap(),
            "k=0:1:2".parse().unwrap(),
        ]);
        assert_eq!(plan.n_points(), 6);
        assert_eq!(plan.coords(4)[..3], [1, 1, 0]);
        let p = plan.point_params(4);
        assert_eq!((p.omega, p.k), (1.5, 1.0));
        assert_eq!(p.mu, Params::SEED.mu);
    }

    #[test]
    fn chains_are_contiguous_first_axis_runs() {
        let mut plan = Plan::new(vec![
            "k=0:5:4".parse().unwrap(),
            "mu=0:0.4:3".parse().unwrap(),
        ]);
        assert_eq!(plan.chains(0..12).count(), 12);
        plan.start = StartMode::Continuation;
        let c: Vec<_> = plan.chains(0..12).collect();
        assert_eq!(c, vec![0..4, 4..8, 8..12]);
        assert_eq!(plan.chains(4..8).collect::<Vec<_>>(), vec![4..8]);
    }

    #[test]
    fn runs_map_to_points_starts_and_directions() {
        let mut plan = Plan::new(vec![
            "k=0:5:3".parse().unwrap(),
            "mu=0:0.4:2".parse().unwrap(),
        ]);
        plan.state_axes = vec!["xj0=-0.5:0.5:2".parse().unwrap()];
        plan.start = StartMode::Both;
        assert_eq!(
            (plan.n_starts(), plan.chain_len(), plan.n_chains()),
            (2, 6, 4)
        );
        assert_eq!((plan.n_runs(), plan.n_rows()), (24, 12));
        // Chain 3 = start 1 of grid chain 1 (mu = 0.4); position 4 = backward at k index 1.
        let rp = plan.run_point(plan.run_of(3, 4));
        assert_eq!((rp.point, rp.start, rp.backward), (4, 1, true));
        assert_eq!(plan.run_point(plan.run_of(3, 2)).point, 5);
        assert_eq!(plan.run_point(plan.run_of(3, 3)).point, 5);
        assert_eq!(plan.chain_initial(3)[2], 0.5);
        assert_eq!(plan.chain_initial(2)[2], -0.5);
        // A tile of one grid chain groups each point's two starts, forward then backward.
        let tile = plan.whole_chains(2..4);
        let groups = plan.tile_groups(&tile);
        assert_eq!(groups.len(), 6);
        assert_eq!(groups[0].1, vec![0, 6]);
        assert_eq!((groups[4].0.point, groups[4].0.backward), (4, true));
        plan.validate().unwrap();
        plan.state_axes = vec!["xj0=-1.5:0.5:2".parse().unwrap()];
        let e = plan.validate().unwrap_err().to_string();
        assert!(
            e.contains("--axis xj0") && e.contains("magnet poles"),
            "{e}"
        );
        plan.state_axes.clear();
        plan.axes = vec!["xj0=0:0.1:2".parse().unwrap()];
        assert!(matches!(plan.validate(), Err(PlanError::AxisName(_))));
    }

    #[test]
    fn validation_errors_name_the_field() {
        let mut plan = Plan::new(vec!["clearance=0.2:1.0:3".parse().unwrap()]);
        let e = plan.validate().unwrap_err().to_string();
        assert!(e.contains("clearance") && e.contains("< 1"), "{e}");
        plan.axes = vec!["omega=0:1:3".parse().unwrap()];
        assert!(plan
            .validate()
            .unwrap_err()
            .to_string()
            .contains("omega > 0"));
        plan.axes = PARAM_NAMES[..9]
            .iter()
            .map(|n| format!("{n}=1:2:2").parse().unwrap())
            .collect();
        assert_eq!(plan.validate(), Err(PlanError::TooManyAxes(9)));
        plan.axes = vec!["k=0:1:2".parse().unwrap(), "k=0:1:2".parse().unwrap()];
        assert!(matches!(plan.validate(), Err(PlanError::DuplicateAxis(_))));
        plan.axes = vec!["k=0:1:2000".parse().unwrap(); 1];
        plan.axes.push("mu=0:1:2000".parse().unwrap());
        plan.axes.push("omega=1:2:2000".parse().unwrap());
        assert!(matches!(plan.validate(), Err(PlanError::TooLarge(_))));
        plan.axes = vec!["k=0:1:2".parse().unwrap()];
        plan.numerics.max_period = plan.numerics.record;
        assert!(plan
            .validate()
            .unwrap_err()
            .to_string()
            .contains("--max-period"));
    }

    #[test]
    fn set_and_initial_parse() {
        assert_eq!(parse_set("mu=0.3").unwrap(), (1, 0.3));
        assert!(parse_set("p=1").unwrap_err().to_string().contains("p > 1"));
        assert!(parse_set("mu").is_err());
        assert!(parse_set("mu=x").is_err());
        assert_eq!(
            parse_initial("0,0,0.01,0,0,0,0,0").unwrap(),
            DEFAULT_INITIAL
        );
        assert!(parse_initial("0,0,0").is_err());
    }
}
