//! A font for plot text. plotters' `ab_glyph` backend draws text only with a
//! font registered at run time; uvo ships none, so it loads one from the
//! system (Debian: `fonts-dejavu-core`, installed by `tools/setup-and-run.sh`
//! and `.ci/run`) or from `UVO_FONT=/path/to/font.ttf`. Without one the plots
//! are still drawn, without text.

use std::path::PathBuf;
use std::sync::OnceLock;

/// The family name plots ask for.
pub const FAMILY: &str = "sans-serif";

/// Where common systems keep a plain sans-serif TrueType font.
const CANDIDATES: [&str; 8] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu-sans-fonts/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
    "/usr/local/share/fonts/DejaVuSans.ttf",
    "/System/Library/Fonts/Supplemental/Arial.ttf",
    "C:\\Windows\\Fonts\\arial.ttf",
];

static LOADED: OnceLock<Option<PathBuf>> = OnceLock::new();

fn try_register(path: PathBuf) -> Option<PathBuf> {
    let bytes = std::fs::read(&path).ok()?;
    // plotters keeps a 'static reference: the font lives for the process.
    let leaked: &'static [u8] = Box::leak(bytes.into_boxed_slice());
    plotters::style::register_font(FAMILY, plotters::style::FontStyle::Normal, leaked).ok()?;
    Some(path)
}

/// Registers a font once per process; returns the file used, or `None` when
/// no usable font exists (plots then carry no text).
pub fn ensure_font() -> Option<PathBuf> {
    LOADED
        .get_or_init(|| {
            if let Some(p) = std::env::var_os("UVO_FONT") {
                return try_register(PathBuf::from(p));
            }
            CANDIDATES
                .iter()
                .find_map(|c| try_register(PathBuf::from(c)))
        })
        .clone()
}
