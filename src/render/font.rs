//! The one font of every picture spmhd draws (renders, `spmhd bench` plots): DejaVu
//! Sans as the `dejavu` crate embeds it, rasterised by plotters' ab_glyph, so that no
//! system font, fontconfig or freetype is needed on a fresh machine.

use std::sync::Once;

use plotters::style::{register_font, FontStyle};

/// The family name the pictures ask for; registered once with the embedded font.
pub const FONT: &str = "sans-serif";

pub fn register_embedded_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are DejaVu Sans as shipped; a failure would be a broken crate, and
        // it would only show as missing text, so it is not worth failing a picture for.
        let _ = register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}
