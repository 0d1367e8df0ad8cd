//! # structmdc-prepare
//!
//! Dataset preparation: turns VOID (or `structmdc-synth` output in its layout), the authors'
//! processed VOID (`void_parsed_line`), NYUv2 (the sparse-to-dense HDF5 release) and PLAD (the
//! authors' release) into the one prepared layout
//! training and evaluation read (`docs/prepared-layout.md`): per frame the point and line
//! features with depth (features JSON, the source of truth), their sparse depth and validity map,
//! the structural sketch (CDT mesh depth and mask, `mesh_uv` CSV), the image, ground truth, K and
//! pose; per dataset the training triplets `(t-k, t, t+k)` (`k` = 5 by default, the authors'
//! `offset_idx`), the test list and `manifest.json`.
//!
//! The feature budget ([`structmdc_features::FeatureBudget`]; `--budget paper|unconstrained`):
//! the features JSON holds the ranked pool that every variant's budget is applied to at load time
//! (`apply_budget(ff, &budget, with_lines)`: for the paper's budget the 150 strongest points, 25 px
//! apart, for P; up to 150 lines, longest first; and the 150 points and lines together P+L and the
//! mesh variants get); the sparse depth, validity and mesh files hold the P+L+M input
//! (`apply_budget(pool, budget, true)`). The manifest records the budget and per-frame counts.
//!
//! Entry points, one per dataset, each taking a serde configuration and returning a
//! [`PrepareReport`] (also written as `manifest.json`): [`prepare_void`], [`prepare_void_authors`]
//! (their processed VOID: its images, mesh depth and validity maps as given, `K` shifted by the
//! crop margin, their setup's triplets), [`prepare_nyu`] (needs the `hdf5` cargo feature and the
//! system HDF5 library) and [`prepare_plad`]. The authors' two releases have no feature list: the
//! features JSON is recovered from the pixels their SLAM drew (`recover`), and the manifest's
//! [`PrepareReport::release_mesh`] tells training to use their mesh as given.
//!
//! How a run behaves:
//! - frames run in parallel on a rayon pool (all cores, or [`RunOptions::threads`]) behind an
//!   indicatif progress bar, and are streamed: each is read, sketched, written and dropped, and
//!   only counters are summed, so memory stays flat in the number of frames;
//! - a bad frame (missing, truncated, 8-bit depth, wrong size, ...) is recorded in
//!   [`PrepareReport::failures`] with the file at fault and skipped; the run goes on, and
//!   [`PrepareReport::failed`] lets the CLI exit non-zero;
//! - every output is written atomically (temp file in the same folder, then rename), and a
//!   per-frame stamp written last makes runs resumable: a frame stamped with the same
//!   configuration hash, all of whose outputs exist, is skipped ([`PrepareReport::skipped`]);
//! - inputs that are carried over unchanged (image, ground truth, K, pose) are hard-linked where
//!   the file system allows it, else copied.
//!
//! [`compare_sketch_to_scaffold`] measures what the constrained mesh buys over the points-only
//! Delaunay scaffold on prepared frames (MAE against ground truth).
//!
//! Written here rather than taken from a crate: the orchestration (there is no crate for it) and
//! the small text outputs. Detection, meshing, rasterisation and the file formats come from the
//! workspace's crates; PNG and HDF5 from `image` and `hdf5-metno`.

mod common;
mod compare;
mod config;
mod engine;
mod error;
mod frame;
mod link;
mod nyu;
mod plad;
mod recover;
mod void;
mod void_authors;

pub use compare::{compare_sketch_to_scaffold, SketchComparison};
pub use config::{
    BudgetPreset, FillMode, PointSource, PrepareNyuConfig, PreparePladConfig, PrepareVoidAuthorsConfig, PrepareVoidConfig, RunOptions,
    Undistort, AUTHORS_CROPPED_MARGIN, AUTHORS_VOID_DIR, PLAD_TEST_SEQUENCES,
};
pub use engine::{CountRange, FeatureTotals, FrameStats, PerFrameCounts, PrepareReport, StageSeconds, Timing};
pub use error::{FailedFrame, PrepareError, Result};
pub use nyu::{prepare_nyu, NYU_SIZE};
#[cfg(feature = "hdf5")]
pub use nyu::{read_nyu_h5, write_nyu_h5};
pub use plad::{prepare_plad, PLAD_SIZE};
pub use void::prepare_void;
pub use void_authors::{prepare_void_authors, AUTHORS_VOID_LIST_KINDS};
