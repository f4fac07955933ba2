//! How big a queue is on a device: lanes in flight (the adapter's kind sets the target, its
//! limits cap it, never the plan's structure), the ring of finished points' slots, and how
//! many dispatches a round issues ([`RoundSizer`]).

use crate::engine::gpu::device::GpuContext;
use crate::engine::gpu::kernel::{FORCING_WIDTH, WORKGROUP};
use crate::engine::gpu::kernel::{LNSUM_BYTES, STATE_BYTES, SUBMISSION_LANE_STEPS};
use crate::engine::metrics::WORDS as METRIC_WORDS;
use crate::plan::Numerics;

/// Lanes in flight on a software adapter, per core: lavapipe runs a workgroup of 64 on one
/// core, and the fewer lanes beyond that, the sooner a lane refills and the shorter the
/// queue's tail. Measured on the 48 x 48 map (2 cores): 128 lanes 29.7 s, 256 34.8 s, 512
/// 36.0 s, all 2304 at once 39.0 s (`docs/performance.md`).
pub const LANES_SOFTWARE_PER_CORE: u32 = 64;

/// Cores a software adapter runs workgroups on.
pub(super) fn cores() -> u32 {
    std::thread::available_parallelism().map_or(1, |n| n.get()) as u32
}

/// Lanes in flight on a software adapter: one workgroup per core.
pub(super) fn software_lanes() -> u32 {
    LANES_SOFTWARE_PER_CORE * cores()
}

/// Live lanes per workgroup for `lanes` lanes in flight. A software adapter runs a
/// workgroup on one core, so fewer lanes than a workgroup per core (a few continuation
/// chains) are spread over all cores; a hardware one takes full workgroups.
pub(super) fn group_lanes(software: bool, lanes: u32) -> u32 {
    match software {
        true => lanes.div_ceil(cores()).clamp(1, WORKGROUP),
        false => WORKGROUP,
    }
}
/// Lanes in flight on a hardware adapter wgpu names but [`KNOWN_SMS`] does not: about a
/// 100-SM part's resident lanes ([`RESIDENT_PER_SM`]).
pub const LANES_DISCRETE: u32 = 1 << 16;
/// Lanes of the queue kernel resident on one NVIDIA SM: at about 94-96 registers a lane
/// (the kernel compiled for sm_90 through ptxas, issue 39), 21 warps' registers fit the SM's
/// 64k, so 10 workgroups of 64 lanes: 640 of its 2048 threads. More lanes than the device
/// holds run as waves, each dispatch's later lanes starting only as earlier ones end.
pub const RESIDENT_PER_SM: u32 = 640;
/// Streaming multiprocessors of the parts known by their adapter name (wgpu reports no
/// count), first match wins: so `H100 PCIe` before `H100` (a GH200 matches `H200`).
pub const KNOWN_SMS: [(&str, u32); 8] = [
    ("H100 PCIe", 114),
    ("H100", 132),
    ("H200", 132),
    ("A100", 108),
    ("L40S", 142),
    ("RTX 4090", 128),
    ("A10", 72),
    ("L4", 58),
];

/// Most lanes in flight anyone may ask for (`ROTORSWEEP_GPU_LANES`, `bench --lanes`).
pub const MAX_LANES: u32 = 1 << 24;

/// The variable that overrides lanes in flight (a count, for `bench --kernel`'s curve and
/// for devices [`KNOWN_SMS`] does not list).
pub const LANES_ENV: &str = "ROTORSWEEP_GPU_LANES";

/// Lanes in flight [`LANES_ENV`] names, `None` where it is unset or empty; anything but a
/// count of 1 ..= 2^24 is an input error.
pub fn lanes_from_env() -> Result<Option<u32>, crate::InputError> {
    match std::env::var(LANES_ENV).ok().as_deref() {
        None | Some("") => Ok(None),
        Some(v) => match v.parse::<u32>() {
            Ok(n) if (1..=MAX_LANES).contains(&n) => Ok(Some(n)),
            _ => Err(crate::InputError::new(format!(
                "{LANES_ENV} = '{v}': allowed a count of lanes 1 ..= {MAX_LANES} (or unset: the \
                 adapter's)"
            ))),
        },
    }
}

/// Lanes in flight on an adapter: one workgroup per core on a software one; on hardware the
/// lanes resident at once ([`RESIDENT_PER_SM`] times the part's SMs from [`KNOWN_SMS`]), or
/// [`LANES_DISCRETE`] for a part not listed.
pub fn adapter_lanes(software: bool, name: &str) -> u32 {
    if software {
        return software_lanes();
    }
    KNOWN_SMS
        .iter()
        .find(|(part, _)| name.contains(part))
        .map_or(LANES_DISCRETE, |(_, sms)| sms * RESIDENT_PER_SM)
}
/// Ring slots per lane in flight, at least: fewer lanes run where the binding cannot hold
/// this many.
pub const RING_PER_LANE_MIN: u32 = 4;
/// Ring slots per lane in flight wanted. A finished point's slot is free again about four
/// rounds later (seen complete, copied, read, the new limit submitted), so a lane whose
/// points take less than a round each needs several rounds' worth or it waits. Measured on
/// lavapipe (2 cores, 128 lanes, 4096 points of 256 periods): 4 slots 11.4 s with the
/// cores 58 % busy, 16 slots 7.7 s, 64 slots 6.6 s; byte-identical summaries.
pub const RING_PER_LANE: u32 = 64;
/// Fresh tiles one queue holds at most ([`super::Queue::run_tiles`], where they may join). More
/// would hold more tiles' runs in host memory while the first one's longest points run.
/// Emulated (`jobs::bench::emulate::tests::overlapping_tiles_remove_all_but_the_last_tiles_tail`:
/// four tiles of 4096 points, Omega the slow axis, 1024 lanes): 126 dispatches joined, 155
/// one at a time at 8192 steps a dispatch; 32 and 41 at the hardware's 32768.
pub const TILES_IN_FLIGHT: usize = 4;
/// Per-lane state bytes as `rk4.wgsl` and `metrics.wgsl` lay them out (state, early exit's
/// reference and span hits and its span's two trend sums; the metrics' ten vec4s).
pub(super) const LANE_STATE_BYTES: u64 = 5 * STATE_BYTES + 10 * 16;
/// Target seconds of one round: the latency of the stop check and of a point's hits.
pub(super) const ROUND_S: f64 = 0.5;
/// Rounds of points the ring must hold. A slot is free again about four rounds after its
/// point ends (above), and its point was claimed a round or more before that; with fewer
/// slots lanes wait for theirs while the dispatches are counted in full, and a round of
/// waiting lanes is quick, so the time rule grew such rounds further. Measured on lavapipe
/// (128 lanes, ring 8192, 65,536 points of 32 periods, 455 dispatches at 99.5 % lane
/// utilisation with a ring of every point): uncapped 699 dispatches at 64.7 %; a cap of
/// 1/4 of the ring 487 at 92.9 %; 1/6, 1/8 and 1/12 455 at 99.5 %; same wall time within
/// noise, byte-identical summaries.
pub(super) const RING_ROUNDS: f64 = 6.0;
/// Words per ring slot in `done`.
pub(super) const DONE_WORDS: u64 = 4;
/// Largest binding the device allows, in bytes.
pub(super) fn max_binding(ctx: &GpuContext) -> u64 {
    ctx.limits
        .max_storage_buffer_binding_size
        .min(ctx.limits.max_buffer_size)
}

/// Texels of the largest forcing texture.
pub(super) fn max_texels(ctx: &GpuContext) -> u64 {
    FORCING_WIDTH as u64 * ctx.limits.max_texture_dimension_2d as u64
}

/// Lanes in flight on this device for a queue of `chains` chains and `points` points
/// of `numerics` (its hits and Lyapunov sums in the ring), and the ring's slots: `target`
/// lanes ([`adapter_lanes`] or an override), capped by the device's limits (workgroups per
/// dispatch, binding sizes) and the chains (a chain is one lane's); the ring must hold
/// [`RING_PER_LANE_MIN`] slots per lane (fewer lanes where it cannot) and holds up to
/// `ring_per_lane` ([`RING_PER_LANE`]) where the binding allows.
pub fn lanes_in_flight(
    ctx: &GpuContext,
    (target, ring_per_lane): (u32, u32),
    (chains, points): (u32, u32),
    numerics: &Numerics,
) -> (u32, u32) {
    let by_dispatch = ctx.limits.max_compute_workgroups_per_dimension as u64 * WORKGROUP as u64;
    let device = (max_binding(ctx), by_dispatch);
    lanes_within(device, (target, ring_per_lane), (chains, points), numerics)
}

/// [`lanes_in_flight`] on a device whose largest binding is `max` bytes and whose dispatch
/// holds `by_dispatch` lanes.
fn lanes_within(
    (max, by_dispatch): (u64, u64),
    (target, ring_per_lane): (u32, u32),
    (chains, points): (u32, u32),
    numerics: &Numerics,
) -> (u32, u32) {
    let by_state = max / LANE_STATE_BYTES;
    let slot_bytes = slot_bytes(numerics);
    let ring_max = (max / slot_bytes).min(max / (DONE_WORDS * 4)).max(1);
    let lanes = (target as u64)
        .min(by_dispatch)
        .min(by_state)
        .min(chains as u64)
        .min((ring_max / RING_PER_LANE_MIN as u64).max(1))
        .max(1);
    let ring = (lanes * ring_per_lane as u64)
        .min(ring_max)
        .min(points as u64);
    (lanes as u32, ring.max(1) as u32)
}

/// Dispatches a round. Sized by time: doubled while a round takes under [`ROUND_S`] / 2,
/// halved over 2 [`ROUND_S`], so the stop flag is seen within seconds on any device. Capped
/// so that the points a round completes fill at most 1 / [`RING_ROUNDS`] of the ring, a cap
/// that falls away once fewer points are left than that: in the queue's tail, with few
/// lanes live, a round holds several dispatches instead of one (each round costs the host a copy and a
/// parse of the done words; a tail dispatch is short).
#[derive(Debug)]
pub(super) struct RoundSizer {
    size: u64,
    /// A submission's worth of dispatches ([`SUBMISSION_LANE_STEPS`]).
    budget: u64,
    ring: u64,
    /// Points a dispatch completes: at first every point running its whole transient, then
    /// the latest round's count where that is higher (early exit, short points).
    per_dispatch: f64,
    whole: f64,
    last: std::time::Instant,
}

impl RoundSizer {
    /// For dispatches of `slots` lane-step slots, a ring of `ring` slots, and a queue of
    /// `points` points of `work` lane-steps in all when none exits early.
    pub(super) fn new(slots: u64, ring: u32, (points, work): (u32, u64)) -> Self {
        let whole = slots as f64 * points as f64 / work.max(1) as f64;
        RoundSizer {
            size: 1,
            budget: (SUBMISSION_LANE_STEPS / slots).max(1),
            ring: ring as u64,
            per_dispatch: whole,
            whole,
            last: std::time::Instant::now(),
        }
    }

    /// Dispatches the next round may issue, with `left` points not yet known complete.
    pub(super) fn size(&self, left: u32) -> u64 {
        let fill = self.ring as f64 / RING_ROUNDS;
        let cap = match left as f64 <= fill {
            true => u64::MAX,
            false => (fill / self.per_dispatch).floor() as u64,
        };
        self.size.min(cap).max(1)
    }

    /// After reading a round of `dispatches` dispatches in which `completed` more points
    /// became known complete.
    pub(super) fn read(&mut self, dispatches: u64, completed: u32) {
        let took = self.last.elapsed().as_secs_f64();
        self.last = std::time::Instant::now();
        if took < ROUND_S / 2.0 {
            self.size = (self.size * 2).min(self.budget);
        } else if took > 2.0 * ROUND_S {
            self.size = (self.size / 2).max(1);
        }
        if dispatches > 0 {
            self.per_dispatch = self.whole.max(completed as f64 / dispatches as f64);
        }
    }
}

/// Bytes of one ring slot: `record` hits and the final state, the metric words, then with
/// `--lyapunov` the sum of ln |v| and the periods it counts (`SLOT_EXTRA` of the stepping
/// shader).
pub(super) fn slot_bytes(numerics: &Numerics) -> u64 {
    let extra = if numerics.lyapunov { LNSUM_BYTES } else { 0 };
    (numerics.record as u64 + 1) * STATE_BYTES + METRIC_WORDS as u64 * 4 + extra
}

/// Lane-step slots of one dispatch of `lanes` lanes, `steps` each.
pub(super) fn per_dispatch_slots(lanes: u32, steps: u32) -> u64 {
    lanes as u64 * steps as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hardware_lanes_are_the_parts_resident_lanes() {
        assert_eq!(adapter_lanes(false, "NVIDIA H100 80GB HBM3"), 84_480);
        assert_eq!(adapter_lanes(false, "NVIDIA H100 PCIe"), 114 * 640);
        assert_eq!(adapter_lanes(false, "NVIDIA H200"), 84_480);
        assert_eq!(adapter_lanes(false, "AMD Radeon Pro W7900"), LANES_DISCRETE);
        assert_eq!(
            adapter_lanes(true, "NVIDIA H100 (a name lavapipe never gives)"),
            software_lanes()
        );
    }

    #[test]
    fn at_the_2_gib_binding_and_record_128_an_h100_keeps_its_lanes_but_few_slots_each() {
        // A discrete GPU's binding cap (2 GiB) and dispatch size, 2^20 points of one start.
        let device = (1u64 << 31, 65_535 * WORKGROUP as u64);
        let numerics = Numerics {
            record: 128,
            ..Numerics::default()
        };
        let points = (1 << 20, 1 << 20);
        let (lanes, ring) = lanes_within(device, (84_480, RING_PER_LANE), points, &numerics);
        assert_eq!(lanes, 84_480, "an H100's resident lanes fit");
        assert_eq!(
            ring as u64,
            (1u64 << 31) / slot_bytes(&numerics),
            "the ring fills the binding"
        );
        assert!(
            ring / lanes < 8,
            "about 6 slots a lane where {RING_PER_LANE} are wanted"
        );
        // The 2^18 lanes launched before are capped by the ring: 4 slots each.
        let (capped, _) = lanes_within(device, (1 << 18, RING_PER_LANE), points, &numerics);
        assert_eq!(capped as u64, (1u64 << 31) / slot_bytes(&numerics) / 4);
    }

    #[test]
    fn a_round_in_the_tail_holds_several_dispatches() {
        // 128 lanes of 8192 steps, a ring of every one of 65,536 points, 1000 points
        // completing a dispatch: 1/6 of the ring is 10 dispatches' worth.
        let slots = 128 * 8192;
        let (points, ring) = (65_536u32, 65_536u32);
        let work = slots * points as u64 / 1000;
        let mut sizer = RoundSizer::new(slots, ring, (points, work));
        for _ in 0..6 {
            sizer.read(1, 0); // quick rounds: the size doubles to 64
        }
        assert_eq!(sizer.size(points), 10, "capped by the ring");
        assert_eq!(sizer.size(20_000), 10, "more left than 1/6 of the ring");
        assert_eq!(
            sizer.size(5_000),
            64,
            "fewer left: only time caps the round"
        );
    }
}
