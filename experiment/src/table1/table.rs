//! Table I's cells as text, Markdown and SVG, and closed-multi paired against each other row.

use super::{ABLATIONS, PAPER, Run, SCENARIOS};
use std::path::Path;

/// Table I's cells: per ablation (row) and scenario (column), ours as mean (std) and the
/// paper's.
pub(super) struct Table {
    rows: Vec<Row>,
}

/// One ablation: its control and world-model columns, then (ours, the paper's) per scenario.
type Row = (String, String, Vec<(String, String)>);

/// Per column, in how many trials closed-multi went further than each other row, paired by
/// trial (issue 18's bar: ahead in at least 7 of 10); empty without a closed-multi row and
/// another.
pub(super) fn paired_markdown(all: &[Run], ablations: &[&str]) -> String {
    const OURS: &str = "closed-multi";
    if !ablations.contains(&OURS) || ablations.len() < 2 {
        return String::new();
    }
    let distance = |trial: u64, a: &str, column: &str| {
        all.iter()
            .find(|r| r.trial == trial && r.ablation == a && r.scenario == column)
            .map(Run::distance)
    };
    let mut out = String::from("| closed-multi ahead, paired by trial |");
    out += &SCENARIOS.map(|(c, _)| format!(" {c} |")).concat();
    out += "\n|---|";
    out += &"---:|".repeat(SCENARIOS.len());
    out += "\n";
    for other in ablations.iter().filter(|a| **a != OURS) {
        out += &format!("| than {other} |");
        for (column, _) in SCENARIOS {
            let pairs: Vec<(f64, f64)> = all
                .iter()
                .filter(|r| r.ablation == OURS && r.scenario == column)
                .filter_map(|r| Some((r.distance(), distance(r.trial, other, column)?)))
                .collect();
            let ahead = pairs.iter().filter(|(ours, theirs)| ours > theirs).count();
            out += &format!(" {ahead}/{} |", pairs.len());
        }
        out += "\n";
    }
    out
}

impl Table {
    pub(super) fn of(all: &[Run], ablations: &[&str]) -> Table {
        let rows = ablations
            .iter()
            .map(|a| {
                let row = ABLATIONS.iter().position(|x| x == a).expect("an ablation");
                let (control, wm) = a.rsplit_once('-').expect("ablation names");
                let cells = SCENARIOS
                    .iter()
                    .enumerate()
                    .map(|(col, (scenario, _))| {
                        let xs: Vec<f64> = all
                            .iter()
                            .filter(|r| r.ablation == *a && r.scenario == *scenario)
                            .map(Run::distance)
                            .collect();
                        let paper = PAPER.get(row).map_or(String::new(), |p| {
                            format!("{:.1}({:.1})", p[col].0, p[col].1)
                        });
                        if xs.is_empty() {
                            // A planned table collected before every run is in.
                            return ("–".into(), paper);
                        }
                        let (mean, std) = crate::stats::mean_std(&xs);
                        (format!("{mean:.1}({std:.1})"), paper)
                    })
                    .collect();
                (control.to_string(), wm.to_string(), cells)
            })
            .collect();
        Table { rows }
    }

    pub(super) fn text(&self) -> String {
        let mut out = format!(
            "{:<17} {:<6} {:>24} {:>24} {:>24} {:>24}\n",
            "Control", "WM", "Front", "Middle", "Hind", "None"
        );
        for (control, wm, cells) in &self.rows {
            out += &format!("{control:<17} {wm:<6}");
            for (ours, paper) in cells {
                let paper = if paper.is_empty() {
                    "      ".into()
                } else {
                    paper.clone()
                };
                out += &format!(" {ours:>11} {:>12}", format!("[{paper}]"));
            }
            out += "\n";
        }
        out
    }

    pub(super) fn markdown(&self) -> String {
        let mut out = String::from("| Control | WM |");
        for (scenario, _) in SCENARIOS {
            out += &format!(" {scenario} | {scenario} (paper) |");
        }
        out += "\n|---|---|";
        out += &"---:|---:|".repeat(SCENARIOS.len());
        out += "\n";
        for (control, wm, cells) in &self.rows {
            out += &format!("| {control} | {wm} |");
            for (ours, paper) in cells {
                let paper = if paper.is_empty() { "–" } else { paper };
                out += &format!(" {ours} | {paper} |");
            }
            out += "\n";
        }
        out
    }

    pub(super) fn svg(&self, path: &Path, title: &str) -> Result<(), Box<dyn std::error::Error>> {
        use plotters::prelude::*;
        crate::figures::register_font();
        let (w, row_h) = (1100u32, 36i32);
        let h = (self.rows.len() as i32 + 2) * row_h + 20;
        let root = SVGBackend::new(path, (w, h as u32)).into_drawing_area();
        root.fill(&WHITE)?;
        let style = ("sans-serif", 15).into_font().color(&BLACK);
        let bold = ("sans-serif", 15)
            .into_font()
            .style(FontStyle::Bold)
            .color(&BLACK);
        root.draw_text(
            title,
            &("sans-serif", 13).into_font().color(&BLACK),
            (10, 8),
        )?;
        let cols: Vec<i32> = vec![10, 170, 240, 455, 670, 885];
        let header = ["Control", "WM", "Front", "Middle", "Hind", "None"];
        for (x, text) in cols.iter().zip(header) {
            root.draw_text(text, &bold, (*x, row_h))?;
        }
        for (i, (control, wm, cells)) in self.rows.iter().enumerate() {
            let y = (i as i32 + 2) * row_h;
            root.draw(&PathElement::new(
                vec![(10, y - 8), (w as i32 - 10, y - 8)],
                BLACK.mix(0.2),
            ))?;
            root.draw_text(control, &style, (cols[0], y))?;
            root.draw_text(wm, &style, (cols[1], y))?;
            for (c, (ours, paper)) in cells.iter().enumerate() {
                let text = if paper.is_empty() {
                    ours.clone()
                } else {
                    format!("{ours}  [{paper}]")
                };
                root.draw_text(&text, &style, (cols[c + 2], y))?;
            }
        }
        root.present()?;
        Ok(())
    }
}
