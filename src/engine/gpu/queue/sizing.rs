//! How big a queue is on a device: lanes in flight (the adapter's kind sets the target, its
//! limits cap it, never the plan's structure), what the lists its points append to hold
//! ([`Lists`]), and how many dispatches a round issues ([`RoundSizer`]).

use crate::engine::gpu::device::GpuContext;
use crate::engine::gpu::kernel::{FORCING_WIDTH, WORKGROUP};
use crate::engine::gpu::kernel::{LNSUM_BYTES, STATE_BYTES, SUBMISSION_LANE_STEPS};
use crate::engine::metrics::WORDS as METRIC_WORDS;
use crate::model::DIM;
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
/// Hits one half of the hit list holds per lane in flight, where the binding allows: a lane
/// appends at most one a period, so this is at least one hardware dispatch's worth
/// ([`crate::engine::gpu::kernel::HARDWARE_STEPS_PER_DISPATCH`]) for N >= 32. A lane that
/// finds the list full pauses until the next round, so this sets how often that happens, not
/// whether the run is right (the tests run with one entry a lane).
pub const HITS_PER_LANE: u32 = 1024;
/// Completion records one half of the list holds per lane in flight, where the binding
/// allows: a lane completes many points a round only where they are short (early exit,
/// divergence), and the round sizer cuts such rounds short instead.
pub const DONE_PER_LANE: u32 = 64;
/// Most bytes of one half of both lists (hits and completion records, floats and words): the
/// host copies only the used part, but maps a staging buffer of this size per half.
pub const HALF_BYTES_MAX: u64 = 512 << 20;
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
/// Share of a list a round's dispatches are expected to fill (from the last round's rates):
/// room for a round faster than the last before lanes pause.
pub(super) const LIST_FILL: f64 = 0.5;
/// Words of `queue` at a lane's start: its chain, position, point state, continues, and
/// pending hit (`shaders/queue.wgsl`).
pub(super) const QUEUE_LANE_WORDS: u64 = 5;
/// Bytes of a hit in the lists: its state (floats), and its job and recorded period (words).
pub const HIT_BYTES: u64 = STATE_BYTES + 8;
/// Words of a completion record in `done`: job, 1 + diverged period, 1 + settled period.
pub const DONE_WORDS: u64 = 3;

/// What one half of each list holds: hits and completion records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lists {
    pub hits: u32,
    pub done: u32,
}

impl Lists {
    /// Bytes of one half in the float buffer (`hits`) and in the word buffer (`done`).
    pub(super) fn half_bytes(&self, numerics: &Numerics) -> (u64, u64) {
        let (h, d) = (self.hits as u64, self.done as u64);
        let floats = h * STATE_BYTES + d * record_floats(numerics) as u64 * 4;
        (floats, h * 8 + d * DONE_WORDS * 4)
    }
}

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

/// Lanes in flight on this device for a queue of `chains` chains and `points` points of
/// `numerics`, and what its lists hold ([`lanes_within`]).
pub fn lanes_in_flight(
    ctx: &GpuContext,
    (target, per_lane): (u32, Option<u32>),
    (chains, points): (u32, u32),
    numerics: &Numerics,
) -> (u32, Lists) {
    let by_dispatch = ctx.limits.max_compute_workgroups_per_dimension as u64 * WORKGROUP as u64;
    let device = (max_binding(ctx), by_dispatch);
    lanes_within(device, (target, per_lane), (chains, points), numerics)
}

/// [`lanes_in_flight`] on a device whose largest binding is `max` bytes and whose dispatch
/// holds `by_dispatch` lanes: `target` lanes ([`adapter_lanes`] or an override), capped by
/// those limits and the chains (a chain is one lane's), never by the lists; each list half
/// holds [`HITS_PER_LANE`] and [`DONE_PER_LANE`] entries a lane (`per_lane` of each where a
/// test asks), no more than the queue appends in all, within [`HALF_BYTES_MAX`] and half the
/// binding.
fn lanes_within(
    (max, by_dispatch): (u64, u64),
    (target, per_lane): (u32, Option<u32>),
    (chains, points): (u32, u32),
    numerics: &Numerics,
) -> (u32, Lists) {
    let lanes = (target as u64)
        .min(by_dispatch)
        .min(max / LANE_STATE_BYTES)
        .min(chains as u64)
        .max(1);
    // The staging buffer of a half holds its two counters, then both lists' used parts.
    let budget = (max / 2).min(HALF_BYTES_MAX) - 16;
    let (hits_per, done_per) = per_lane.map_or((HITS_PER_LANE, DONE_PER_LANE), |n| (n, n));
    let record_bytes = record_floats(numerics) as u64 * 4 + DONE_WORDS * 4;
    let done = (lanes * done_per as u64)
        .min(points as u64)
        .min(budget / 2 / record_bytes)
        .max(1);
    let hits = (lanes * hits_per as u64)
        .min(points as u64 * numerics.record as u64)
        .min((budget - done * record_bytes) / HIT_BYTES)
        .max(1);
    let lists = Lists {
        hits: hits as u32,
        done: done as u32,
    };
    (lanes as u32, lists)
}

/// Dispatches a round. Sized by time: doubled while a round takes under [`ROUND_S`] / 2,
/// halved over 2 [`ROUND_S`], so the stop flag is seen within seconds on any device. Capped
/// so that a round's hits and completion records are expected to fill at most
/// [`LIST_FILL`] of their lists (at the last round's rates), each cap falling away once
/// less is left than its list holds: in the queue's tail, with few lanes live, a round holds
/// several dispatches instead of one. A round that appends more than expected only pauses
/// the lanes that find a list full.
#[derive(Debug)]
pub(super) struct RoundSizer {
    size: u64,
    /// A submission's worth of dispatches ([`SUBMISSION_LANE_STEPS`]).
    budget: u64,
    lists: Lists,
    record: u64,
    /// (Completion records, hits) a dispatch appends: at first as if every point ran its
    /// whole transient, then the latest round's where that is higher (early exit, short
    /// points).
    per_dispatch: (f64, f64),
    whole: (f64, f64),
    last: std::time::Instant,
}

impl RoundSizer {
    /// For dispatches of `slots` lane-step slots, lists of `lists`, and a queue of `points`
    /// points of `work` lane-steps in all when none exits early, `record` hits each.
    pub(super) fn new(slots: u64, lists: Lists, (points, work, record): (u32, u64, u32)) -> Self {
        let done = slots as f64 * points as f64 / work.max(1) as f64;
        let whole = (done, done * record as f64);
        RoundSizer {
            size: 1,
            budget: (SUBMISSION_LANE_STEPS / slots).max(1),
            lists,
            record: record as u64,
            per_dispatch: whole,
            whole,
            last: std::time::Instant::now(),
        }
    }

    /// Dispatches the next round may issue, with `left` points not yet known complete.
    pub(super) fn size(&self, left: u32) -> u64 {
        let cap = |held: u32, left: u64, rate: f64| match left <= held as u64 {
            true => u64::MAX,
            false => (LIST_FILL * held as f64 / rate.max(1e-9)).floor() as u64,
        };
        let done = cap(self.lists.done, left as u64, self.per_dispatch.0);
        let hits = cap(
            self.lists.hits,
            left as u64 * self.record,
            self.per_dispatch.1,
        );
        self.size.min(done).min(hits).max(1)
    }

    /// After reading a round of `dispatches` dispatches that appended `done` completion
    /// records and `hits` hits.
    pub(super) fn read(&mut self, dispatches: u64, (done, hits): (u32, u32)) {
        let took = self.last.elapsed().as_secs_f64();
        self.last = std::time::Instant::now();
        if took < ROUND_S / 2.0 {
            self.size = (self.size * 2).min(self.budget);
        } else if took > 2.0 * ROUND_S {
            self.size = (self.size / 2).max(1);
        }
        if dispatches > 0 {
            let n = dispatches as f64;
            self.per_dispatch = (
                self.whole.0.max(done as f64 / n),
                self.whole.1.max(hits as f64 / n),
            );
        }
    }
}

/// Floats of one completion record: the final state, the metric words, then with
/// `--lyapunov` the sum of ln |v| and the periods it counts (`SLOT_EXTRA` of the stepping
/// shader).
pub fn record_floats(numerics: &Numerics) -> usize {
    let extra = if numerics.lyapunov {
        LNSUM_BYTES / 4
    } else {
        0
    };
    DIM + METRIC_WORDS + extra as usize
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
    fn at_the_2_gib_binding_and_record_128_lanes_are_not_capped_by_the_lists() {
        // A discrete GPU's binding cap (2 GiB) and dispatch size, 2^20 points of one start.
        let max = 1u64 << 31;
        let device = (max, 65_535 * WORKGROUP as u64);
        let numerics = Numerics {
            record: 128,
            ..Numerics::default()
        };
        let points = (1 << 20, 1 << 20);
        for target in [84_480, 1 << 18, 1 << 20] {
            let (lanes, lists) = lanes_within(device, (target, None), points, &numerics);
            assert_eq!(
                lanes, target,
                "the lanes asked for (the ring capped 2^18 at 130k)"
            );
            let (floats, words) = lists.half_bytes(&numerics);
            assert!(
                2 * floats <= max && 2 * words <= max,
                "{lists:?}: within the binding"
            );
            assert!(
                floats + words + 16 <= HALF_BYTES_MAX,
                "{lists:?}: the staging half"
            );
            assert!(lists.hits >= 1 && lists.done >= 1, "{lists:?}");
        }
        // An H100's lanes each keep about 100 hits a half, and the half holds every point's
        // completion record (fewer than 64 a lane).
        let (lanes, lists) = lanes_within(device, (84_480, None), points, &numerics);
        assert_eq!(lists.done, (lanes * DONE_PER_LANE).min(1 << 20));
        assert!(lists.hits / lanes >= 64, "{lists:?}");
        // On a small device the lists shrink, the lanes stay.
        let (small, lists) = lanes_within((64 << 20, 1 << 20), (4096, None), points, &numerics);
        assert_eq!(small, 4096);
        let (floats, words) = lists.half_bytes(&numerics);
        assert!(floats + words + 16 <= 32 << 20, "{lists:?}");
    }

    #[test]
    fn lists_hold_no_more_than_the_queue_appends() {
        let numerics = Numerics {
            record: 16,
            ..Numerics::default()
        };
        let (lanes, lists) = lanes_within((1 << 31, 1 << 22), (128, None), (10, 10), &numerics);
        assert_eq!(lanes, 10, "a chain is one lane's");
        assert_eq!(
            lists,
            Lists {
                hits: 160,
                done: 10
            }
        );
        let (_, one) = lanes_within((1 << 31, 1 << 22), (128, Some(1)), (500, 500), &numerics);
        assert_eq!(
            one,
            Lists {
                hits: 128,
                done: 128
            }
        );
    }

    #[test]
    fn a_round_in_the_tail_holds_several_dispatches() {
        // 128 lanes of 8192 steps, lists of 8192 completion records and 2^20 hits, 1000
        // points (16,000 hits) completing a dispatch: half the records are 4 dispatches'
        // worth.
        let slots = 128 * 8192;
        let points = 65_536u32;
        let lists = Lists {
            hits: 1 << 20,
            done: 8192,
        };
        let work = slots * points as u64 / 1000;
        let mut sizer = RoundSizer::new(slots, lists, (points, work, 16));
        for _ in 0..6 {
            sizer.read(1, (0, 0)); // quick rounds: the size doubles to 64
        }
        assert_eq!(sizer.size(points), 4, "capped by the completion list");
        assert_eq!(sizer.size(20_000), 4, "more left than the list holds");
        assert_eq!(
            sizer.size(5_000),
            64,
            "fewer left: only time caps the round"
        );
        // A round that appended more hits than expected caps the next by its rate.
        let roomy = Lists {
            hits: 1 << 20,
            done: 1 << 20,
        };
        let mut sizer = RoundSizer::new(slots, roomy, (points << 8, work << 8, 16));
        for _ in 0..6 {
            sizer.read(1, (0, 0));
        }
        assert_eq!(sizer.size(points << 8), 32, "at 16,000 hits a dispatch");
        sizer.read(1, (1000, 100_000));
        assert_eq!(sizer.size(points << 8), 5, "at 100,000 (half of 2^20)");
    }
}
