//! The results page's generated part and how it is kept apart from the hand-written rest.
//!
//! The generated part lies between two marker lines, [`BEGIN`] and [`END`], or, for a page that
//! holds several experiments, a pair named by each experiment's section ([`Markers::section`]:
//! `<!-- generated: figure3 begin -->` and `<!-- generated: figure3 end -->`). `cgps experiment`
//! replaces what is between them and leaves every byte outside them unchanged, so the page's
//! hand-written sections (its introduction, "Shipped configs", the discussion) can sit above
//! and below the generated part and are never touched. A marker counts only as a whole line
//! (a trailing `\r` allowed), so prose may name the markers inline.
//!
//! A page that does not exist yet is created: a title, a note on the markers, and the
//! generated part between them. A page that exists without exactly one [`BEGIN`] line followed
//! by exactly one [`END`] line is an error, and is left as it is: which of its text is
//! hand-written cannot be told, and guessing could lose some. `cgps experiment` checks this
//! before it trains anything ([`check`]) and again when it writes ([`write`]), since the page
//! may be edited while the grid runs.

use std::fmt;
use std::io::ErrorKind;
use std::ops::Range;
use std::path::Path;

use anyhow::Context;

/// The line that opens the generated part.
pub const BEGIN: &str = "<!-- generated: begin -->";
/// The line that closes the generated part.
pub const END: &str = "<!-- generated: end -->";

/// The two marker lines of one generated part.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Markers {
    /// The line that opens it.
    pub begin: String,
    /// The line that closes it.
    pub end: String,
}

impl Default for Markers {
    /// [`BEGIN`] and [`END`]: the page's one generated part.
    fn default() -> Self {
        Self { begin: BEGIN.into(), end: END.into() }
    }
}

impl Markers {
    /// The markers of the generated part named `name`, one of several in a page.
    pub fn section(name: &str) -> Self {
        Self {
            begin: format!("<!-- generated: {name} begin -->"),
            end: format!("<!-- generated: {name} end -->"),
        }
    }

    /// The markers of an experiment's part: its section's if it names one, else the default.
    pub fn for_section(name: Option<&str>) -> Self {
        name.map_or_else(Self::default, Self::section)
    }
}

/// What a page created from nothing says above its generated part.
const NEW_PAGE_HEAD: &str = "\
# Results

The part of this page between the lines `<!-- generated: begin -->` and
`<!-- generated: end -->` is written by `cgps experiment`, which replaces it on every run.
Everything outside it is written by hand, and the command keeps it byte for byte.
";

/// Why the generated part of a page cannot be found, or a generated text cannot go in one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum MarkerError {
    /// The page has no line that is this marker.
    Missing(String),
    /// The page has this marker on more than one line (the count).
    Repeated(String, usize),
    /// The closing line comes before the opening one (the markers).
    OutOfOrder(Markers),
    /// The generated text itself holds a marker line, so the page it makes would not have
    /// one generated part.
    InGenerated,
}

impl fmt::Display for MarkerError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let how = |begin: &str, end: &str| {
            format!(
                "the generated part goes between a line `{begin}` and a line `{end}`, and the \
                 text outside them is kept as written"
            )
        };
        // The marker named is the one the message is about; its partner is the same pair's.
        let pair = |m: &str| {
            if m.ends_with("end -->") {
                (m.replacen("end -->", "begin -->", 1), m.to_string())
            } else {
                (m.to_string(), m.replacen("begin -->", "end -->", 1))
            }
        };
        match self {
            MarkerError::Missing(m) => {
                let (b, e) = pair(m);
                write!(f, "no line `{m}`: {}", how(&b, &e))
            }
            MarkerError::Repeated(m, n) => {
                let (b, e) = pair(m);
                write!(f, "{n} lines `{m}`, one expected: {}", how(&b, &e))
            }
            MarkerError::OutOfOrder(m) => write!(
                f,
                "the line `{}` comes before `{}`: {}",
                m.end,
                m.begin,
                how(&m.begin, &m.end)
            ),
            MarkerError::InGenerated => write!(f, "the generated text holds a marker line"),
        }
    }
}

impl std::error::Error for MarkerError {}

/// The byte ranges of the lines of `text` that are `marker`, each with its line ending.
fn marker_lines(text: &str, marker: &str) -> Vec<Range<usize>> {
    let mut found = Vec::new();
    let mut start = 0;
    for line in text.split_inclusive('\n') {
        if line.trim_end_matches('\n').trim_end_matches('\r') == marker {
            found.push(start..start + line.len());
        }
        start += line.len();
    }
    found
}

/// The one line that is `marker` in `page`.
fn one_marker(page: &str, marker: &str) -> Result<Range<usize>, MarkerError> {
    let mut lines = marker_lines(page, marker);
    match lines.len() {
        0 => Err(MarkerError::Missing(marker.into())),
        1 => Ok(lines.remove(0)),
        n => Err(MarkerError::Repeated(marker.into(), n)),
    }
}

/// The generated part of `page`: from just after the opening line to the start of the
/// closing line.
fn generated_span(page: &str, markers: &Markers) -> Result<Range<usize>, MarkerError> {
    let begin = one_marker(page, &markers.begin)?;
    let end = one_marker(page, &markers.end)?;
    if end.start < begin.end {
        return Err(MarkerError::OutOfOrder(markers.clone()));
    }
    Ok(begin.end..end.start)
}

/// Whether `text` holds a line that opens or closes any generated part.
fn holds_a_marker_line(text: &str) -> bool {
    text.split_inclusive('\n').any(|line| {
        let line = line.trim_end_matches('\n').trim_end_matches('\r');
        line.starts_with("<!-- generated: ")
            && (line.ends_with("begin -->") || line.ends_with("end -->"))
    })
}

/// `page` with its generated part (between `markers`) replaced by `generated`, every byte
/// outside the markers unchanged. Between the markers goes a blank line, `generated` without
/// its leading and trailing newlines, and a blank line, so the same `generated` always gives
/// the same page. A generated text may not hold any part's marker line.
pub fn splice(page: &str, markers: &Markers, generated: &str) -> Result<String, MarkerError> {
    if holds_a_marker_line(generated) {
        return Err(MarkerError::InGenerated);
    }
    let span = generated_span(page, markers)?;
    let body = generated.trim_matches('\n');
    Ok(format!("{}\n{body}\n\n{}", &page[..span.start], &page[span.end..]))
}

/// A page made from nothing: a title, a note on the markers, and `generated` between them.
pub fn new_page(markers: &Markers, generated: &str) -> Result<String, MarkerError> {
    let Markers { begin, end } = markers;
    splice(&format!("{NEW_PAGE_HEAD}\n{begin}\n{end}\n"), markers, generated)
}

/// Errors unless the page at `path` has its generated part marked, or does not exist yet.
pub fn check(path: &Path, markers: &Markers) -> anyhow::Result<()> {
    match std::fs::read_to_string(path) {
        Ok(page) => {
            generated_span(&page, markers).map(drop).with_context(|| format!("{}", path.display()))
        }
        Err(e) if e.kind() == ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// Writes `generated` into the page at `path` (see [`splice`]), or creates the page if there
/// is none. The new page goes to a file beside it first and then replaces it, so an
/// interrupted write leaves the old page whole.
pub fn write(path: &Path, markers: &Markers, generated: &str) -> anyhow::Result<()> {
    let page = match std::fs::read_to_string(path) {
        Ok(page) => splice(&page, markers, generated),
        Err(e) if e.kind() == ErrorKind::NotFound => new_page(markers, generated),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    }
    .with_context(|| format!("{}", path.display()))?;
    let mut staging = path.as_os_str().to_owned();
    staging.push(".new");
    std::fs::write(&staging, page).with_context(|| format!("writing {}", path.display()))?;
    std::fs::rename(&staging, path).with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A page with hand-written text above and below the markers, naming them inline too.
    const PAGE: &str = "# Title\r\n\r\nIntro naming `<!-- generated: begin -->` inline.\n\n\
        <!-- generated: begin -->\nold table\n<!-- generated: end -->\n\n\
        ## Shipped configs\n\n| a | b |\n\n## Discussion\n\nTrailing text without a newline";

    fn outside(page: &str) -> (&str, &str) {
        let span = generated_span(page, &Markers::default()).expect("marked");
        (&page[..span.start], &page[span.end..])
    }

    #[test]
    fn writing_twice_gives_the_same_page() {
        let once = splice(PAGE, &Markers::default(), "| t | m |\n|---|---|\n\n## Plots\n\n")
            .expect("spliced");
        let twice = splice(&once, &Markers::default(), "| t | m |\n|---|---|\n\n## Plots\n\n")
            .expect("spliced");
        assert_eq!(once, twice);
        assert!(once.contains("<!-- generated: begin -->\n\n| t | m |"), "{once}");
        assert!(once.contains("## Plots\n\n<!-- generated: end -->\n"), "{once}");
        assert!(!once.contains("old table"), "{once}");
    }

    #[test]
    fn hand_written_text_around_the_generated_part_survives_byte_for_byte() {
        let (above, below) = outside(PAGE);
        for generated in ["new table\n", "", "\n\n\nlonger\n\ngenerated\ntext\n\n\n"] {
            let page = splice(PAGE, &Markers::default(), generated).expect("spliced");
            assert_eq!(outside(&page), (above, below), "{page:?}");
            assert!(page.starts_with("# Title\r\n\r\nIntro naming"));
            assert!(page.ends_with("## Discussion\n\nTrailing text without a newline"));
        }
    }

    #[test]
    fn a_page_without_its_markers_in_order_is_an_error() {
        let cases = [
            ("# Results\n\n| table |\n\n## Discussion\n", MarkerError::Missing(BEGIN.into())),
            ("intro\n<!-- generated: begin -->\ntable\n", MarkerError::Missing(END.into())),
            (
                "<!-- generated: begin -->\n<!-- generated: end -->\n<!-- generated: begin -->\n",
                MarkerError::Repeated(BEGIN.into(), 2),
            ),
            (
                "<!-- generated: end -->\ntable\n<!-- generated: begin -->\n",
                MarkerError::OutOfOrder(Markers::default()),
            ),
            (
                "text `<!-- generated: begin -->` <!-- generated: end -->\n",
                MarkerError::Missing(BEGIN.into()),
            ),
        ];
        for (page, want) in cases {
            assert_eq!(splice(page, &Markers::default(), "table\n"), Err(want), "{page:?}");
        }
        let message = MarkerError::Missing(BEGIN.into()).to_string();
        assert!(message.contains(BEGIN) && message.contains(END), "{message}");
        let message = MarkerError::Missing(Markers::section("figure3").end).to_string();
        assert!(message.contains("`<!-- generated: figure3 begin -->`"), "{message}");
    }

    #[test]
    fn each_section_of_a_page_is_replaced_alone() {
        let page = "# R\n<!-- generated: begin -->\nfig 1\n<!-- generated: end -->\n\
            ## Figure 3\n<!-- generated: figure3 begin -->\nold 3\n<!-- generated: figure3 end -->\n\
            By hand.\n<!-- generated: figure4 begin -->\nold 4\n<!-- generated: figure4 end -->\n";
        let three = Markers::section("figure3");
        let once = splice(page, &three, "new 3\n").expect("spliced");
        assert_eq!(once, page.replace("\nold 3\n", "\n\nnew 3\n\n"));
        let both = splice(&once, &Markers::for_section(None), "new 1").expect("spliced");
        assert!(both.contains("new 3") && both.contains("new 1") && both.contains("old 4"));
        let e = splice(page, &Markers::section("figure5"), "x").expect_err("no such part");
        assert_eq!(e, MarkerError::Missing("<!-- generated: figure5 begin -->".into()));
        let e = splice(page, &three, "<!-- generated: figure4 end -->\n").expect_err("marker");
        assert_eq!(e, MarkerError::InGenerated);
    }

    #[test]
    fn generated_text_holding_a_marker_line_is_refused() {
        let generated = format!("note\n{END}\nmore\n");
        assert_eq!(splice(PAGE, &Markers::default(), &generated), Err(MarkerError::InGenerated));
        assert!(splice(PAGE, &Markers::default(), &format!("inline {END} is fine\n")).is_ok());
    }

    #[test]
    fn the_shipped_results_page_keeps_its_hand_written_sections_outside_the_generated_part() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/RESULTS.md");
        let page = std::fs::read_to_string(&path).expect("docs/RESULTS.md");
        let span =
            generated_span(&page, &Markers::default()).expect("docs/RESULTS.md has its markers");
        let inside = &page[span.clone()];
        assert!(inside.contains("| task | method | success |"), "the table is generated");
        for heading in ["## Shipped configs\n", "## Discussion\n"] {
            assert!(page[span.end..].contains(heading), "{heading:?} is hand-written");
            assert!(!inside.contains(heading), "{heading:?} is not in the generated part");
        }
        // In the form `splice` writes, so a regeneration changes nothing outside the markers.
        assert_eq!(splice(&page, &Markers::default(), inside).expect("spliced"), page);
    }

    #[test]
    fn a_missing_page_is_created_with_its_markers_and_then_kept() {
        let dir =
            std::env::temp_dir().join(format!("cgps-generated-{}-{}", std::process::id(), line!()));
        std::fs::create_dir_all(&dir).expect("scratch dir");
        let path = dir.join("RESULTS.md");
        let _ = std::fs::remove_file(&path);
        check(&path, &Markers::default()).expect("a missing page is fine");
        write(&path, &Markers::default(), "first table\n").expect("created");
        let created = std::fs::read_to_string(&path).expect("written");
        assert!(created.starts_with(NEW_PAGE_HEAD), "{created}");
        assert!(created.ends_with(&format!("{BEGIN}\n\nfirst table\n\n{END}\n")), "{created}");
        check(&path, &Markers::default()).expect("the created page is marked");

        let edited = format!("{created}\n## Discussion\n\nBy hand.\n");
        std::fs::write(&path, &edited).expect("edited");
        write(&path, &Markers::default(), "second table\n").expect("rewritten");
        let rewritten = std::fs::read_to_string(&path).expect("written");
        assert_eq!(rewritten, edited.replace("first table", "second table"));
        assert!(!dir.join("RESULTS.md.new").exists(), "the staging file is renamed away");

        let unmarked = "# Results\n\nBy hand only.\n";
        std::fs::write(&path, unmarked).expect("unmarked");
        assert!(check(&path, &Markers::default()).is_err());
        let e = write(&path, &Markers::default(), "table\n").expect_err("no markers");
        assert!(format!("{e:#}").contains(BEGIN), "{e:#}");
        assert_eq!(std::fs::read_to_string(&path).expect("kept"), unmarked);
        std::fs::remove_dir_all(&dir).expect("cleaned up");
    }
}
