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
//!   by the training crate's own `frame_inputs` (through `load_val_frame`), so evaluation sees
//!   exactly what training fed, at the full prepared image size, under `no_grad`. A training
//!   checkpoint's `state.json` supplies the sketch settings (mesh options, fill mode) it was
//!   trained with. The time per frame is the forward pass (upload, network, download; after one
//!   untimed warm-up forward).
//! - **Classical rows** (no network): mesh depth of the points-only Delaunay scaffold (`plane`
//!   fill), and of the CDT of points and lines in `plane` and in `image-linear` mode. Mesh depth is
//!   0 outside the hull, so each is scored twice: on the pixels it covers, and on all pixels with
//!   0 (an error) outside. Their time is mesh + raster.
//! - **Outputs** under `out`: `per_frame/<method>.jsonl`, `summary.json`, `table.{md,tex}`,
//!   `ablation.{md,tex}`, `figures/<frame>.png` and `figures/<frame>/<method>.ply`, each written
//!   atomically (temp file, then rename).
//!
//! Written by hand: the table renderer (two fixed formats), the PLY writer and reader (a header
//! and fixed-size records), the colour bar, the error colour map, and a 5x7 bitmap font for the
//! figure labels (a font crate would bring a TrueType font and a rasteriser for a few labels).
//! The depth colour map and the contact sheet come from `structmdc-synth`, the mesh preview from
//! `structmdc-raster`.

pub mod config;
pub mod error;
pub mod figures;
pub mod report;
pub mod run;
pub mod table;

pub use config::{EvalConfig, EvalSplit, FigureSelect, PlyFormat, TableFormat};
pub use error::{EvalError, Result};
pub use figures::{read_ply, write_ply};
pub use report::{Coverage, EvalReport, FigureReport, FrameResult, MethodKind, MethodReport, PointCloudFile, Scaffold};
pub use run::{best_model, checkpoint_label, classical_name, run_eval, split_frames, CLASSICAL};
pub use table::{paper_name, render_ablation_table, render_table};
