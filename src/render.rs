//! PNG copies of our SVG pictures (briefing plans, power charts, calibration
//! reports), rendered with `resvg` using the machine's own fonts. A picture
//! whose text could not be drawn is refused rather than written half-blank.

use std::path::Path;

/// Sans-serif families tried, in order, for the SVGs' generic `sans-serif`.
const SANS: [&str; 6] =
    ["DejaVu Sans", "Liberation Sans", "Noto Sans", "FreeSans", "Helvetica", "Arial"];

/// Why a PNG could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no fonts found on this machine, so the picture's text cannot be drawn \
         (install one, e.g. `apt install fonts-dejavu-core`); the SVG is complete"
    )]
    NoFonts,
    #[error("the SVG could not be read back for rendering: {0}")]
    Svg(String),
    #[error("a {0}×{1} px picture is too large or empty to render")]
    Size(u32, u32),
    #[error("PNG encoding failed: {0}")]
    Encode(String),
}

/// Renders SVG text to PNG bytes at `scale` × its own size.
pub fn svg_to_png(svg: &str, scale: f32) -> Result<Vec<u8>, RenderError> {
    let mut opt = resvg::usvg::Options::default();
    let db = opt.fontdb_mut();
    db.load_system_fonts();
    if db.is_empty() {
        return Err(RenderError::NoFonts);
    }
    let family = SANS
        .iter()
        .find(|f| db.faces().any(|face| face.families.iter().any(|(n, _)| n == *f)))
        .map(|f| f.to_string())
        .or_else(|| db.faces().next().and_then(|f| f.families.first().map(|(n, _)| n.clone())));
    if let Some(family) = family {
        db.set_sans_serif_family(family.clone());
        opt.font_family = family;
    }
    let tree =
        resvg::usvg::Tree::from_str(svg, &opt).map_err(|e| RenderError::Svg(e.to_string()))?;
    let size = tree.size();
    let (w, h) = ((size.width() * scale).ceil() as u32, (size.height() * scale).ceil() as u32);
    // 16k × 16k is far beyond any briefing picture; refuse rather than allocate gigabytes.
    if w == 0 || h == 0 || w > 16_384 || h > 16_384 {
        return Err(RenderError::Size(w, h));
    }
    let mut pixmap = resvg::tiny_skia::Pixmap::new(w, h).ok_or(RenderError::Size(w, h))?;
    pixmap.fill(resvg::tiny_skia::Color::WHITE);
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::from_scale(scale, scale),
        &mut pixmap.as_mut(),
    );
    pixmap.encode_png().map_err(|e| RenderError::Encode(e.to_string()))
}

/// Writes `svg` to `path`: as the SVG text itself, or rendered when the
/// path ends in `.png` (at twice the SVG's size, crisp when printed).
pub fn write_picture(path: &Path, svg: &str) -> anyhow::Result<()> {
    let ext = path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase());
    let is_png = match ext.as_deref() {
        Some("png") => true,
        Some("svg") => false,
        _ => anyhow::bail!(
            "{}: the picture's format comes from its extension: use .svg or .png",
            path.display()
        ),
    };
    let bytes = if is_png {
        svg_to_png(svg, 2.0).map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", path.display()))?
    } else {
        svg.as_bytes().to_vec()
    };
    std::fs::write(path, bytes).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_a_filled_square_where_the_svg_puts_it() {
        let svg = r##"<svg xmlns="http://www.w3.org/2000/svg" width="20" height="10">
            <rect x="10" y="0" width="10" height="10" fill="#ff0000"/></svg>"##;
        let png = svg_to_png(svg, 1.0).expect("renders");
        let img = resvg::tiny_skia::Pixmap::decode_png(&png).expect("decodes");
        assert_eq!((img.width(), img.height()), (20, 10));
        let px = |x: u32, y: u32| img.pixel(x, y).expect("inside");
        assert_eq!((px(15, 5).red(), px(15, 5).green()), (255, 0), "red half");
        assert_eq!((px(5, 5).red(), px(5, 5).green()), (255, 255), "white half");
    }

    #[test]
    fn a_broken_svg_is_an_error_not_a_panic() {
        assert!(matches!(svg_to_png("<svg", 1.0), Err(RenderError::Svg(_) | RenderError::NoFonts)));
    }
}
