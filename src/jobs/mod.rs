//! The work of each command, one module per job, named as `src/commands/` names the
//! commands; the order of their sub-stages is `lib.rs`'s overview (items 8 to 12), which
//! `tests/layering.rs` holds them to. Each reads and writes through the stages above it
//! (plan, engine, section, classify, sink) and knows nothing of clap.

pub mod bench;
pub mod branches;
pub mod census;
pub mod checkpoint;
pub mod export;
pub mod hits;
pub mod info;
pub mod inspect;
pub mod merge;
pub mod plot;
pub mod progress;
pub mod reclassify;
pub mod reduce;
pub mod refine;
pub mod scan;
pub mod scandir;
pub mod tracks;
pub mod validate;
pub mod view;
