//! Training curves in the layout of the paper's Fig. 4: (a) mean reward, (b) policy entropy, (c) success
//! rate, (d) collision rate, each against environment steps; one line per run, so `dfps-nav plot runs/A
//! runs/B --out fig.svg` overlays runs. Where a run logged the periodic evaluation of its mean policy
//! (`eval_every`), panels (c) and (d) draw it dashed with dots, in the run's colour, beside the training rates
//! of the sampled policy.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use thiserror::Error;

use super::metrics_csv::MetricsCsv;
use super::train::files;

/// Plotting errors.
#[derive(Debug, Error)]
pub enum PlotError {
    /// A run's metrics could not be read.
    #[error("{path}: {reason} (is this a run directory written by `dfps-nav train`?)")]
    Metrics {
        /// File.
        path: PathBuf,
        /// Problem.
        reason: String,
    },
    /// Drawing failed.
    #[error("drawing {path}: {reason}")]
    Draw {
        /// Output.
        path: PathBuf,
        /// Backend message.
        reason: String,
    },
}

/// One run's curves.
#[derive(Debug, Clone, Default)]
pub struct RunCurves {
    /// Legend label (directory name).
    pub label: String,
    /// Environment steps.
    pub steps: Vec<f64>,
    /// The four panels' series, in Fig. 4 order.
    pub series: [Vec<f64>; 4],
    /// Periodic evaluations of the mean policy `(env steps, value)` per panel (empty where none).
    pub eval: [Vec<(f64, f64)>; 4],
}

/// The evaluation column drawn on each panel, if any.
pub const PANEL_EVAL: [Option<&str>; 4] = [None, None, Some("eval_success_rate"), Some("eval_collision_rate")];

/// Columns plotted, with panel titles.
pub const PANELS: [(&str, &str); 4] = [
    ("mean_return", "(a) Mean reward"),
    ("entropy", "(b) Policy entropy"),
    ("success_rate", "(c) Success rate"),
    ("collision_rate", "(d) Collision rate"),
];

/// Read `metrics.csv` of a run directory.
pub fn read_run(dir: &Path) -> Result<RunCurves, PlotError> {
    let path = dir.join(files::METRICS);
    let err = |reason: String| PlotError::Metrics { path: path.clone(), reason };
    let text = std::fs::read_to_string(&path).map_err(|e| err(e.to_string()))?;
    let table = MetricsCsv::parse(&text).map_err(err)?;
    let col = |name: &str| table.column(name).ok_or_else(|| err(format!("no column `{name}`")));
    let steps = col("env_steps")?;
    let series = [col(PANELS[0].0)?, col(PANELS[1].0)?, col(PANELS[2].0)?, col(PANELS[3].0)?];
    // Runs from before the periodic evaluation have no such columns, and rows between evaluations leave
    // them blank: nothing to draw there.
    let eval = PANEL_EVAL.map(|c| {
        c.and_then(|name| table.column(name)).map_or_else(Vec::new, |ys| {
            steps.iter().zip(ys).filter(|(_, y)| y.is_finite()).map(|(&x, y)| (x, y)).collect()
        })
    });
    let label = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| dir.display().to_string());
    Ok(RunCurves { label, steps, series, eval })
}

/// Draw the four panels for `runs` into the SVG file `out`.
pub fn plot_runs(runs: &[PathBuf], out: &Path) -> Result<(), PlotError> {
    let curves = runs.iter().map(|r| read_run(r)).collect::<Result<Vec<_>, _>>()?;
    draw(&curves, out)
}

fn bounds(curves: &[RunCurves], k: usize) -> (f64, f64, f64, f64) {
    let mut xmax: f64 = 1.0;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for c in curves {
        for (x, y) in c.steps.iter().zip(&c.series[k]).chain(c.eval[k].iter().map(|(x, y)| (x, y))) {
            if x.is_finite() {
                xmax = xmax.max(*x);
            }
            if y.is_finite() {
                lo = lo.min(*y);
                hi = hi.max(*y);
            }
        }
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        hi = lo + 1.0;
    }
    let pad = 0.05 * (hi - lo);
    (0.0, xmax, lo - pad, hi + pad)
}

fn draw(curves: &[RunCurves], out: &Path) -> Result<(), PlotError> {
    let derr = |e: String| PlotError::Draw { path: out.to_path_buf(), reason: e };
    let root = SVGBackend::new(out, (1200, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| derr(e.to_string()))?;
    let areas = root.split_evenly((2, 2));
    for (k, area) in areas.iter().enumerate() {
        let (x0, x1, y0, y1) = bounds(curves, k);
        let mut chart = ChartBuilder::on(area)
            .caption(PANELS[k].1, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| derr(e.to_string()))?;
        chart
            .configure_mesh()
            .x_desc("env steps")
            .x_label_formatter(&|v| format!("{:.2e}", v))
            .draw()
            .map_err(|e| derr(e.to_string()))?;
        for (i, c) in curves.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let pts: Vec<(f64, f64)> = c
                .steps
                .iter()
                .zip(&c.series[k])
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .map(|(&x, &y)| (x, y))
                .collect();
            chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(|e| derr(e.to_string()))?
                .label(c.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            let ev: Vec<(f64, f64)> = c.eval[k].iter().copied().filter(|(x, _)| x.is_finite()).collect();
            if !ev.is_empty() {
                chart
                    .draw_series(DashedLineSeries::new(ev.clone(), 6, 4, color.stroke_width(2)))
                    .map_err(|e| derr(e.to_string()))?;
                chart
                    .draw_series(ev.into_iter().map(|p| Circle::new(p, 3, color.filled())))
                    .map_err(|e| derr(e.to_string()))?;
            }
        }
        if curves.iter().any(|c| !c.eval[k].is_empty()) {
            let note = "dashed, dots: the mean policy on the validation episodes (eval_every)";
            area.draw(&Text::new(note, (70, 40), ("sans-serif", 13).into_font().color(&BLACK.mix(0.7))))
                .map_err(|e| derr(e.to_string()))?;
        }
        if k == 0 {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| derr(e.to_string()))?;
        }
    }
    root.present().map_err(|e| derr(e.to_string()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlays_two_runs_into_svg() {
        let dir = tempfile::tempdir().unwrap();
        for (name, off) in [("a", 0.0), ("b", 0.5)] {
            let d = dir.path().join(name);
            std::fs::create_dir_all(&d).unwrap();
            let mut s = String::from("iteration,env_steps,mean_return,entropy,success_rate,collision_rate\n");
            for i in 0..5 {
                s += &format!(
                    "{i},{},{},{},{},{}\n",
                    i * 1000,
                    i as f64 + off,
                    2.8 - 0.1 * i as f64,
                    0.2 * i as f64,
                    0.1
                );
            }
            std::fs::write(d.join(files::METRICS), s).unwrap();
        }
        let out = dir.path().join("fig.svg");
        plot_runs(&[dir.path().join("a"), dir.path().join("b")], &out).unwrap();
        let svg = std::fs::read_to_string(&out).unwrap();
        assert!(
            svg.contains("<svg") && svg.contains("Success rate") && svg.matches("<polyline").count() >= 8,
            "{}",
            &svg[..200.min(svg.len())]
        );
        let e = plot_runs(&[dir.path().join("missing")], &out).unwrap_err().to_string();
        assert!(e.contains("metrics.csv"), "{e}");
    }
}
