use std::sync::OnceLock;

use plotters::style::FontStyle;

use super::PlotError;

/// The family every text style of this module asks for; plotters resolves
/// `FontFamily::SansSerif` to the same name, so default styles work too.
pub(crate) const FAMILY: &str = "sans-serif";

// Embedded so that rendering works on machines without any font package.
const DEJAVU_SANS: &[u8] = include_bytes!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/fonts/DejaVuSans.ttf"
));

/// Registers the embedded font once per process; later calls are free.
pub(crate) fn ensure_registered() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}
