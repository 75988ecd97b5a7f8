//! PNG figures written by the CLI: the trajectory panel, SCP convergence
//! histories and the reachability figures of the paper.
//!
//! Every public function takes plain data and writes one PNG. Non-finite
//! samples are skipped (a line is broken where they occur) and empty inputs
//! give an empty but labelled figure, so a failed or partial run can still be
//! plotted. Text uses an embedded DejaVu Sans, so no system font library or
//! font package is needed.

mod axis;
mod convergence;
mod cost;
mod error;
mod font;
mod geometry;
mod reach;
mod render;
mod theme;
mod trajectory;

pub use convergence::convergence;
pub use cost::cost_per_result;
pub use error::PlotError;
pub use reach::{
    expansion_routes, hull_projections, subproblem_histogram, volume_comparison, volume_history,
    ReachPlotData, VolumeSample,
};
pub use trajectory::{trajectory_panel, PathLimits, TrajectorySeries};

#[cfg(test)]
mod test_support;

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::test_support::{
        png_header_size, sample_limits, sample_reach, sample_series, temp_png,
    };
    use super::*;

    type Writer<'a> = Box<dyn Fn(&std::path::Path) -> Result<(), PlotError> + 'a>;

    /// Writes every figure from realistic data, checks each file is a PNG of
    /// the figure's size with real content, and that it renders quickly.
    /// Set IGNITION_KEEP_PLOTS=1 to keep the files for a look.
    #[test]
    fn every_figure_writes_a_png_quickly() {
        let series = [
            sample_series("min-fuel", 1.0),
            sample_series("min-time", 0.8),
        ];
        let reach = sample_reach();
        let runs = vec![(
            "min-fuel".to_owned(),
            vec![2.6e6, 6.7e5, 2.3e5, 7.2e4, 900.0, 1.0],
        )];
        let reference = vec![("reference".to_owned(), vec![2.5e6, 5e5, 1e4, 50.0, 7.0])];
        let volumes = vec![
            ("random directions".to_owned(), reach.volume_history.clone()),
            (
                "facet normals".to_owned(),
                reach
                    .volume_history
                    .iter()
                    .map(|&(i, t, v)| (i, t * 1.1, v * 1.2))
                    .collect(),
            ),
        ];
        let figures: Vec<(&str, (u32, u32), Writer)> = vec![
            (
                "trajectory",
                (1800, 1200),
                Box::new(|p| trajectory_panel(p, &series, &sample_limits())),
            ),
            (
                "convergence",
                (1200, 800),
                Box::new(|p| convergence(p, &runs, &reference)),
            ),
            (
                "hull",
                (1800, 760),
                Box::new(|p| hull_projections(p, &reach)),
            ),
            (
                "routes",
                (1800, 760),
                Box::new(|p| expansion_routes(p, &reach)),
            ),
            (
                "volume",
                (1600, 700),
                Box::new(|p| volume_history(p, &reach)),
            ),
            (
                "volume-comparison",
                (1600, 700),
                Box::new(|p| volume_comparison(p, &volumes)),
            ),
            (
                "runtimes",
                (1200, 800),
                Box::new(|p| subproblem_histogram(p, &reach)),
            ),
        ];
        let keep = std::env::var_os("IGNITION_KEEP_PLOTS").is_some();
        for (name, size, write) in &figures {
            let path = temp_png(name);
            let start = Instant::now();
            write(&path).unwrap();
            let elapsed = start.elapsed();
            eprintln!("{name}: {:.3} s, {}", elapsed.as_secs_f64(), path.display());
            assert_eq!(png_header_size(&path), *size, "{name}");
            // A blank white PNG of this size compresses to a few kB.
            let bytes = std::fs::metadata(&path).unwrap().len();
            assert!(bytes > 20_000, "{name}: only {bytes} bytes");
            // Generous against a loaded machine; the target is < 0.5 s.
            assert!(elapsed < Duration::from_secs(3), "{name} took {elapsed:?}");
            if !keep {
                std::fs::remove_file(&path).unwrap();
            }
        }
    }

    #[test]
    fn empty_inputs_still_give_labelled_figures() {
        let empty = ReachPlotData::default();
        let writers: Vec<Writer> = vec![
            Box::new(|p| trajectory_panel(p, &[], &sample_limits())),
            Box::new(|p| trajectory_panel(p, &[TrajectorySeries::default()], &sample_limits())),
            Box::new(|p| hull_projections(p, &empty)),
            Box::new(|p| expansion_routes(p, &empty)),
            Box::new(|p| volume_history(p, &empty)),
            Box::new(|p| volume_comparison(p, &[])),
            Box::new(|p| subproblem_histogram(p, &empty)),
        ];
        for write in writers {
            let path = temp_png("empty");
            write(&path).unwrap();
            let bytes = std::fs::metadata(&path).unwrap().len();
            // Titles, axes and tick labels are there even without data.
            assert!(bytes > 5_000, "only {bytes} bytes");
            std::fs::remove_file(&path).unwrap();
        }
    }
}
