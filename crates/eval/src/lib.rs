//! # structmdc-eval
//!
//! Evaluation of Struct-MDC (paper section IV, docs/method.md §6): every checkpoint's ablation
//! variant and the classical structural-sketch rows on a split of the prepared layout, scored with
//! `structmdc-metrics` (per image over ground truth in `(0.2, 5.0)` m, then averaged over images),
//! the paper's tables in Markdown or LaTeX, figure grids and coloured point clouds.
//!
//! Entry point: [`run_eval`]`(&`[`EvalConfig`]`) -> Result<`[`EvalReport`]`>`; then
//! [`render_table`] and [`render_ablation_table`].
//!
//! - **Model rows.** Each checkpoint's `config.json` names its variant; the network input is made
//!   by `structmdc-infer` (through the training crate's `load_val_frame`), so evaluation sees
//!   exactly what training fed, at the full prepared image size, under `no_grad`. A training
//!   checkpoint's `state.json` supplies the sketch settings (mesh options, fill mode, feature
//!   budget) it was trained with (`InputSpec::for_checkpoint`). The time per frame is the forward pass (upload, network, download; after one
//!   untimed warm-up forward).
//! - **Classical rows** (no network): mesh depth of the points-only Delaunay scaffold (`plane`
//!   fill), and of the CDT of points and lines in `plane` and in `image-linear` mode. Mesh depth is
//!   0 outside the hull, so each is scored twice: on the pixels it covers, and on all pixels with
//!   0 (an error) outside. Their time is mesh + raster.
//! - **Where the error is.** Every row's pixels are also scored inside the hull of the frame's CDT
//!   sketch and outside it, with the share inside ([`HullSplit`]); the tables show the two MAEs
//!   and the share.
//! - **Outputs** under `out`: `per_frame/<method>.jsonl`, `summary.json`, `table.{md,tex}`,
//!   `ablation.{md,tex}`, `figures/<frame>.png` and `figures/<frame>/<method>.ply`, each written
//!   atomically (temp file, then rename).
//!
//! Written by hand: the table renderer (two fixed formats) and the PLY writer and reader (a header
//! and fixed-size records). The pictures (colour maps, font, contact sheets, colour bars) come
//! from `structmdc-viz`, the mesh preview from `structmdc-raster`.

pub mod config;
pub mod error;
pub mod figures;
pub mod report;
pub mod run;
pub mod table;

pub use config::{EvalConfig, EvalSplit, FigureSelect, PlyFormat, RunCheckpoint, TableFormat};
pub use error::{EvalError, Result};
pub use figures::{read_ply, write_ply};
pub use report::{Coverage, EvalReport, FigureReport, FrameResult, HullSplit, MethodKind, MethodReport, PointCloudFile, Scaffold};
pub use run::{best_model, checkpoint_label, classical_name, run_eval, split_frames, CLASSICAL};
pub use table::{paper_name, render_ablation_table, render_table};
