//! Heat maps with point clouds on top (the paper's Figure 2).

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;

use super::{draw_legend, err, register_font};

/// One heat-map panel of [`heatmaps_png`]: `values[iy * nx + ix]` on an
/// `nx` x `ny` grid spanning `x` and `y`, with point clouds on top.
pub struct HeatPanel {
    /// Caption.
    pub title: String,
    /// x range (cell edges) and axis title.
    pub x: (f64, f64, &'static str),
    /// y range (cell edges) and axis title.
    pub y: (f64, f64, &'static str),
    /// Grid size along x.
    pub nx: usize,
    /// Values, row-major from the lowest y.
    pub values: Vec<f64>,
    /// Point clouds drawn on top.
    pub dots: Vec<Dots>,
}

/// A labelled point cloud of one RGB colour.
pub type Dots = (String, (u8, u8, u8), Vec<(f64, f64)>);

/// A dark-to-bright map for a value in [0, 1] (viridis-like anchors).
fn heat(t: f64) -> RGBColor {
    const A: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    } * (A.len() - 1) as f64;
    let i = (t.floor() as usize).min(A.len() - 2);
    let f = t - i as f64;
    let mix = |a: f64, b: f64| (a + (b - a) * f).round() as u8;
    RGBColor(
        mix(A[i].0, A[i + 1].0),
        mix(A[i].1, A[i + 1].1),
        mix(A[i].2, A[i + 1].2),
    )
}

/// Heat maps side by side (each normalised to its own min-max, the range
/// in the caption), with their point clouds: the paper's Figure 2.
pub fn heatmaps_png(panels: &[HeatPanel], path: &Path) -> Result<()> {
    register_font();
    let width = 560 * panels.len() as u32;
    let root = BitMapBackend::new(path, (width, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let areas = root.split_evenly((1, panels.len()));
    for (area, p) in areas.iter().zip(panels) {
        let ny = p.values.len() / p.nx.max(1);
        let lo = p
            .values
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::INFINITY, f64::min);
        let hi = p
            .values
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::NEG_INFINITY, f64::max);
        let span = if hi > lo { hi - lo } else { 1.0 };
        let mut chart = ChartBuilder::on(area)
            .caption(
                format!("{} [{lo:.3}, {hi:.3}]", p.title),
                ("sans-serif", 20),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(p.x.0..p.x.1, p.y.0..p.y.1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(p.x.2)
            .y_desc(p.y.2)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(err)?;
        let (dx, dy) = (
            (p.x.1 - p.x.0) / p.nx as f64,
            (p.y.1 - p.y.0) / ny.max(1) as f64,
        );
        chart
            .draw_series(p.values.iter().enumerate().map(|(i, v)| {
                let (ix, iy) = ((i % p.nx) as f64, (i / p.nx) as f64);
                let x0 = p.x.0 + ix * dx;
                let y0 = p.y.0 + iy * dy;
                Rectangle::new(
                    [(x0, y0), (x0 + dx, y0 + dy)],
                    heat((v - lo) / span).filled(),
                )
            }))
            .map_err(err)?;
        for (label, (r, g, b), points) in &p.dots {
            let c = RGBColor(*r, *g, *b);
            chart
                .draw_series(points.iter().map(|&xy| Circle::new(xy, 2, c.filled())))
                .map_err(err)?
                .label(label.as_str())
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, c.filled()));
        }
        if !p.dots.is_empty() {
            draw_legend(
                &mut chart,
                ("sans-serif", 14),
                SeriesLabelPosition::UpperRight,
            )?;
        }
    }
    root.present().map_err(err)?;
    Ok(())
}
