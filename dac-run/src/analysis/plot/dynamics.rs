//! The paper's Figure 3: DAC's training dynamics against agent steps.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use plotters::coord::Shift;
use plotters::prelude::*;

use super::{X_LABELS, colour, draw_legend, err, register_font, tick_label};

/// The paper's Figure 3 from [`crate::analysis::dynamics::collect`]: a 2 x 2 grid of
/// Q_sigma / Q_mu, beta_ub, log10 tau and KL / |A| (with each arm's target
/// dashed) against agent steps, one line per (arm, task) with the
/// seeds' min-max band.
pub fn dynamics_png(d: &crate::analysis::dynamics::Dynamics, path: &Path) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (1400, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let panels = root.split_evenly((2, 2));
    let arms: std::collections::BTreeSet<&str> = d.rows.iter().map(|r| r.arm.as_str()).collect();
    for (panel, (metric, title)) in panels.iter().zip(crate::analysis::dynamics::METRICS) {
        dynamics_panel(panel, d, metric, title, &arms)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

// One chart built, meshed, drawn and labelled: plotters' builder calls take the lines.
/// One panel of [`dynamics_png`]: `metric` (captioned `title`) of every
/// (arm, task) against agent steps.
fn dynamics_panel(
    panel: &DrawingArea<BitMapBackend<'_>, Shift>,
    d: &crate::analysis::dynamics::Dynamics,
    metric: &str,
    title: &str,
    arms: &std::collections::BTreeSet<&str>,
) -> Result<()> {
    let log = metric == "tau";
    let y = |x: f64| if log { x.max(1e-12).log10() } else { x };
    let mut series: BTreeMap<(&str, &str), Vec<&crate::analysis::dynamics::DynamicsRow>> =
        BTreeMap::new();
    for r in d.rows.iter().filter(|r| r.metric == metric) {
        series.entry((&r.arm, &r.task)).or_default().push(r);
    }
    let x_max = d.rows.iter().map(|r| r.step).max().unwrap_or(1).max(1) as f64;
    let targets = if metric == "kl" {
        Some(&d.targets)
    } else {
        None
    };
    let (lo, hi) = dynamics_range(series.values().flatten().copied(), y, targets);
    let pad = ((hi - lo) * 0.05).max(1e-6);
    let mut chart = ChartBuilder::on(panel)
        .caption(title, ("sans-serif", 24))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x_max, (lo - pad)..(hi + pad))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("agent steps")
        .y_desc(if log { "log10 tau" } else { "" })
        .label_style(("sans-serif", 15))
        .x_labels(X_LABELS)
        .x_label_formatter(&|x| tick_label(*x, x_max, x_max / X_LABELS as f64))
        .draw()
        .map_err(err)?;
    for (i, ((arm, task), rows)) in series.iter().enumerate() {
        let c = colour(i);
        let mut band: Vec<(f64, f64)> = rows.iter().map(|r| (r.step as f64, y(r.max))).collect();
        band.extend(rows.iter().rev().map(|r| (r.step as f64, y(r.min))));
        chart
            .draw_series(std::iter::once(Polygon::new(band, c.mix(0.2).filled())))
            .map_err(err)?;
        let label = if arms.len() > 1 {
            format!("{arm} {task}")
        } else {
            task.to_string()
        };
        chart
            .draw_series(LineSeries::new(
                rows.iter().map(|r| (r.step as f64, y(r.mean))),
                c.stroke_width(2),
            ))
            .map_err(err)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    if metric == "kl" {
        for t in d.targets.values() {
            chart
                .draw_series(DashedLineSeries::new(
                    [(0.0, *t), (x_max, *t)],
                    10,
                    6,
                    BLACK.stroke_width(2),
                ))
                .map_err(err)?;
        }
    }
    draw_legend(
        &mut chart,
        ("sans-serif", 14),
        SeriesLabelPosition::UpperRight,
    )
}

/// The y range of a dynamics panel: its rows' bands through `y`, and the KL
/// targets where given; `0..1` when nothing is finite.
fn dynamics_range<'a>(
    rows: impl Iterator<Item = &'a crate::analysis::dynamics::DynamicsRow>,
    y: impl Fn(f64) -> f64,
    targets: Option<&BTreeMap<String, f64>>,
) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for r in rows {
        lo = lo.min(y(r.min));
        hi = hi.max(y(r.max));
    }
    for t in targets.into_iter().flat_map(|t| t.values()) {
        (lo, hi) = (lo.min(*t), hi.max(*t));
    }
    if !lo.is_finite() || !hi.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    (lo, hi)
}
