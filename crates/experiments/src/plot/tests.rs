//! Tests of the pictures: real files, their sizes and contents.

use super::panels::{
    clip_polygon, clip_polyline, curve_colour, interpolate, legend_position, panel_ranges, zoom_range,
};
use super::policy_map::PolicyFigure;
use super::*;
use action_transfer::gridworld::Map;
use action_transfer::gridworld::{CellKind, GridLayout};
use plotters::style::FontTransform;
use plotters::style::text_anchor::{HPos, Pos, VPos};

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];

/// Width and height from a PNG's IHDR chunk.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(bytes.len() > 24, "PNG too short");
    assert_eq!(bytes[..8], PNG_SIGNATURE, "not a PNG");
    assert_eq!(&bytes[12..16], b"IHDR");
    let be = |r: std::ops::Range<usize>| u32::from_be_bytes(bytes[r].try_into().unwrap());
    (be(16..20), be(20..24))
}

fn layout(text: &str) -> GridLayout {
    GridLayout::new(&Map::parse(text, false).unwrap())
}

/// Values rising towards the goal; arrows cycling through all directions.
fn policy(layout: &GridLayout) -> (Vec<f64>, Vec<Option<(usize, f64)>>) {
    let n = layout.n_states();
    let values = (0..n).map(|s| s as f64 * 0.3 - 1.0).collect();
    let actions = (0..n)
        .map(|s| match layout.kind_of(s) {
            CellKind::Empty => Some((s % 4, 0.55 + 0.1 * (s % 3) as f64)),
            _ => None,
        })
        .collect();
    (values, actions)
}

fn curve(name: &str, n: usize, scale: f64) -> Curve {
    let episodes: Vec<f64> = (0..n).map(|i| i as f64 * 10.0).collect();
    let mean: Vec<f64> = episodes
        .iter()
        .map(|e| scale * (1.0 - (-e / 300.0).exp()) - 1.0)
        .collect();
    Curve {
        name: name.to_string(),
        lower: mean.iter().map(|m| m - 0.1).collect(),
        upper: mean.iter().map(|m| m + 0.1).collect(),
        episodes,
        mean,
    }
}

fn panels(k: usize) -> Vec<Panel> {
    (0..k)
        .map(|i| Panel {
            title: format!("Panel {i}"),
            optimum: Some(1.2),
            optimum_label: "optimal".into(),
            value_label: "average state value".into(),
            curves: vec![
                curve("F (full)", 200, 1.5),
                curve("O (optimal)", 200, 2.1),
                curve("T (regular transfer)", 200, 1.8),
                curve("R (RTP)", 200, 2.0),
                curve("random subset", 200, 1.2),
            ],
        })
        .collect()
}

/// Files in `dir` (to spot leftover temporary files).
fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn policy_map_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let grid = layout("..G\n.#~\n...\n");
    let (values, actions) = policy(&grid);
    let map = PolicyMap {
        layout: &grid,
        values: &values,
        actions: &actions,
        title: "tiny map: optimal values and policy",
    };
    let expected = PolicyFigure::plan(&map).unwrap().size();
    // 60 px cells, so at least 3 x 60 wide and tall.
    assert!(expected.0 >= 180 && expected.1 >= 180, "{expected:?}");

    let png = dir.path().join("map.png");
    write_policy_map(&map, &png, ImageFormat::Png).unwrap();
    assert_eq!(png_size(&std::fs::read(&png).unwrap()), expected);

    let svg = dir.path().join("map.svg");
    write_policy_map(&map, &svg, ImageFormat::Svg).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"), "{}", &text[..40.min(text.len())]);
    assert!(text.contains("tiny map: optimal values and policy"));
    assert!(
        text.contains(">\nG\n<") || text.contains(">G<"),
        "goal label missing"
    );
    assert!(text.contains('~'), "quicksand label missing");
    assert!(text.contains(".55"), "p label missing");
    assert!(text.contains(&format!("width=\"{}\"", expected.0)));
    assert_eq!(
        entries(dir.path()),
        ["map.png", "map.svg"],
        "leftover temporary files"
    );

    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&png).unwrap().permissions().mode();
        assert_ne!(mode & 0o600, 0, "owner must be able to read the picture");
    }
}

#[test]
fn policy_map_sizes_from_tiny_to_huge() {
    let dir = tempfile::tempdir().unwrap();
    let mut big = String::new();
    for r in 0..100 {
        let row: String = (0..100)
            .map(|c| if (r, c) == (0, 99) { 'G' } else { '.' })
            .collect();
        big.push_str(&row);
        big.push('\n');
    }
    for (name, text) in [("tiny", ".G\n"), ("big", big.as_str())] {
        let grid = layout(text);
        let (values, actions) = policy(&grid);
        let map = PolicyMap {
            layout: &grid,
            values: &values,
            actions: &actions,
            title: name,
        };
        let figure = PolicyFigure::plan(&map).unwrap();
        assert!(
            figure.width <= 1400 && figure.height <= 1100,
            "{name}: {:?}",
            figure.size()
        );
        let png = dir.path().join(format!("{name}.png"));
        write_policy_map(&map, &png, ImageFormat::Png).unwrap();
        assert_eq!(png_size(&std::fs::read(&png).unwrap()), figure.size(), "{name}");
    }
}

#[test]
fn policy_map_rejects_bad_input_without_leaving_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let grid = layout("..G\n.#~\n...\n");
    let (values, actions) = policy(&grid);
    let path = dir.path().join("bad.png");
    let map = PolicyMap {
        layout: &grid,
        values: &values[1..],
        actions: &actions,
        title: "t",
    };
    let err = write_policy_map(&map, &path, ImageFormat::Png).unwrap_err();
    assert!(format!("{err:#}").contains("bad.png"), "{err:#}");
    assert!(!path.exists());
    assert!(entries(dir.path()).is_empty());
}

#[test]
fn panels_png_and_svg() {
    let dir = tempfile::tempdir().unwrap();
    let four = panels(4);
    let png = dir.path().join("fig8.png");
    write_panels(&four, &png, ImageFormat::Png).unwrap();
    assert_eq!(png_size(&std::fs::read(&png).unwrap()), (1400, 1520));

    let svg = dir.path().join("fig8.svg");
    write_panels(&four, &svg, ImageFormat::Svg).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    for needle in [
        "Panel 0",
        "Panel 3",
        "F (full)",
        "O (optimal)",
        "T (regular transfer)",
        "R (RTP)",
        "random subset",
        "optimal",
        "episodes",
        "average state value",
    ] {
        assert!(text.contains(needle), "{needle} missing from the SVG");
    }
    assert_eq!(entries(dir.path()), ["fig8.png", "fig8.svg"]);

    // Odd counts: one panel is one column, three panels fill 2 x 2.
    let one = dir.path().join("one.png");
    write_panels(&panels(1), &one, ImageFormat::Png).unwrap();
    assert_eq!(png_size(&std::fs::read(&one).unwrap()), (700, 760));
    let three = dir.path().join("three.png");
    write_panels(&panels(3), &three, ImageFormat::Png).unwrap();
    assert_eq!(png_size(&std::fs::read(&three).unwrap()), (1400, 1520));
}

#[test]
fn panels_reject_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.svg");
    assert!(write_panels(&[], &path, ImageFormat::Svg).is_err());
    let empty = Panel {
        title: "empty".into(),
        optimum: Some(1.0),
        optimum_label: "optimal".into(),
        value_label: "average state value".into(),
        curves: vec![],
    };
    assert!(write_panels(&[empty], &path, ImageFormat::Svg).is_err());
    let mut ragged = curve("F (full)", 10, 1.0);
    ragged.upper.pop();
    let ragged = Panel {
        title: "ragged".into(),
        optimum: Some(1.0),
        optimum_label: "optimal".into(),
        value_label: "average state value".into(),
        curves: vec![ragged],
    };
    let err = write_panels(&[ragged], &path, ImageFormat::Png).unwrap_err();
    assert!(format!("{err:#}").contains("x.svg"), "{err:#}");
    assert!(entries(dir.path()).is_empty());
}

#[test]
fn unwritable_paths_give_errors_and_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain-file");
    std::fs::write(&file, b"x").unwrap();
    let grid = layout("..G\n.#~\n...\n");
    let (values, actions) = policy(&grid);
    let map = PolicyMap {
        layout: &grid,
        values: &values,
        actions: &actions,
        title: "t",
    };
    for format in [ImageFormat::Png, ImageFormat::Svg] {
        let path = file.join("missing").join("out.png");
        let err = write_policy_map(&map, &path, format).unwrap_err();
        assert!(format!("{err:#}").contains("cannot draw"), "{err:#}");
        assert!(format!("{err:#}").contains("out.png"), "{err:#}");
        assert!(!path.exists());
        let err = write_panels(&panels(2), &path, format).unwrap_err();
        assert!(format!("{err:#}").contains("out.png"), "{err:#}");
        assert!(!path.exists());
    }
    assert_eq!(entries(dir.path()), ["plain-file"]);
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
}

#[test]
fn existing_pictures_are_replaced_whole() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fig.png");
    std::fs::write(&path, b"old").unwrap();
    write_panels(&panels(2), &path, ImageFormat::Png).unwrap();
    assert_eq!(png_size(&std::fs::read(&path).unwrap()), (1400, 760));
    // A failed draw keeps the previous picture.
    assert!(write_panels(&[], &path, ImageFormat::Png).is_err());
    assert_eq!(png_size(&std::fs::read(&path).unwrap()), (1400, 760));
    assert_eq!(entries(dir.path()), ["fig.png"]);
}

#[test]
fn curve_colours_follow_the_name() {
    let names = [
        "F (full)",
        "O (optimal)",
        "T (regular transfer)",
        "R (RTP)",
        "random subset",
    ];
    let colours: Vec<RGBColor> = names.iter().map(|n| curve_colour(n)).collect();
    for i in 0..colours.len() {
        for j in i + 1..colours.len() {
            assert_ne!(colours[i], colours[j], "{} and {}", names[i], names[j]);
        }
    }
    assert_eq!(curve_colour("F"), curve_colour("F (full action set)"));
    assert_eq!(curve_colour("random"), curve_colour("Random subset (k=20)"));
    assert_eq!(curve_colour("R (RTP)"), curve_colour("RTP"));
}

/// Renders sample pictures into `$ATX_PLOT_SAMPLES` for eyeballing:
/// `ATX_PLOT_SAMPLES=/tmp/plot-samples cargo test -p atx render_samples -- --ignored`.
#[test]
#[ignore = "writes sample pictures for a human to look at"]
fn render_samples() {
    let Some(dir) = std::env::var_os("ATX_PLOT_SAMPLES") else {
        return;
    };
    let dir = Path::new(&dir);
    std::fs::create_dir_all(dir).unwrap();
    let text = "....#.....\n.##.#.~~..\n.#.....~..\n.#.###....\n......#.G.\n~~..#.#...\n....#...#.\n";
    let mut big = String::new();
    for r in 0..100 {
        let row: String = (0..100)
            .map(|c| match (r, c) {
                (50, 50) => 'G',
                (r, c) if (r * 7 + c * 3) % 23 == 0 => '#',
                (r, c) if (r * 5 + c * 11) % 31 == 0 => '~',
                _ => '.',
            })
            .collect();
        big.push_str(&row);
        big.push('\n');
    }
    for (name, text) in [("map", text), ("tiny", ".G\n"), ("big", big.as_str())] {
        let grid = layout(text);
        let goal = (0..grid.n_states())
            .find(|&s| grid.kind_of(s) == CellKind::Goal)
            .unwrap();
        let (gr, gc) = grid.cell_of(goal);
        let values: Vec<f64> = (0..grid.n_states())
            .map(|s| {
                let (r, c) = grid.cell_of(s);
                match grid.kind_of(s) {
                    CellKind::Goal => 10.0,
                    CellKind::Quicksand => -10.0,
                    _ => 9.0 * 0.9f64.powi((r.abs_diff(gr) + c.abs_diff(gc)) as i32) - 1.0,
                }
            })
            .collect();
        // Point towards the goal: rows first (N/S), then columns (E/W).
        let actions: Vec<Option<(usize, f64)>> = (0..grid.n_states())
            .map(|s| {
                let (r, c) = grid.cell_of(s);
                (grid.kind_of(s) == CellKind::Empty).then(|| {
                    let d = if r > gr {
                        0
                    } else if r < gr {
                        1
                    } else if c < gc {
                        2
                    } else {
                        3
                    };
                    (d, [0.55, 0.7, 0.85, 1.0][(r + c) % 4])
                })
            })
            .collect();
        let map = PolicyMap {
            layout: &grid,
            values: &values,
            actions: &actions,
            title: &format!("maps/{name}.txt: optimal values and policy"),
        };
        for (ext, format) in [("png", ImageFormat::Png), ("svg", ImageFormat::Svg)] {
            write_policy_map(&map, &dir.join(format!("{name}.{ext}")), format).unwrap();
        }
    }
    let mut four = Vec::new();
    for (i, title) in ["Task 1", "Task 2", "Task 3", "Task 4"].into_iter().enumerate() {
        let n = 300;
        let mk = |name: &str, rate: f64, top: f64, width: f64| {
            let episodes: Vec<f64> = (0..n).map(|k| k as f64 * 10.0).collect();
            let mean: Vec<f64> = episodes
                .iter()
                .enumerate()
                .map(|(k, e)| top * (1.0 - (-e * rate).exp()) - 0.6 + 0.02 * ((k * 7 + i) as f64).sin())
                .collect();
            let band: Vec<f64> = episodes
                .iter()
                .map(|e| width * (0.3 + (-e * rate).exp()))
                .collect();
            Curve {
                name: name.to_string(),
                lower: mean.iter().zip(&band).map(|(m, b)| m - b).collect(),
                upper: mean.iter().zip(&band).map(|(m, b)| m + b).collect(),
                episodes,
                mean,
            }
        };
        four.push(Panel {
            title: title.to_string(),
            optimum: Some(1.4),
            optimum_label: "optimal".into(),
            value_label: "average state value".into(),
            curves: vec![
                mk("F (full)", 0.0006, 1.9, 0.08),
                mk("O (optimal)", 0.004, 2.0, 0.05),
                mk("T (regular transfer)", 0.002, 1.6, 0.07),
                mk("R (RTP)", 0.0025, 1.95, 0.06),
                mk("random subset", 0.002, 1.2, 0.1),
            ],
        });
    }
    for (ext, format) in [("png", ImageFormat::Png), ("svg", ImageFormat::Svg)] {
        write_panels(&four, &dir.join(format!("figure8.{ext}")), format).unwrap();
    }
}

#[test]
fn helpers() {
    assert_eq!(format_p(0.55), ".55");
    assert_eq!(format_p(1.0), "1");
    assert_eq!(format_p(0.0), "0");
    let ticks = nice_ticks(-1.3, 2.7);
    assert!(ticks.len() >= 3 && ticks.len() <= 10, "{ticks:?}");
    assert!(ticks.iter().all(|(v, _)| (-1.3..=2.7).contains(v)));
    assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
    assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
    assert_eq!(interpolate(&[0.0, 10.0], &[1.0, 3.0], 5.0), Some(2.0));
    assert_eq!(interpolate(&[0.0, 10.0], &[1.0, 3.0], 11.0), None);
    // Rising curves leave the lower right corner free.
    let p = &panels(1)[0];
    let ranges = panel_ranges(p);
    assert!(ranges.1.0 < -1.0 && ranges.1.1 > 1.1);
    let pos = legend_position(p, ranges, (200.0, 130.0), (600.0, 400.0));
    assert!(
        matches!(pos, SeriesLabelPosition::LowerRight),
        "legend goes elsewhere"
    );
    // Falling curves end in the lower right, so the legend moves away.
    let mut falling = panels(1).remove(0);
    falling.optimum = falling.optimum.map(|o| -o);
    for c in &mut falling.curves {
        for v in c.mean.iter_mut().chain(&mut c.lower).chain(&mut c.upper) {
            *v = -*v;
        }
        std::mem::swap(&mut c.lower, &mut c.upper);
    }
    let ranges = panel_ranges(&falling);
    let pos = legend_position(&falling, ranges, (200.0, 130.0), (600.0, 400.0));
    assert!(
        !matches!(pos, SeriesLabelPosition::LowerRight),
        "legend hides falling curves"
    );
}

/// The zoom frames the ends of the curves near the top and the optimum, and
/// leaves out a curve that ends far below.
#[test]
fn the_zoom_frames_the_top_of_the_range() {
    let mut p = panels(1).remove(0);
    // Ends: F 0.5, O 1.1, T 0.8, R 1.0, and a random subset ending at -0.2.
    p.curves[4] = curve("random subset", 200, 0.8);
    let ends: Vec<f64> = p.curves.iter().map(|c| *c.mean.last().unwrap()).collect();
    let ranges = panel_ranges(&p);
    let (lo, hi) = zoom_range(&p, ranges.1);
    assert!(lo > ranges.1.0 && hi <= ranges.1.1, "inside the main range");
    let o = p.optimum.unwrap();
    assert!(hi >= o && lo <= o, "the optimum is in the zoom");
    let (y0, y1) = ranges.1;
    let top = y1 - 0.3 * (y1 - y0);
    for (c, &end) in p.curves.iter().zip(&ends) {
        let lower = *c.lower.last().unwrap();
        if end >= top {
            assert!(lo <= lower && end <= hi, "{} ends inside the zoom", c.name);
        }
    }
    assert!(lo > ends[4], "a curve ending far below stays out of the zoom");
    assert!(hi - lo < 0.7 * (y1 - y0), "the zoom is a zoom");

    // No curve near the top: the top 30% of the main range.
    let mut low = panels(1).remove(0);
    low.optimum = Some(10.0);
    let ranges = panel_ranges(&low);
    let (lo, hi) = zoom_range(&low, ranges.1);
    let (y0, y1) = ranges.1;
    assert!((hi - y1).abs() < 1e-12 && (lo - (y1 - 0.3 * (y1 - y0))).abs() < 1e-9);
}

/// Lines and bands are cut at the zoom's edges instead of being squashed
/// onto them.
#[test]
fn clipping_to_a_strip() {
    // Up through the strip [0, 1], out of it, and back in.
    let line = [(0.0, -1.0), (1.0, 0.5), (2.0, 3.0), (3.0, 0.5), (4.0, 0.25)];
    let pieces = clip_polyline(&line, (0.0, 1.0));
    assert_eq!(pieces.len(), 2, "{pieces:?}");
    let close = |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12;
    assert!(close(pieces[0][0], (2.0 / 3.0, 0.0)));
    assert!(close(pieces[0][1], (1.0, 0.5)));
    assert!(close(pieces[0][2], (1.2, 1.0)));
    assert!(close(pieces[1][0], (2.8, 1.0)));
    assert_eq!(pieces[1][1..], [(3.0, 0.5), (4.0, 0.25)]);
    assert!(pieces.iter().flatten().all(|p| (0.0..=1.0).contains(&p.1)));
    // Entirely inside: unchanged; entirely outside: nothing.
    assert_eq!(clip_polyline(&line[3..], (0.0, 1.0)), vec![line[3..].to_vec()]);
    assert!(clip_polyline(&[(0.0, 5.0), (1.0, 6.0)], (0.0, 1.0)).is_empty());

    // A square from -1 to 2 cut to [0, 1] keeps the area of a 3 x 1 strip.
    let square = [(0.0, -1.0), (3.0, -1.0), (3.0, 2.0), (0.0, 2.0)];
    let cut = clip_polygon(&square, (0.0, 1.0));
    assert!(cut.iter().all(|p| (0.0..=1.0).contains(&p.1)));
    let area: f64 = (0..cut.len())
        .map(|i| {
            let (a, b) = (cut[i], cut[(i + 1) % cut.len()]);
            a.0 * b.1 - b.0 * a.1
        })
        .sum::<f64>()
        .abs()
        / 2.0;
    assert!((area - 3.0).abs() < 1e-12, "{area}");
    assert!(clip_polygon(&[(0.0, 5.0), (1.0, 5.0), (1.0, 6.0)], (0.0, 1.0)).is_empty());
}

/// The bundled font at `size` px in `color`, turned by `transform`
/// (registered first: a style made before that has no font).
fn text_style<C: Color>(size: f64, color: &C, transform: FontTransform) -> TextStyle<'_> {
    register_fonts().unwrap();
    TextStyle::from((FONT, size).into_font().transform(transform)).color(color)
}

/// `text` in `style` drawn at `pos` on a white `w` x `h` RGB canvas, by
/// [`text::TextBackend`] (`wrapped`) or by plotters' own bitmap text.
fn text_pixels(text: &str, style: &TextStyle, pos: (i32, i32), (w, h): (u32, u32), wrapped: bool) -> Vec<u8> {
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let bitmap = BitMapBackend::with_buffer(&mut buf, (w, h));
        if wrapped {
            let mut backend = text::TextBackend::new(bitmap).unwrap();
            backend.draw_text(text, style, pos).unwrap();
            backend.present().unwrap();
        } else {
            let mut backend = bitmap;
            backend.draw_text(text, style, pos).unwrap();
            backend.present().unwrap();
        }
    }
    buf
}

/// The pixels of an RGB canvas `w` wide that are not white: `(x, y)`.
fn ink(buf: &[u8], w: u32) -> Vec<(i32, i32)> {
    buf.chunks(3)
        .enumerate()
        .filter(|(_, p)| p.iter().any(|&v| v != 255))
        .map(|(i, _)| ((i % w as usize) as i32, (i / w as usize) as i32))
        .collect()
}

/// Maximal runs `[start, end]` of columns holding ink.
fn ink_column_runs(ink: &[(i32, i32)]) -> Vec<(i32, i32)> {
    let mut cols: Vec<i32> = ink.iter().map(|p| p.0).collect();
    cols.sort_unstable();
    cols.dedup();
    let mut runs: Vec<(i32, i32)> = Vec::new();
    for c in cols {
        match runs.last_mut() {
            Some(run) if run.1 + 1 == c => run.1 = c,
            _ => runs.push((c, c)),
        }
    }
    runs
}

fn bundled_font() -> ab_glyph::FontRef<'static> {
    ab_glyph::FontRef::try_from_slice(FONT_BYTES).unwrap()
}

#[test]
fn png_letters_sit_where_the_font_puts_them() {
    use ab_glyph::{Font, ScaleFont};
    // At 40 px every letter of "optimal" is its own run of inked columns,
    // and each run must span the letter's outline as the font places it:
    // the pen advancing by each advance and kerning, the outline offset by
    // its left side bearing. plotters' own bitmap text drops the bearings
    // (1-3 px here) and truncates the pen, so its letters are off by up to
    // 4 px and unevenly spaced.
    let (text, size, x) = ("optimal", 40.0, 10);
    let style = text_style(size, &BLACK, FontTransform::None);
    let w = 260;
    let buf = text_pixels(text, &style, (x, 10), (w, 70), true);
    let runs = ink_column_runs(&ink(&buf, w));
    let font = bundled_font();
    let scaled = font.as_scaled(size as f32);
    let mut pen = 0f32;
    let mut prev = None;
    let mut expected = Vec::new();
    for c in text.chars() {
        let id = scaled.glyph_id(c);
        if let Some(p) = prev {
            pen += scaled.kern(p, id);
        }
        prev = Some(id);
        let bounds = font.outline(id).unwrap().bounds;
        let hs = scaled.h_scale_factor();
        expected.push((
            x as f32 + pen + bounds.min.x * hs,
            x as f32 + pen + bounds.max.x * hs,
        ));
        pen += scaled.h_advance(id);
    }
    assert_eq!(
        runs.len(),
        expected.len(),
        "ink runs {runs:?}, letters at {expected:?}"
    );
    for (i, ((start, end), (left, right))) in runs.iter().zip(&expected).enumerate() {
        let c = text.chars().nth(i).unwrap();
        assert!(
            (*start as f32 - left).abs() <= 1.0 && ((end + 1) as f32 - right).abs() <= 1.0,
            "{c:?}: ink in columns {start}..={end}, its outline spans {left:.2}..{right:.2}"
        );
    }
    // So the blank gaps between letters are the font's, to a pixel.
    for i in 1..runs.len() {
        let gap = (runs[i].0 - runs[i - 1].1 - 1) as f32;
        let font_gap = expected[i].0 - expected[i - 1].1;
        assert!(
            (gap - font_gap).abs() <= 2.0,
            "gap {i}: {gap} px, the font's {font_gap:.2}"
        );
    }
}

#[test]
fn png_text_is_anchored_and_rotated_as_plotters_places_it() {
    use ab_glyph::{Font, ScaleFont};
    // One glyph at an even size: the pen starts at a whole pixel and the
    // baseline is plotters' own, so the glyph is rasterised exactly as
    // plotters rasterises it, and lands where plotters puts it moved by
    // its left side bearing (rounded down) along the line of text, whatever
    // the anchor and rotation.
    let size = 20.0;
    let font = bundled_font();
    let scaled = font.as_scaled(size as f32);
    let lsb =
        (font.outline(scaled.glyph_id('H')).unwrap().bounds.min.x * scaled.h_scale_factor()).floor() as i32;
    assert!(
        lsb >= 1,
        "the test needs a bearing of a pixel or more, found {lsb}"
    );
    let (w, h) = (120u32, 120u32);
    let transforms = [
        ("none", FontTransform::None, (1, 0)),
        ("90", FontTransform::Rotate90, (0, 1)),
        ("180", FontTransform::Rotate180, (-1, 0)),
        ("270", FontTransform::Rotate270, (0, -1)),
    ];
    for (turn, transform, (ux, uy)) in transforms {
        for (hname, hpos) in [
            ("left", HPos::Left),
            ("centre", HPos::Center),
            ("right", HPos::Right),
        ] {
            for (vname, vpos) in [
                ("top", VPos::Top),
                ("centre", VPos::Center),
                ("bottom", VPos::Bottom),
            ] {
                let style = text_style(size, &BLACK, transform.clone()).pos(Pos::new(hpos, vpos));
                let ours = text_pixels("H", &style, (60, 60), (w, h), true);
                let theirs = text_pixels("H", &style, (60, 60), (w, h), false);
                let mut moved = vec![255u8; ours.len()];
                for y in 0..h as i32 {
                    for x in 0..w as i32 {
                        let (tx, ty) = (x + lsb * ux, y + lsb * uy);
                        if (0..w as i32).contains(&tx) && (0..h as i32).contains(&ty) {
                            let (from, to) =
                                (3 * (y * w as i32 + x) as usize, 3 * (ty * w as i32 + tx) as usize);
                            moved[to..to + 3].copy_from_slice(&theirs[from..from + 3]);
                        }
                    }
                }
                assert!(!ink(&ours, w).is_empty());
                assert!(
                    ours == moved,
                    "rotation {turn}, anchor {hname} {vname}: not plotters' glyph moved by {lsb} px"
                );
            }
        }
    }
}

#[test]
fn png_text_rows_match_plotters_baseline() {
    // Several glyphs at even sizes: every glyph stands on the baseline
    // plotters uses, so the rows holding ink are plotters' rows.
    for size in [14.0, 16.0, 20.0] {
        let style = text_style(size, &BLACK, FontTransform::None);
        let rows = |wrapped| {
            let mut r: Vec<i32> = ink(
                &text_pixels("optimal (gly)", &style, (5, 5), (200, 50), wrapped),
                200,
            )
            .iter()
            .map(|p| p.1)
            .collect();
            r.sort_unstable();
            r.dedup();
            r
        };
        assert_eq!(rows(true), rows(false), "size {size}");
    }
    // At odd sizes too, one baseline for the whole string: the bottom of
    // the flat-bottomed letters and of the full stop are on one row.
    for size in [13.0, 15.0, 8.4] {
        let style = text_style(size, &BLACK, FontTransform::None);
        let bottom = |text: &str| {
            ink(&text_pixels(text, &style, (5, 5), (200, 50), true), 200)
                .iter()
                .map(|p| p.1)
                .max()
                .unwrap()
        };
        assert_eq!(bottom("H"), bottom("."), "size {size}");
        assert_eq!(bottom("H"), bottom("x.H"), "size {size}");
    }
}

#[test]
fn png_text_coverage_is_blended_with_the_text_colour() {
    // Red text on white: every inked pixel is a mix of the two (red stays
    // full, green and blue equal), the stem of the "l" is pure red.
    let red = RGBColor(255, 0, 0);
    let style = text_style(40.0, &red, FontTransform::None);
    let buf = text_pixels("lll", &style, (10, 5), (100, 60), true);
    let pixels: Vec<&[u8]> = buf.chunks(3).filter(|p| p.iter().any(|&v| v != 255)).collect();
    assert!(
        pixels.iter().all(|p| p[0] == 255 && p[1] == p[2]),
        "not a mix of red and white"
    );
    assert!(pixels.iter().any(|p| p[1] == 0), "no fully covered pixel");
    assert!(
        pixels.iter().any(|p| p[1] > 0 && p[1] < 255),
        "no partly covered (smoothed) pixel"
    );
    // Half-transparent text covers at most half.
    let half = red.mix(0.5);
    let style = text_style(40.0, &half, FontTransform::None);
    let buf = text_pixels("lll", &style, (10, 5), (100, 60), true);
    let least = buf.chunks(3).map(|p| p[1]).min().unwrap();
    assert!((126..=128).contains(&least), "darkest green {least}");
    // Fully transparent text draws nothing.
    let clear = red.mix(0.0);
    let style = text_style(40.0, &clear, FontTransform::None);
    assert!(ink(&text_pixels("lll", &style, (10, 5), (100, 60), true), 100).is_empty());
    // Nothing to draw draws nothing.
    let style = text_style(40.0, &red, FontTransform::None);
    for blank in ["", "   "] {
        assert!(ink(&text_pixels(blank, &style, (10, 5), (100, 60), true), 100).is_empty());
    }
}
