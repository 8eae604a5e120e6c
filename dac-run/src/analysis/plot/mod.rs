//! PNG figures from [`crate::analysis::aggregate`]'s output: learning curves (mean
//! with 95% bootstrap bands) per task and aggregated over tasks, and an
//! RLiable-style chart of the aggregates with their intervals (the paper's
//! Figure 6). Text is drawn with the DejaVu Sans font embedded in the binary
//! (`dac-cli/assets`), so no system font is needed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Once;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::analysis::aggregate::{CurveRow, StatRow};

mod dynamics;
mod heatmap;

pub use dynamics::dynamics_png;
pub use heatmap::{Dots, HeatPanel, heatmaps_png};

static FONT: &[u8] = include_bytes!("../../../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Colour of the `i`-th algorithm (DAC blue, SAC orange in the paper's
/// order): matplotlib's ten `tab10` colours and two more, so that Figure 4's
/// eleven arms get eleven colours.
fn colour(i: usize) -> RGBColor {
    const C: [RGBColor; 12] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
        RGBColor(0, 0, 128),
        RGBColor(0, 0, 0),
    ];
    C[i % C.len()]
}

/// The colour and dash of each arm of a curve panel, in order: an arm
/// `<base> (<label>)` of `dac aggregate --beside` whose base arm is drawn
/// too takes the base's colour, dashed, so each pair (this project's run
/// and the authors' code's) reads as one colour; every other arm gets the
/// next colour, solid.
fn arm_styles(arms: &[&str]) -> Vec<(RGBColor, bool)> {
    let base_of = |a: &str| -> Option<usize> {
        let (base, rest) = a.rsplit_once(" (")?;
        rest.ends_with(')').then_some(())?;
        arms.iter().position(|b| *b == base)
    };
    let mut next = 0;
    let mut own: Vec<Option<usize>> = vec![None; arms.len()];
    for (i, a) in arms.iter().enumerate() {
        if base_of(a).is_none() {
            own[i] = Some(next);
            next += 1;
        }
    }
    arms.iter()
        .enumerate()
        .map(|(i, a)| match base_of(a) {
            Some(b) => (colour(own[b].unwrap_or(b)), true),
            None => (colour(own[i].unwrap_or(i)), false),
        })
        .collect()
}

/// Draws the series labels of `chart` at `position`, in `font`, on a
/// translucent white box with a black border (every legend of the plots).
fn draw_legend<'a, 'b, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &'b mut ChartContext<'a, DB, CT>,
    font: impl IntoTextStyle<'b>,
    position: SeriesLabelPosition,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(font)
        .position(position)
        .draw()
        .map_err(err)
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing: {e}")
}

/// Tick labels on the x axis of a learning curve (at most).
const X_LABELS: usize = 10;
/// Tick labels on the x axis of an aggregate panel (at most).
const AGGREGATE_LABELS: usize = 5;

/// The label of tick `x` on an axis whose ticks are at least `step` apart:
/// in millions (`M`) or thousands (`k`) when `max_abs` reaches 1e5 or 1e3,
/// with just enough decimals that two ticks never print alike.
fn tick_label(x: f64, max_abs: f64, step: f64) -> String {
    let (unit, suffix) = if max_abs >= 1e5 {
        (1e6, "M")
    } else if max_abs >= 1e3 {
        (1e3, "k")
    } else {
        (1.0, "")
    };
    let s = step / unit;
    let decimals = if s >= 1.0 || !s.is_finite() || s <= 0.0 {
        0
    } else {
        ((-s.log10()).ceil() as usize).min(9)
    };
    format!("{:.*}{suffix}", decimals, x / unit)
}

/// One learning-curve panel: `series` is algo -> rows sorted by step.
fn curve_png(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<&CurveRow>)],
) -> Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let x_max = series
        .iter()
        .flat_map(|(_, r)| r.iter().map(|r| r.step))
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for r in series.iter().flat_map(|(_, r)| r.iter()) {
        lo = lo.min(r.ci_low.min(r.value));
        hi = hi.max(r.ci_high.max(r.value));
    }
    if !lo.is_finite() || !hi.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 28))
        .margin(15)
        .x_label_area_size(50)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..x_max, (lo - pad)..(hi + pad))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .label_style(("sans-serif", 16))
        .x_labels(X_LABELS)
        .x_label_formatter(&|x| tick_label(*x, x_max, x_max / X_LABELS as f64))
        .draw()
        .map_err(err)?;
    let arms: Vec<&str> = series.iter().map(|(a, _)| a.as_str()).collect();
    for ((algo, rows), (c, dashed)) in series.iter().zip(arm_styles(&arms)) {
        let mut band: Vec<(f64, f64)> = rows.iter().map(|r| (r.step as f64, r.ci_high)).collect();
        band.extend(rows.iter().rev().map(|r| (r.step as f64, r.ci_low)));
        let fill = if dashed { c.mix(0.1) } else { c.mix(0.2) };
        chart
            .draw_series(std::iter::once(Polygon::new(band, fill.filled())))
            .map_err(err)?;
        let points = rows.iter().map(|r| (r.step as f64, r.value));
        let drawn = if dashed {
            chart.draw_series(DashedLineSeries::new(points, 12, 6, c.stroke_width(3)))
        } else {
            chart.draw_series(LineSeries::new(points, c.stroke_width(3)))
        };
        drawn
            .map_err(err)?
            .label(algo.to_uppercase())
            .legend(move |(x, y)| {
                let ends = if dashed { x + 12 } else { x + 20 };
                PathElement::new(vec![(x, y), (ends, y)], c.stroke_width(3))
            });
    }
    draw_legend(
        &mut chart,
        ("sans-serif", 18),
        SeriesLabelPosition::LowerRight,
    )?;
    root.present().map_err(err)?;
    Ok(())
}

/// Writes `curves_<task>.png` for every task and `curves_all_mean.png`,
/// `curves_all_iqm.png` (normalised score over tasks x seeds) into `out`; returns the paths.
/// `x_label` names the steps' unit (`agent steps`, `environment steps`).
fn learning_curves(rows: &[CurveRow], x_label: &str, out: &Path) -> Result<Vec<PathBuf>> {
    let mut by_task: BTreeMap<(&str, &str), BTreeMap<&str, Vec<&CurveRow>>> = BTreeMap::new();
    for r in rows {
        by_task
            .entry((&r.task, &r.metric))
            .or_default()
            .entry(&r.algo)
            .or_default()
            .push(r);
    }
    let mut paths = Vec::new();
    for ((task, metric), algos) in by_task {
        let series: Vec<(String, Vec<&CurveRow>)> = order(algos.into_iter().map(|(a, mut v)| {
            v.sort_by_key(|r| r.step);
            (a.to_string(), v)
        }));
        let seeds = series.iter().map(|(_, v)| v[0].seeds).max().unwrap_or(0);
        let (name, title, y) = if task == "all" {
            (
                format!("curves_all_{metric}.png"),
                format!(
                    "{} normalised return, tasks x seeds ({seeds} runs), 95% CI",
                    if metric == "iqm" { "IQM" } else { "Mean" }
                ),
                "normalised return".to_string(),
            )
        } else {
            (
                format!("curves_{task}.png"),
                format!("{task} ({seeds} seeds), mean and 95% CI"),
                "evaluation return".to_string(),
            )
        };
        let p = out.join(name);
        curve_png(&p, &title, x_label, &y, &series)?;
        paths.push(p);
    }
    Ok(paths)
}

/// DAC first, then SAC, then the rest alphabetically.
fn order<T>(it: impl Iterator<Item = (String, T)>) -> Vec<(String, T)> {
    let mut v: Vec<(String, T)> = it.collect();
    let rank = |a: &str| match a {
        "dac" => 0,
        "sac" => 1,
        _ => 2,
    };
    v.sort_by(|a, b| (rank(&a.0), &a.0).cmp(&(rank(&b.0), &b.0)));
    v
}

/// The RLiable chart (the paper's Figure 6): one panel per aggregate
/// (Median, IQM, Mean, Optimality Gap), one interval bar per algorithm with
/// the point estimate marked.
fn aggregate_chart(rows: &[StatRow], path: &Path) -> Result<()> {
    register_font();
    let metrics = ["median", "iqm", "mean", "optimality_gap"];
    let labels = ["Median", "IQM", "Mean", "Optimality Gap"];
    let algos: Vec<String> = order(
        rows.iter()
            .map(|r| (r.algo.clone(), ()))
            .collect::<BTreeMap<_, _>>()
            .into_iter(),
    )
    .into_iter()
    .map(|(a, _)| a)
    .collect();
    let n = algos.len().max(1);
    let height = 120 + 60 * n as u32;
    let root = BitMapBackend::new(path, (1400, height)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (title, body) = root.split_vertically(40);
    title
        .draw(&Text::new(
            "Normalised score, 95% stratified bootstrap CIs",
            (470, 10),
            ("sans-serif", 22),
        ))
        .map_err(err)?;
    let (names, panels_area) = body.split_horizontally(90);
    let panels = panels_area.split_evenly((1, metrics.len()));
    for (panel, (m, label)) in panels.iter().zip(metrics.iter().zip(labels)) {
        aggregate_panel(panel, rows, m, label, &algos)?;
    }
    // Algorithm names, aligned with the bars of the panels.
    let plot_top = 12 + 30;
    let plot_h = (height as i32 - 40) - plot_top - 12 - 40;
    for (i, a) in algos.iter().enumerate() {
        let y = plot_top + ((i as f64 + 0.5) / n as f64 * plot_h as f64) as i32 - 10;
        names
            .draw(&Text::new(
                a.to_uppercase(),
                (10, y),
                ("sans-serif", 20).into_font().color(&colour(i)),
            ))
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// One panel of [`aggregate_chart`]: the intervals of `metric` (captioned
/// `label`), one bar per algorithm of `algos`, top to bottom.
fn aggregate_panel(
    panel: &DrawingArea<BitMapBackend<'_>, Shift>,
    rows: &[StatRow],
    m: &str,
    label: &str,
    algos: &[String],
) -> Result<()> {
    let n = algos.len().max(1);
    let sel: Vec<&StatRow> = rows.iter().filter(|r| r.metric == *m).collect();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for r in &sel {
        lo = lo.min(r.ci_low);
        hi = hi.max(r.ci_high);
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.15).max(0.01);
    let mut chart = ChartBuilder::on(panel)
        .caption(label, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(0)
        .build_cartesian_2d((lo - pad)..(hi + pad), 0.0..n as f64)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .disable_y_axis()
        .x_labels(AGGREGATE_LABELS)
        .label_style(("sans-serif", 15))
        .x_label_formatter(&|x| {
            tick_label(*x, 0.0, (hi - lo + 2.0 * pad) / AGGREGATE_LABELS as f64)
        })
        .draw()
        .map_err(err)?;
    for (i, a) in algos.iter().enumerate() {
        let Some(r) = sel.iter().find(|r| &r.algo == a) else {
            continue;
        };
        let y = (n - 1 - i) as f64;
        let c = colour(i);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(r.ci_low, y + 0.2), (r.ci_high, y + 0.8)],
                c.mix(0.6).filled(),
            )))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(r.value, y + 0.15), (r.value, y + 0.85)],
                BLACK.stroke_width(3),
            )))
            .map_err(err)?;
    }
    Ok(())
}

/// Draws every figure of an aggregate folder into `out`; returns the paths.
pub fn all(agg_dir: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    let (curves, stats) = crate::analysis::aggregate::read(agg_dir)?;
    let x_label = if crate::analysis::aggregate::read_options(agg_dir)?.env_steps {
        "environment steps"
    } else {
        "agent steps"
    };
    std::fs::create_dir_all(out)?;
    let mut paths = learning_curves(&curves, x_label, out)?;
    let p = out.join("aggregate.png");
    aggregate_chart(&stats, &p)?;
    paths.push(p);
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::{arm_styles, colour, tick_label};

    #[test]
    fn an_arm_beside_its_base_takes_its_colour_dashed() {
        let s = arm_styles(&["dac", "sac", "dac (official)", "sac (official)", "bro (x)"]);
        assert_eq!(s[0], (colour(0), false));
        assert_eq!(s[1], (colour(1), false));
        assert_eq!(s[2], (colour(0), true));
        assert_eq!(s[3], (colour(1), true));
        // No `bro` arm drawn: its own next colour, solid.
        assert_eq!(s[4], (colour(2), false));
        // Without beside arms, the colours are the arms' order.
        let plain = arm_styles(&["dac", "sac", "dac+minus-kl"]);
        assert_eq!(
            plain,
            (0..3).map(|i| (colour(i), false)).collect::<Vec<_>>()
        );
    }

    #[test]
    fn figure4s_eleven_arms_get_eleven_colours() {
        let c: std::collections::HashSet<_> = (0..11)
            .map(|i| {
                let c = colour(i);
                (c.0, c.1, c.2)
            })
            .collect();
        assert_eq!(c.len(), 11);
    }

    #[test]
    fn tick_labels_never_repeat() {
        // (axis start, span, labels, scaled like a curve's x axis)
        for (start, span, n, curve) in [
            (0.0, 1000.0, 10, true),
            (0.0, 1200.0, 10, true),
            (0.0, 400.0, 10, true),
            (0.0, 150_000.0, 10, true),
            (0.0, 1_000_000.0, 10, true),
            (0.41, 0.003, 5, false),
            (-0.2, 1.4, 5, false),
        ] {
            let step = span / n as f64;
            let max_abs = if curve { span } else { 0.0 };
            let labels: Vec<String> = (0..=n)
                .map(|k| tick_label(start + k as f64 * step, max_abs, step))
                .collect();
            let mut unique = labels.clone();
            unique.dedup();
            assert_eq!(unique, labels, "repeated tick labels");
        }
        assert_eq!(tick_label(500_000.0, 1e6, 1e5), "0.5M");
        assert_eq!(tick_label(2000.0, 1e4, 1000.0), "2k");
    }
}
