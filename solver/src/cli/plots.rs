//! PNG plots (plotters, bitmap backend, embedded DejaVu font so no system fonts
//! are needed): flow distance against time (seed Fig. 7), particle snapshots
//! (Fig. 9), tracer pathlines (Fig. 11), L-flow against yield value (Fig. 8).

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;

use crate::ParticleState;

type Res = Result<(), String>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// Register the embedded DejaVu font once (no system fonts needed).
pub(crate) fn fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            dejavu::sans::regular(),
        );
    });
}

/// Line colours shared by every plot.
pub(crate) const COLORS: [RGBColor; 10] = [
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
];

/// Lines y(x), one per labelled series.
pub fn lines(
    path: &Path,
    title: &str,
    xlabel: &str,
    ylabel: &str,
    series: &[(String, Vec<(f64, f64)>)],
) -> Res {
    fonts();
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (_, s) in series {
        for (x, y) in s {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(*x);
                x1 = x1.max(*x);
                y0 = y0.min(*y);
                y1 = y1.max(*y);
            }
        }
    }
    if !x0.is_finite() {
        return Err("nothing to plot".into());
    }
    if x1 <= x0 {
        x1 = x0 + 1.0;
    }
    y0 = y0.min(0.0);
    if y1 <= y0 {
        y1 = y0 + 1.0;
    }
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(65)
        .build_cartesian_2d(x0..x1, y0..y1 * 1.05)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .label_style(("sans-serif", 15))
        .draw()
        .map_err(err)?;
    for (k, (label, s)) in series.iter().enumerate() {
        let c = COLORS[k % COLORS.len()];
        chart
            .draw_series(LineSeries::new(s.iter().copied(), c.stroke_width(2)))
            .map_err(err)?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        if s.len() < 30 {
            chart
                .draw_series(s.iter().map(|p| Circle::new(*p, 4, c.filled())))
                .map_err(err)?;
        }
    }
    if series.len() > 1 || !series.first().map(|s| s.0.is_empty()).unwrap_or(true) {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)
}

/// Bounding box (x, y) of walls and particles.
fn bounds(walls: &[[f64; 3]], frames: &[(f64, Vec<ParticleState>)]) -> (f64, f64, f64, f64) {
    let mut b = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let mut add = |x: f64, y: f64| {
        b.0 = b.0.min(x);
        b.1 = b.1.max(x);
        b.2 = b.2.min(y);
        b.3 = b.3.max(y);
    };
    for w in walls {
        add(w[0], w[1]);
    }
    for (_, ps) in frames {
        for p in ps {
            add(p.position[0], p.position[1]);
        }
    }
    b
}

/// Particle snapshots, one panel per frame: walls grey, flowing concrete blue,
/// unyielded concrete red (the seed's Fig. 9).
pub fn snapshots(
    path: &Path,
    title: &str,
    walls: &[[f64; 3]],
    frames: &[(f64, Vec<ParticleState>)],
) -> Res {
    fonts();
    if frames.is_empty() {
        return Err("no frames".into());
    }
    let (x0, x1, y0, y1) = bounds(walls, frames);
    let rows = frames.len();
    let aspect = ((y1 - y0) / (x1 - x0).max(1e-9)).clamp(0.05, 3.0);
    let w = 1000u32;
    let panel_h = ((w as f64 * aspect) as u32 + 50).clamp(120, 700);
    let root = BitMapBackend::new(path, (w, panel_h * rows as u32 + 40)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (head, body) = root.split_vertically(40);
    head.draw(&Text::new(title.to_string(), (10, 8), ("sans-serif", 22)))
        .map_err(err)?;
    let panels = body.split_evenly((rows, 1));
    for (panel, (t, ps)) in panels.iter().zip(frames) {
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("t = {t:.2} s"), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(25)
            .y_label_area_size(45)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(
                walls
                    .iter()
                    .map(|p| Circle::new((p[0], p[1]), 1, RGBColor(150, 150, 150).filled())),
            )
            .map_err(err)?;
        chart
            .draw_series(ps.iter().map(|p| {
                let c = if p.unyielded {
                    RGBColor(214, 39, 40)
                } else {
                    RGBColor(31, 119, 180)
                };
                Circle::new((p.position[0], p.position[1]), 2, c.filled())
            }))
            .map_err(err)?;
    }
    root.present().map_err(err)
}

/// Tracer pathlines over the walls (the seed's Fig. 11).
pub fn pathlines(
    path: &Path,
    title: &str,
    walls: &[[f64; 3]],
    paths: &[(f64, Vec<[f64; 3]>)],
) -> Res {
    fonts();
    let n = paths.first().map(|(_, p)| p.len()).unwrap_or(0);
    if n == 0 {
        return Err("no tracers".into());
    }
    let mut b = bounds(walls, &[]);
    for (_, ps) in paths {
        for p in ps {
            if p[0].is_finite() {
                b.0 = b.0.min(p[0]);
                b.1 = b.1.max(p[0]);
                b.2 = b.2.min(p[1]);
                b.3 = b.3.max(p[1]);
            }
        }
    }
    let aspect = ((b.3 - b.2) / (b.1 - b.0).max(1e-9)).clamp(0.1, 3.0);
    let root = BitMapBackend::new(
        path,
        (1000, ((1000.0 * aspect) as u32 + 80).clamp(200, 1200)),
    )
    .into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(b.0..b.1, b.2..b.3)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(err)?;
    chart
        .draw_series(
            walls
                .iter()
                .map(|p| Circle::new((p[0], p[1]), 1, RGBColor(170, 170, 170).filled())),
        )
        .map_err(err)?;
    for k in 0..n {
        let c = COLORS[k % COLORS.len()];
        let pts: Vec<(f64, f64)> = paths
            .iter()
            .map(|(_, ps)| (ps[k][0], ps[k][1]))
            .filter(|p| p.0.is_finite())
            .collect();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(err)?;
        if let Some(first) = pts.first() {
            chart
                .draw_series([Circle::new(*first, 4, c.filled())])
                .map_err(err)?;
        }
    }
    root.present().map_err(err)
}
