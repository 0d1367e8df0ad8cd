//! The paper's tables from an [`EvalReport`]: Method, MAE, RMSE (mm), delta < 1.05, 1.10, 1.25^3 (%),
//! then iMAE, iRMSE (1/km), where the error is (MAE inside the mesh's hull and outside it, and the
//! share of pixels inside; see [`crate::HullSplit`]) and ms per frame, in Markdown or LaTeX. The
//! best value of each column is bold, as in the paper, among the rows scored on all pixels (the
//! classical "covered pixels" rows are scored on a subset and would not be a fair comparison).

use structmdc_metrics::{AggregateMetrics, DepthErrors};
use structmdc_models::Variant;

use crate::config::TableFormat;
use crate::report::{EvalReport, MethodReport};

/// The paper's name of an ablation variant (Table IV).
pub fn paper_name(v: Variant) -> &'static str {
    match v {
        Variant::P => "P (KBNet)",
        Variant::PL => "P+L",
        Variant::PLM => "P+L+M",
        Variant::PLMR => "P+L+M+R (Struct-MDC)",
    }
}

/// Which value of a column is bold.
#[derive(Clone, Copy, PartialEq)]
enum Best {
    Lowest,
    Highest,
    /// A share, neither better nor worse.
    None,
}

struct Column {
    md: &'static str,
    latex: &'static str,
    value: fn(&MethodReport) -> Option<f64>,
    best: Best,
    decimals: usize,
}

fn mean(a: &AggregateMetrics, f: fn(&DepthErrors) -> f64) -> Option<f64> {
    a.mean.as_ref().map(f)
}

const COLUMNS: [Column; 10] = [
    Column { md: "MAE [mm]", latex: "MAE [mm]", value: |m| mean(&m.metrics, |e| e.mae_mm), best: Best::Lowest, decimals: 3 },
    Column { md: "RMSE [mm]", latex: "RMSE [mm]", value: |m| mean(&m.metrics, |e| e.rmse_mm), best: Best::Lowest, decimals: 3 },
    Column {
        md: "δ<1.05 [%]",
        latex: "$\\delta < 1.05$ [\\%]",
        value: |m| mean(&m.metrics, |e| e.delta_1_05),
        best: Best::Highest,
        decimals: 3,
    },
    Column {
        md: "δ<1.10 [%]",
        latex: "$\\delta < 1.10$ [\\%]",
        value: |m| mean(&m.metrics, |e| e.delta_1_10),
        best: Best::Highest,
        decimals: 3,
    },
    Column {
        md: "δ<1.25³ [%]",
        latex: "$\\delta < 1.25^3$ [\\%]",
        value: |m| mean(&m.metrics, |e| e.delta_1_25_3),
        best: Best::Highest,
        decimals: 3,
    },
    Column { md: "iMAE [1/km]", latex: "iMAE [1/km]", value: |m| mean(&m.metrics, |e| e.imae_per_km), best: Best::Lowest, decimals: 3 },
    Column { md: "iRMSE [1/km]", latex: "iRMSE [1/km]", value: |m| mean(&m.metrics, |e| e.irmse_per_km), best: Best::Lowest, decimals: 3 },
    Column {
        md: "MAE in hull [mm]",
        latex: "MAE in hull [mm]",
        value: |m| mean(&m.hull.inside, |e| e.mae_mm),
        best: Best::Lowest,
        decimals: 3,
    },
    Column {
        md: "MAE outside hull [mm]",
        latex: "MAE outside hull [mm]",
        value: |m| mean(&m.hull.outside, |e| e.mae_mm),
        best: Best::Lowest,
        decimals: 3,
    },
    Column { md: "in hull [%]", latex: "in hull [\\%]", value: |m| m.hull.mean_inside_percent, best: Best::None, decimals: 1 },
];

/// Escapes LaTeX's special characters in a row label.
pub fn latex_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\textbackslash{}"),
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                out.push('\\');
                out.push(c);
            }
            '~' => out.push_str("\\textasciitilde{}"),
            '^' => out.push_str("\\textasciicircum{}"),
            _ => out.push(c),
        }
    }
    out
}

fn render(rows: &[(String, &MethodReport)], footer: &str, format: TableFormat) -> String {
    // Best per column among the comparable rows (ties all bold).
    let best: Vec<Option<f64>> = COLUMNS
        .iter()
        .map(|c| {
            let vals = rows.iter().filter(|(_, m)| m.on_all_pixels()).filter_map(|(_, m)| (c.value)(m));
            match c.best {
                Best::Lowest => vals.fold(None, |a: Option<f64>, v| Some(a.map_or(v, |a| a.min(v)))),
                Best::Highest => vals.fold(None, |a: Option<f64>, v| Some(a.map_or(v, |a| a.max(v)))),
                Best::None => None,
            }
        })
        .collect();
    let cell = |m: &MethodReport, k: usize| -> (String, bool) {
        let c = &COLUMNS[k];
        match (c.value)(m) {
            None => ("n/a".into(), false),
            Some(v) => {
                let s = format!("{v:.*}", c.decimals);
                // Bold by the printed value, so equal-looking numbers are bold together.
                let is_best = m.on_all_pixels() && best[k].is_some_and(|b| format!("{b:.*}", c.decimals) == s);
                (s, is_best)
            }
        }
    };
    let mut out = String::new();
    match format {
        TableFormat::Md => {
            out.push_str("| Method |");
            for c in &COLUMNS {
                out.push_str(&format!(" {} |", c.md));
            }
            out.push_str(" ms/frame |\n|:---|");
            out.push_str(&"---:|".repeat(COLUMNS.len() + 1));
            out.push('\n');
            for (name, m) in rows {
                out.push_str(&format!("| {} |", name.replace('|', "\\|")));
                for k in 0..COLUMNS.len() {
                    let (s, b) = cell(m, k);
                    out.push_str(&if b { format!(" **{s}** |") } else { format!(" {s} |") });
                }
                out.push_str(&format!(" {:.2} |\n", m.ms_per_frame));
            }
            out.push('\n');
            out.push_str(footer);
            out.push('\n');
        }
        TableFormat::Latex => {
            out.push_str(&format!("% {footer}\n"));
            out.push_str(&format!("\\begin{{tabular}}{{l{}}}\n\\hline\n", "c".repeat(COLUMNS.len() + 1)));
            out.push_str("Method");
            for c in &COLUMNS {
                out.push_str(&format!(" & {}", c.latex));
            }
            out.push_str(" & ms/frame \\\\ \\hline\n");
            for (name, m) in rows {
                out.push_str(&latex_escape(name));
                for k in 0..COLUMNS.len() {
                    let (s, b) = cell(m, k);
                    out.push_str(&if b { format!(" & \\textbf{{{s}}}") } else { format!(" & {s}") });
                }
                out.push_str(&format!(" & {:.2} \\\\\n", m.ms_per_frame));
            }
            out.push_str("\\hline\n\\end{tabular}\n");
        }
    }
    out
}

fn footer(report: &EvalReport) -> String {
    format!(
        "{} frames of the {} split at {}x{}, ground truth in ({}, {}) m, device {}; hull: the pixels the frame's CDT sketch covers; bold: best among rows scored on all pixels.",
        report.frames.len(),
        report.split,
        report.image_size[0],
        report.image_size[1],
        report.metrics.min_depth_m,
        report.metrics.max_depth_m,
        report.device
    )
}

/// Every row of the report (models first, in checkpoint order, then the classical rows).
pub fn render_table(report: &EvalReport, format: TableFormat) -> String {
    let rows: Vec<(String, &MethodReport)> = report.methods.iter().map(|m| (m.name.clone(), m)).collect();
    render(&rows, &footer(report), format)
}

/// The ablation table (paper Table IV): the model rows ordered P, P+L, P+L+M, P+L+M+R and named as
/// the paper names them; a variant evaluated from several checkpoints gets one row each, labelled
/// by checkpoint. `None` when the report has no model rows.
pub fn render_ablation_table(report: &EvalReport, format: TableFormat) -> Option<String> {
    let mut rows = Vec::new();
    for v in Variant::ALL {
        let of_v: Vec<&MethodReport> = report.methods.iter().filter(|m| m.variant() == Some(v)).collect();
        for m in &of_v {
            let name = if of_v.len() == 1 { paper_name(v).to_string() } else { m.name.clone() };
            rows.push((name, *m));
        }
    }
    if rows.is_empty() {
        return None;
    }
    Some(render(&rows, &format!("Ablation: {}", footer(report)), format))
}
