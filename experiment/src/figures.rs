//! The paper's figures drawn from a recording (`gaitctl report`): Fig. 2, 3, 4 and 6 as PNG and
//! SVG, an index.html that links them, and figures.json with the data each figure draws
//! (`services::record::figures` reads them).

use crate::error::{OutputError, create_dir, write};
use plotters::coord::Shift;
use plotters::prelude::*;
use services::record::figures::{self, FigureChoice, Figures};
use std::path::Path;

type Drawn = Result<(), Box<dyn std::error::Error>>;

/// Why a report was not drawn.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The recording could not be read.
    #[error(transparent)]
    Read(#[from] services::record::reader::ReadError),
    /// A figure or file could not be written.
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// A step of drawing a report, for a progress display.
pub enum Step<'a> {
    /// Reading this file of the recording.
    Reading(&'a Path),
    /// Drawing this figure.
    Drawing(&'a str),
}

/// A report drawn.
pub struct Report {
    /// What the figures miss: each damaged part of the recording (skipped) and each file cut
    /// short (a killed recorder), one sentence each.
    pub missing: Vec<String>,
    /// Figures drawn.
    pub figures: usize,
}

/// Steps [`draw_report`] reports through its callback: the recording's files, then each figure.
pub fn steps(files: usize) -> usize {
    files + FIGURES.len()
}

/// Draws the figures of the recording `run` (a file, or a run's directory) into `out`.
pub fn draw_report(
    run: &Path,
    out: &Path,
    choice: &FigureChoice,
    mut on_step: impl FnMut(Step),
) -> Result<Report, ReportError> {
    register_font();
    let f = figures::figures(run, choice, |p| on_step(Step::Reading(p)))?;
    create_dir(out)?;
    for (fig, name, title) in FIGURES {
        on_step(Step::Drawing(name));
        draw_both(out, name, &f, *fig).map_err(|e| OutputError::Draw {
            path: out.join(name),
            message: format!("{title}: {e}"),
        })?;
    }
    write(
        &out.join("figures.json"),
        &serde_json::to_vec_pretty(&f).expect("serialises"),
    )?;
    write(&out.join("index.html"), index_html(run).as_bytes())?;
    Ok(Report {
        missing: f.files.iter().flat_map(|s| s.problems()).collect(),
        figures: FIGURES.len(),
    })
}

/// The embedded font, registered once as "sans-serif".
pub fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let bytes = include_bytes!("../assets/DejaVuSans.ttf");
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, bytes);
    });
}

/// The figures, each with its file name and title.
#[derive(Clone, Copy)]
enum Fig {
    GoalDistance,
    ReferenceEstimate,
    Trajectory,
    Gait,
    Weights,
}

const FIGURES: &[(Fig, &str, &str)] = &[
    (
        Fig::GoalDistance,
        "fig2_goal_distance",
        "Fig. 2: distance to the goal, stages marked",
    ),
    (
        Fig::ReferenceEstimate,
        "fig4_reference_estimate",
        "Fig. 4 (left): reference and estimate per modality, ‖u‖",
    ),
    (
        Fig::Trajectory,
        "fig4_trajectory",
        "Fig. 4 (right): trajectory coloured by heading, goal",
    ),
    (
        Fig::Gait,
        "fig3_gait",
        "Fig. 3: first and last gait, coxa/femur plane",
    ),
    (
        Fig::Weights,
        "fig6_weights",
        "Fig. 6: phase × phase weights, sensor against joint",
    ),
];

fn draw<DB: DrawingBackend>(fig: Fig, root: &DrawingArea<DB, Shift>, f: &Figures) -> Drawn
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    match fig {
        Fig::GoalDistance => fig2(root, f)?,
        Fig::ReferenceEstimate => fig4_left(root, f)?,
        Fig::Trajectory => fig4_right(root, f)?,
        Fig::Gait => fig3(root, f)?,
        Fig::Weights => fig6(root, f)?,
    }
    root.present()?;
    Ok(())
}

const SIZE: (u32, u32) = (1000, 700);

fn draw_both(out: &Path, name: &str, f: &Figures, fig: Fig) -> Drawn {
    let svg = out.join(format!("{name}.svg"));
    draw(fig, &SVGBackend::new(&svg, SIZE).into_drawing_area(), f)?;
    let png = out.join(format!("{name}.png"));
    draw(fig, &BitMapBackend::new(&png, SIZE).into_drawing_area(), f)
}

/// The range of `values`, widened a little (and never empty).
fn range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let pad = ((hi - lo) * 0.05).max(1e-6);
    lo - pad..hi + pad
}

fn stage_colour(stage: &str) -> RGBAColor {
    match stage {
        "babble" => RGBColor(255, 200, 120).mix(0.35),
        "track" => RGBColor(120, 200, 255).mix(0.35),
        _ => RGBColor(160, 230, 160).mix(0.35),
    }
}

fn fig2<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, f: &Figures) -> Drawn
where
    DB::ErrorType: 'static,
{
    let xs = range(f.goal_distance.iter().map(|p| p.0));
    let ys = range(f.goal_distance.iter().map(|p| p.1).chain([0.0]));
    let mut chart = ChartBuilder::on(root)
        .caption("Distance to the goal", ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(xs, ys.clone())?;
    chart
        .configure_mesh()
        .x_desc("time, s")
        .y_desc("distance to the goal, m")
        .draw()?;
    for s in &f.stages {
        chart.draw_series(std::iter::once(Rectangle::new(
            [(s.from_s, ys.start), (s.to_s, ys.end)],
            stage_colour(&s.stage).filled(),
        )))?;
    }
    chart
        .draw_series(LineSeries::new(f.goal_distance.iter().copied(), &BLUE))?
        .label("distance to the goal")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    for stage in ["babble", "track", "deploy"] {
        if f.stages.iter().any(|s| s.stage == stage) {
            chart
                .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())?
                .label(stage)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 20, y + 5)], stage_colour(stage).filled())
                });
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}

fn fig4_left<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, f: &Figures) -> Drawn
where
    DB::ErrorType: 'static,
{
    let rows = root.split_evenly((f.modalities.len() + 1, 1));
    let xs = range(f.gait_norm.iter().map(|p| p.0));
    for (area, m) in rows.iter().zip(&f.modalities) {
        let ys = range(m.reference.iter().chain(&m.estimate).map(|p| p.1));
        let mut chart = ChartBuilder::on(area)
            .margin(6)
            .x_label_area_size(20)
            .y_label_area_size(60)
            .caption(format!("{} ({})", m.name, m.unit), ("sans-serif", 14))
            .build_cartesian_2d(xs.clone(), ys)?;
        chart.configure_mesh().max_light_lines(0).draw()?;
        chart
            .draw_series(LineSeries::new(m.reference.iter().copied(), &RED))?
            .label("reference")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RED));
        chart
            .draw_series(LineSeries::new(m.estimate.iter().copied(), &BLUE))?
            .label("estimate x*")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
        chart.configure_series_labels().border_style(BLACK).draw()?;
    }
    let area = rows.last().expect("one row for ‖u‖");
    let mut chart = ChartBuilder::on(area)
        .margin(6)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .caption("‖u‖", ("sans-serif", 14))
        .build_cartesian_2d(xs, range(f.gait_norm.iter().map(|p| p.1)))?;
    chart
        .configure_mesh()
        .max_light_lines(0)
        .x_desc("time, s")
        .draw()?;
    chart.draw_series(LineSeries::new(f.gait_norm.iter().copied(), &BLACK))?;
    Ok(())
}

fn fig4_right<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, f: &Figures) -> Drawn
where
    DB::ErrorType: 'static,
{
    let all_x = f
        .trajectory
        .iter()
        .map(|p| p.0)
        .chain(f.goals.iter().map(|g| g.0));
    let all_y = f
        .trajectory
        .iter()
        .map(|p| p.1)
        .chain(f.goals.iter().map(|g| g.1));
    let mut chart = ChartBuilder::on(root)
        .caption("Trajectory, coloured by heading", ("sans-serif", 24))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(range(all_x), range(all_y))?;
    chart
        .configure_mesh()
        .x_desc("x, m")
        .y_desc("y, m")
        .draw()?;
    // Every point drawn, in runs of 50 coloured by the heading at their start.
    let hue = |h: f64| {
        HSLColor(
            (h.rem_euclid(std::f64::consts::TAU)) / std::f64::consts::TAU,
            0.8,
            0.45,
        )
    };
    for run in f.trajectory.chunks(50) {
        let points: Vec<(f64, f64)> = run.iter().map(|p| (p.0, p.1)).collect();
        chart.draw_series(std::iter::once(PathElement::new(
            points,
            hue(run[0].2).stroke_width(2),
        )))?;
    }
    chart
        .draw_series(
            f.goals
                .iter()
                .map(|g| Cross::new(*g, 8, BLACK.stroke_width(2))),
        )?
        .label("goal")
        .legend(|(x, y)| Cross::new((x + 10, y), 5, BLACK));
    chart.configure_series_labels().border_style(BLACK).draw()?;
    Ok(())
}

fn fig3<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, f: &Figures) -> Drawn
where
    DB::ErrorType: 'static,
{
    let pts = || f.gaits.iter().flat_map(|g| g.points.iter());
    let mut chart = ChartBuilder::on(root)
        .caption(
            format!("{} leg: first and last gait", f.gait_leg),
            ("sans-serif", 24),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d(range(pts().map(|p| p.0)), range(pts().map(|p| p.1)))?;
    chart
        .configure_mesh()
        .x_desc("coxa command v")
        .y_desc("femur command v")
        .draw()?;
    for (i, g) in f.gaits.iter().enumerate() {
        let colour = if i == 0 { RED } else { BLUE };
        let label = format!(
            "{} (period from tick {})",
            if i == 0 { "first" } else { "last" },
            g.from_tick
        );
        let mut closed = g.points.clone();
        if let Some(p) = g.points.first() {
            closed.push(*p);
        }
        chart
            .draw_series(LineSeries::new(closed, colour.stroke_width(2)))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
    }
    chart.configure_series_labels().border_style(BLACK).draw()?;
    Ok(())
}

/// A diverging colour: blue for negative, red for positive, white at 0.
fn diverging(v: f64, scale: f64) -> RGBColor {
    let t = (v / scale).clamp(-1.0, 1.0);
    let fade = |c: u8| (255.0 - (255.0 - f64::from(c)) * t.abs()) as u8;
    if t >= 0.0 {
        RGBColor(255, fade(40), fade(40))
    } else {
        RGBColor(fade(40), fade(40), 255)
    }
}

fn fig6<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, f: &Figures) -> Drawn
where
    DB::ErrorType: 'static,
{
    let scale = f
        .weight_maps
        .iter()
        .flat_map(|m| m.cells.iter().flatten())
        .fold(0.0f64, |a, v| a.max(v.abs()))
        .max(1e-12);
    let faint = if f.weight_maps.iter().any(|m| !m.supported.is_empty()) {
        "; faint: under 2 posterior std"
    } else {
        ""
    };
    let title = format!(
        "{} against {} (red +, blue −; full colour at ±{scale:.3}{faint})",
        f.weight_pair.0, f.weight_pair.1
    );
    let root = root.titled(&title, ("sans-serif", 22))?;
    if f.weight_maps.is_empty() {
        root.draw_text(
            "no world model in the recording",
            &("sans-serif", 20).into_text_style(&root),
            (40, 40),
        )?;
        return Ok(());
    }
    let panels = root.split_evenly((1, f.weight_maps.len()));
    for (area, map) in panels.iter().zip(&f.weight_maps) {
        let c = map.cells.len();
        let mut chart = ChartBuilder::on(area)
            .caption(format!("model {}", map.model), ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(35)
            .build_cartesian_2d(0..c, 0..c)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("motor phase")
            .y_desc("sensor phase")
            .draw()?;
        // A weight the data does not support (under 2 posterior std) at a third of its colour.
        let supported = |row: usize, d: usize| {
            map.supported
                .get(row)
                .and_then(|r| r.get(d))
                .copied()
                .unwrap_or(true)
        };
        chart.draw_series(map.cells.iter().enumerate().flat_map(|(row, cells)| {
            cells.iter().enumerate().map(move |(d, v)| {
                let v = if supported(row, d) { *v } else { *v / 3.0 };
                Rectangle::new([(d, row), (d + 1, row + 1)], diverging(v, scale).filled())
            })
        }))?;
    }
    Ok(())
}

fn index_html(run: &Path) -> String {
    let mut body = String::new();
    for (_, name, title) in FIGURES {
        body += &format!(
            "<h2>{title}</h2>\n<p><a href=\"{name}.svg\">SVG</a> · <a href=\"{name}.png\">PNG</a></p>\n<img src=\"{name}.png\" alt=\"{title}\" width=\"800\">\n"
        );
    }
    format!(
        "<!doctype html>\n<html><head><meta charset=\"utf-8\"><title>aicgait report: {run}</title></head>\n<body>\n<h1>aicgait report: {run}</h1>\n<p>The data each figure draws: <a href=\"figures.json\">figures.json</a>.</p>\n{body}</body></html>\n",
        run = run.display()
    )
}
