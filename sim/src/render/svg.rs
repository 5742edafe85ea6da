//! A small SVG writer: a document of fixed size on a white ground, elements written with
//! coordinates rounded to 0.1 px, and text escaped for XML.

use std::fmt::Write as _;

/// Horizontal alignment of a text.
#[derive(Debug, Clone, Copy)]
pub(super) enum Anchor {
    Start,
    Middle,
    End,
}

impl Anchor {
    fn as_str(self) -> &'static str {
        match self {
            Anchor::Start => "start",
            Anchor::Middle => "middle",
            Anchor::End => "end",
        }
    }
}

/// An SVG document being written.
pub(super) struct Svg {
    out: String,
}

impl Svg {
    /// A `width` × `height` px document with a white background and the labels' font.
    pub(super) fn new(width: f64, height: f64) -> Self {
        let mut out = String::new();
        let _ = writeln!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width:.0}" height="{height:.0}" viewBox="0 0 {width:.1} {height:.1}" font-family="sans-serif" font-size="12">"#
        );
        out.push_str("<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n");
        Self { out }
    }

    /// Appends markup as is (an element the helpers do not cover, or an animation child).
    pub(super) fn raw(&mut self, markup: &str) {
        self.out.push_str(markup);
    }

    /// A line from `a` to `b`; `style` holds its presentation attributes.
    pub(super) fn line(&mut self, a: (f64, f64), b: (f64, f64), style: &str) {
        let _ = writeln!(
            self.out,
            r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" {style}/>"#,
            a.0, a.1, b.0, b.1
        );
    }

    /// A text at `(x, y)` (the baseline); `style` holds its presentation attributes.
    pub(super) fn text(&mut self, (x, y): (f64, f64), anchor: Anchor, style: &str, text: &str) {
        let _ = writeln!(
            self.out,
            r#"<text x="{x:.1}" y="{y:.1}" text-anchor="{}" {style}>{}</text>"#,
            anchor.as_str(),
            escape(text)
        );
    }

    /// A polyline (`closed`: a polygon) through `points`.
    pub(super) fn path(&mut self, points: &[(f64, f64)], closed: bool, style: &str) {
        let tag = if closed { "polygon" } else { "polyline" };
        let _ = writeln!(self.out, r#"<{tag} points="{}" {style}/>"#, points_attr(points));
    }

    /// Opens a group; `attrs` are its attributes.
    pub(super) fn open_group(&mut self, attrs: &str) {
        let _ = writeln!(self.out, "<g {attrs}>");
    }

    /// Closes the innermost group.
    pub(super) fn close_group(&mut self) {
        self.out.push_str("</g>\n");
    }

    /// The finished document.
    pub(super) fn finish(mut self) -> String {
        self.out.push_str("</svg>\n");
        self.out
    }
}

/// `x,y x,y …` with 0.1 px precision.
pub(super) fn points_attr(points: &[(f64, f64)]) -> String {
    let mut s = String::new();
    for (i, (x, y)) in points.iter().enumerate() {
        let _ = write!(s, "{}{x:.1},{y:.1}", if i == 0 { "" } else { " " });
    }
    s
}

/// `text` with the XML special characters replaced by entities.
pub(super) fn escape(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&apos;"),
            c => s.push(c),
        }
    }
    s
}
