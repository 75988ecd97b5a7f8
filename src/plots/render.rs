//! From a figure description to a PNG file.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{font, PlotError};

/// What drawing on a backend `DB` can fail with.
pub(crate) type DrawResult<T, DB> =
    Result<T, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A figure that can draw itself on any backend: a PNG file in production,
/// an in-memory pixel buffer in the tests.
pub(crate) trait Figure {
    /// Width and height in pixels.
    fn size(&self) -> (u32, u32);
    /// Draws onto a white root area of `size()` pixels.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<(), DB>;
}

fn check_png_path(path: &Path) -> Result<(), PlotError> {
    let is_png = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    if is_png {
        Ok(())
    } else {
        Err(PlotError::invalid(
            "path",
            path.display(),
            "the output file name must end in .png",
        ))
    }
}

/// Renders `figure` and writes it to `path` as PNG.
pub(crate) fn write_png(path: &Path, figure: &impl Figure) -> Result<(), PlotError> {
    check_png_path(path)?;
    font::ensure_registered()?;
    let render_error = |message: String| PlotError::Render {
        path: path.to_path_buf(),
        message,
    };
    let root = BitMapBackend::new(path, figure.size()).into_drawing_area();
    root.fill(&WHITE).map_err(|e| render_error(e.to_string()))?;
    figure
        .draw(&root)
        .map_err(|e| render_error(e.to_string()))?;
    root.present().map_err(|e| render_error(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::test_support::{png_header_size, temp_png};

    struct Blank;

    impl Figure for Blank {
        fn size(&self) -> (u32, u32) {
            (64, 32)
        }
        fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<(), DB> {
            root.draw(&Rectangle::new([(0, 0), (10, 10)], BLACK.filled()))
        }
    }

    #[test]
    fn only_png_file_names_are_accepted() {
        let err = write_png(Path::new("figure.jpg"), &Blank).unwrap_err();
        match err {
            PlotError::InvalidInput { field, value, .. } => {
                assert_eq!(field, "path");
                assert_eq!(value, "figure.jpg");
            }
            other => panic!("unexpected error {other}"),
        }
        assert!(write_png(Path::new("figure"), &Blank).is_err());
    }

    #[test]
    fn missing_output_folder_is_a_render_error() {
        let path = std::env::temp_dir()
            .join(format!("ignition-plots-missing-{}", std::process::id()))
            .join("nested")
            .join("figure.png");
        let err = write_png(&path, &Blank).unwrap_err();
        assert!(matches!(err, PlotError::Render { .. }), "{err}");
    }

    #[test]
    fn written_file_is_a_png_of_the_figure_size() {
        let path = temp_png("blank");
        write_png(&path, &Blank).unwrap();
        assert_eq!(png_header_size(&path), (64, 32));
        std::fs::remove_file(&path).unwrap();
    }
}
