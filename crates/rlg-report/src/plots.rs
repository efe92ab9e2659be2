//! The report's figures: PNGs drawn with plotters' bitmap backend and
//! encoded with the `png` crate.
//!
//! Text uses DejaVu Sans embedded at compile time (`assets/fonts/`, Bitstream
//! Vera licence), so a machine without any installed font or fontconfig
//! draws the same labels. plotters' `ab_glyph` feature sizes text (legend
//! boxes); the glyphs themselves are rasterised by [`Canvas`], because
//! plotters 0.3.7 places each glyph without its left side bearing (letters
//! visibly drift apart: "axi s").

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::OnceLock;

use ab_glyph::{Font as _, FontRef, ScaleFont as _};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingErrorKind,
};

use rlg_types::Axis;

use super::analysis::{Frame, MethodId, RunResult};
use super::metrics::Bucket;

/// DejaVu Sans (see `assets/fonts/LICENSE`).
static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Error drawing or writing a figure.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// plotters failed to draw.
    #[error("{file}: drawing failed: {message}")]
    Draw {
        /// The figure.
        file: String,
        /// plotters' message.
        message: String,
    },
    /// The PNG could not be written.
    #[error("{file}: cannot write PNG: {message}")]
    Write {
        /// The figure.
        file: String,
        /// The I/O or encoder message.
        message: String,
    },
    /// The embedded font was rejected.
    #[error("the embedded font cannot be read")]
    Font,
}

/// Registers the embedded font once as plotters' `sans-serif`.
fn register_font() -> Result<(), PlotError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

/// plotters' bitmap backend with correct glyph placement: every drawing
/// call goes to the bitmap, text is laid out and rasterised here with
/// ab_glyph (pen advance plus kerning, each glyph at its own pixel bounds,
/// baseline at the ascent, plotters' anchors and rotations).
pub struct Canvas<'a> {
    inner: BitMapBackend<'a>,
    font: FontRef<'static>,
}

impl<'a> Canvas<'a> {
    /// Draws into `rgb` (3 bytes per pixel, row-major, `w x h`).
    pub fn new(rgb: &'a mut [u8], (w, h): (u32, u32)) -> Result<Self, PlotError> {
        Ok(Self {
            inner: BitMapBackend::with_buffer(rgb, (w, h)),
            font: FontRef::try_from_slice(FONT).map_err(|_| PlotError::Font)?,
        })
    }

    /// Width (pen advance with kerning) and height (ascent - descent) of
    /// `text` at `size` px.
    fn text_size(&self, text: &str, size: f64) -> (i32, i32) {
        let f = self.font.as_scaled(size as f32);
        let mut w = 0.0f32;
        let mut prev = None;
        for c in text.chars() {
            let id = f.glyph_id(c);
            if let Some(p) = prev {
                w += f.kern(p, id);
            }
            w += f.h_advance(id);
            prev = Some(id);
        }
        (w.ceil() as i32, (f.ascent() - f.descent()).ceil() as i32)
    }
}

impl DrawingBackend for Canvas<'_> {
    type ErrorType = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.present()
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_path(path, style)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.fill_polygon(vert, style)
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        (iw, ih): (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.blit_bitmap(pos, (iw, ih), src)
    }

    fn estimate_text_size<TStyle: BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        let (w, h) = self.text_size(text, style.size());
        Ok((w.max(0) as u32, h.max(0) as u32))
    }

    fn draw_text<TStyle: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let (width, height) = self.text_size(text, style.size());
        let dx = match style.anchor().h_pos {
            HPos::Left => 0,
            HPos::Right => -width,
            HPos::Center => -width / 2,
        };
        let dy = match style.anchor().v_pos {
            VPos::Top => 0,
            VPos::Center => -height / 2,
            VPos::Bottom => -height,
        };
        let trans = style.transform();
        let (w, h) = self.inner.get_size();
        let Canvas { inner, font } = self;
        let f = font.as_scaled(style.size() as f32);
        let mut pen = 0.0f32;
        let mut prev = None;
        let mut result = Ok(());
        for c in text.chars() {
            let id = f.glyph_id(c);
            if let Some(p) = prev {
                pen += f.kern(p, id);
            }
            prev = Some(id);
            let glyph = id.with_scale_and_position(f.scale(), ab_glyph::point(pen, f.ascent()));
            pen += f.h_advance(id);
            let Some(outline) = f.outline_glyph(glyph) else {
                continue;
            };
            let b = outline.px_bounds();
            outline.draw(|gx, gy, coverage| {
                if result.is_err() {
                    return;
                }
                let (x, y) = trans.transform(
                    b.min.x as i32 + gx as i32 + dx,
                    b.min.y as i32 + gy as i32 + dy,
                );
                let (x, y) = (pos.0 + x, pos.1 + y);
                if x >= 0 && x < w as i32 && y >= 0 && y < h as i32 {
                    let c = BackendColor {
                        alpha: color.alpha * f64::from(coverage.clamp(0.0, 1.0)),
                        rgb: color.rgb,
                    };
                    result = inner.draw_pixel((x, y), c);
                }
            });
            std::mem::replace(&mut result, Ok(()))?;
        }
        Ok(())
    }
}

/// Colours of the methods (stable across figures).
pub fn color_of(m: MethodId) -> RGBColor {
    match m {
        MethodId::Estimator => RGBColor(31, 119, 180),
        MethodId::Oracle => RGBColor(44, 160, 44),
        MethodId::Paper => RGBColor(214, 39, 40),
        MethodId::StdRatio => RGBColor(148, 103, 189),
        MethodId::Differentiation => RGBColor(140, 86, 75),
        MethodId::Trapping | MethodId::TrappingCycles => RGBColor(255, 127, 14),
    }
}

const TRUTH: RGBColor = RGBColor(0, 0, 0);

/// One curve.
#[derive(Debug, Clone)]
pub struct Curve {
    /// Legend text.
    pub label: String,
    /// Colour.
    pub color: RGBColor,
    /// Line width, px.
    pub width: u32,
    /// Opacity, 0..=1.
    pub alpha: f64,
    /// The points outline a filled area (see [`band`]) instead of a line.
    pub fill: bool,
    /// Draw dots of this radius (px) instead of a line.
    pub dots: Option<u32>,
    /// Points in drawing order.
    pub points: Vec<(f64, f64)>,
}

impl Curve {
    fn new(label: impl Into<String>, color: RGBColor, width: u32, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            color,
            width,
            alpha: 1.0,
            fill: false,
            dots: None,
            points,
        }
    }

    /// A filled min/max band of `b`.
    fn band(color: RGBColor, alpha: f64, b: &[Bucket]) -> Self {
        Self {
            fill: true,
            alpha,
            ..Self::new("", color, 1, band(b))
        }
    }
}

/// How the y tick labels read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum YScale {
    /// Values as they are.
    Linear,
    /// The values are log10 of the quantity; ticks show the quantity.
    Log10,
}

/// One chart of a figure.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Title above the chart.
    pub title: String,
    /// X axis description.
    pub x_desc: String,
    /// Y axis description.
    pub y_desc: String,
    /// The curves, drawn in order (the last on top).
    pub curves: Vec<Curve>,
    /// Draw the legend.
    pub legend: bool,
    /// Y tick labels.
    pub y_scale: YScale,
}

impl Panel {
    fn new(title: impl Into<String>, x_desc: &str, y_desc: &str) -> Self {
        Self {
            title: title.into(),
            x_desc: x_desc.into(),
            y_desc: y_desc.into(),
            curves: Vec::new(),
            legend: false,
            y_scale: YScale::Linear,
        }
    }
}

/// The outline of the area between the buckets' minima and maxima.
pub fn band(b: &[Bucket]) -> Vec<(f64, f64)> {
    let mid = |x: &Bucket| 0.5 * (x.t0 + x.t1);
    let mut v: Vec<(f64, f64)> = b.iter().map(|x| (mid(x), x.min)).collect();
    v.extend(b.iter().rev().map(|x| (mid(x), x.max)));
    v
}

/// The mean per bucket as a polyline.
pub fn means(b: &[Bucket], x_scale: f64) -> Vec<(f64, f64)> {
    b.iter()
        .map(|x| (0.5 * (x.t0 + x.t1) * x_scale, x.mean()))
        .collect()
}

/// A min/max envelope as one polyline: per bucket its min then its max at
/// the bucket's mid time (a single-point bucket is a plain point).
pub fn envelope(b: &[Bucket], x_scale: f64) -> Vec<(f64, f64)> {
    let mut v = Vec::with_capacity(2 * b.len());
    for x in b {
        let t = 0.5 * (x.t0 + x.t1) * x_scale;
        v.push((t, x.min));
        if x.max != x.min {
            v.push((t, x.max));
        }
    }
    v
}

fn range_of(curves: &[Curve], pick: impl Fn(&(f64, f64)) -> f64) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for p in curves.iter().flat_map(|c| &c.points) {
        let v = pick(p);
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    (lo <= hi).then_some((lo, hi))
}

fn padded((lo, hi): (f64, f64), pad: f64) -> (f64, f64) {
    let span = hi - lo;
    if span > 1e-12 * hi.abs().max(lo.abs()).max(1e-300) {
        (lo - pad * span, hi + pad * span)
    } else {
        let d = if lo.abs() > 0.0 { 0.1 * lo.abs() } else { 1.0 };
        (lo - d, hi + d)
    }
}

/// Tick label of a linear axis: few digits, no float noise.
fn tick(v: f64, span: f64) -> String {
    let a = v.abs();
    // zero up to the rounding of the tick arithmetic
    if a <= 1e-9 * span.abs() {
        "0".into()
    } else if !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.to_string()
        }
    }
}

fn draw_err<E: std::fmt::Debug>(file: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        file: file.display().to_string(),
        message: format!("{e:?}"),
    }
}

fn draw_panel(
    area: &DrawingArea<Canvas<'_>, Shift>,
    p: &Panel,
    file: &Path,
) -> Result<(), PlotError> {
    let err = draw_err(file);
    let (x0, x1) = padded(range_of(&p.curves, |q| q.0).unwrap_or((0.0, 1.0)), 0.0);
    let (y0, y1) = padded(range_of(&p.curves, |q| q.1).unwrap_or((0.0, 1.0)), 0.05);
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, ("sans-serif", 15))
        .margin(6)
        .margin_right(14)
        .x_label_area_size(34)
        .y_label_area_size(62)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(&err)?;
    let x_fmt = |v: &f64| tick(*v, x1 - x0);
    let y_fmt = |v: &f64| match p.y_scale {
        YScale::Linear => tick(*v, y1 - y0),
        YScale::Log10 => format!("{:.0e}", 10f64.powf(*v)),
    };
    chart
        .configure_mesh()
        .x_desc(p.x_desc.as_str())
        .y_desc(p.y_desc.as_str())
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()
        .map_err(&err)?;
    let mut labeled = 0;
    for c in &p.curves {
        if !c.points.iter().any(|q| q.0.is_finite() && q.1.is_finite()) {
            continue; // nothing to draw, no legend entry (e.g. truth without truth)
        }
        if !c.label.is_empty() {
            labeled += 1;
        }
        if c.fill {
            let outline: Vec<(f64, f64)> = c
                .points
                .iter()
                .copied()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    outline,
                    c.color.mix(c.alpha).filled(),
                )))
                .map_err(&err)?;
            continue;
        }
        let style = ShapeStyle::from(c.color.mix(c.alpha)).stroke_width(c.width);
        if let Some(r) = c.dots {
            let dots = c
                .points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .map(|&p| Circle::new(p, r, style.filled()));
            let s = chart.draw_series(dots).map_err(&err)?;
            if p.legend && !c.label.is_empty() {
                let color = c.color;
                s.label(c.label.as_str())
                    .legend(move |(x, y)| Circle::new((x + 9, y), r, color.filled()));
            }
            continue;
        }
        // one element per segment: plotters joins a wide polyline with
        // miters, which spike far out at the sharp turns of an envelope
        let segments = c
            .points
            .windows(2)
            .filter(|q| q.iter().all(|p| p.0.is_finite() && p.1.is_finite()))
            .map(|q| PathElement::new(vec![q[0], q[1]], style));
        let s = chart.draw_series(segments).map_err(&err)?;
        if p.legend && !c.label.is_empty() {
            let color = c.color;
            s.label(c.label.as_str()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], Color::stroke_width(&color, 3))
            });
        }
    }
    if p.legend && labeled > 0 {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.7))
            .border_style(RGBColor(160, 160, 160))
            .label_font(("sans-serif", 12))
            .draw()
            .map_err(&err)?;
    }
    Ok(())
}

/// Draws `panels` in a `rows x cols` grid under `caption` and writes the PNG.
pub fn draw_figure(
    file: &Path,
    (w, h): (u32, u32),
    caption: &str,
    (rows, cols): (usize, usize),
    panels: &[Panel],
) -> Result<(), PlotError> {
    register_font()?;
    let mut rgb = vec![255u8; w as usize * h as usize * 3];
    {
        let err = draw_err(file);
        let root = Canvas::new(&mut rgb, (w, h))?.into_drawing_area();
        root.fill(&WHITE).map_err(&err)?;
        let body = root.titled(caption, ("sans-serif", 18)).map_err(&err)?;
        for (area, p) in body.split_evenly((rows, cols)).iter().zip(panels) {
            draw_panel(area, p, file)?;
        }
        root.present().map_err(&err)?;
    }
    write_png(file, (w, h), &rgb)
}

fn write_png(file: &Path, (w, h): (u32, u32), rgb: &[u8]) -> Result<(), PlotError> {
    let werr = |m: String| PlotError::Write {
        file: file.display().to_string(),
        message: m,
    };
    let f = File::create(file).map_err(|e| werr(e.to_string()))?;
    let mut enc = png::Encoder::new(BufWriter::new(f), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::High);
    let mut wr = enc.write_header().map_err(|e| werr(e.to_string()))?;
    wr.write_image_data(rgb).map_err(|e| werr(e.to_string()))?;
    wr.finish().map_err(|e| werr(e.to_string()))?;
    Ok(())
}

/// The figures of a run: file stem, size, and what each shows.
pub const FIGURES: [(&str, (u32, u32)); 5] = [
    ("angle", (1200, 700)),
    ("start-end", (1200, 800)),
    ("rapid", (1200, 650)),
    ("estimates", (1200, 900)),
    ("spectrum", (1200, 420)),
];

fn reference_name(r: &RunResult) -> &'static str {
    if r.has_truth {
        "truth"
    } else {
        "trapping at cycle ends"
    }
}

/// Whole run: integrated angle (deg) and its error (pulses) per axis.
pub fn angle_panels(r: &RunResult) -> Vec<Panel> {
    let f = &r.figures;
    let mut top = Vec::new();
    let mut bottom = Vec::new();
    for a in 0..3 {
        let mut p = Panel::new(
            format!("axis {}: integrated angle", Axis::ALL[a]),
            "time (s)",
            "angle (deg)",
        );
        p.legend = a == 0;
        p.curves.push(Curve::new(
            "truth",
            TRUTH,
            3,
            envelope(&f.angle_deg[2][a], 1.0),
        ));
        p.curves.push(Curve::new(
            "trapped (held at INS rate)",
            color_of(MethodId::Trapping),
            2,
            envelope(&f.angle_deg[1][a], 1.0),
        ));
        p.curves.push(Curve::new(
            "rlgd stripped",
            color_of(MethodId::Estimator),
            1,
            envelope(&f.angle_deg[0][a], 1.0),
        ));
        top.push(p);
        let mut q = Panel::new(
            format!("axis {}: error vs {}", Axis::ALL[a], reference_name(r)),
            "time (s)",
            "error (RLG pulses)",
        );
        q.legend = a == 0;
        // light min/max bands under the mean per pixel column
        let mut series = Vec::new();
        if r.has_truth {
            series.push(("trapped at cycle ends", MethodId::TrappingCycles, 2));
        }
        series.push(("rlgd stripped", MethodId::Estimator, 0));
        if r.has_truth {
            series.push(("oracle", MethodId::Oracle, 1));
        }
        for (_, m, i) in &series {
            q.curves
                .push(Curve::band(color_of(*m), 0.25, &f.error_pulses[*i][a]));
        }
        for (label, m, i) in &series {
            q.curves.push(Curve::new(
                format!("{label} (mean per column)"),
                color_of(*m),
                2,
                means(&f.error_pulses[*i][a], 1.0),
            ));
        }
        bottom.push(q);
    }
    top.into_iter().chain(bottom).collect()
}

/// Above this range of the reference angle in a zoom window (pulses) the
/// window shows the angles minus the reference: the motion would hide
/// pulse-level differences.
pub const ZOOM_MOTION_PULSES: f64 = 50.0;

/// Angle of `frames` in RLG pulses from the window's first reference value
/// (the truth, else rlgd's stripped angle), or, when the reference moves
/// more than [`ZOOM_MOTION_PULSES`], minus the reference, where the trapped
/// angle is drawn only at its cycle ends (held, it lags by hundreds of
/// pulses; otherwise the held staircase shows them). The flag says which.
fn window_curves(frames: &[Frame], a: usize, w_rad: f64) -> (Vec<Curve>, bool) {
    let t0 = frames.first().map_or(0.0, |x| x.t);
    let reference = |f: &Frame| {
        if f.truth[a].is_finite() {
            f.truth[a]
        } else {
            f.stripped[a]
        }
    };
    let (lo, hi) = frames
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), f| {
            (lo.min(reference(f)), hi.max(reference(f)))
        });
    let minus = (hi - lo) / w_rad > ZOOM_MOTION_PULSES;
    let base = frames.first().map_or(0.0, reference);
    let series = |pick: &dyn Fn(&Frame) -> f64| -> Vec<(f64, f64)> {
        frames
            .iter()
            .map(|f| {
                let r = if minus { reference(f) } else { base };
                (f.t - t0, (pick(f) - r) / w_rad)
            })
            .collect()
    };
    let cycles = frames
        .iter()
        .filter(|f| f.cycle_t[a].is_finite())
        .map(|f| {
            let r = if minus { f.cycle_ref[a] } else { base };
            (f.cycle_t[a] - t0, (f.trapped[a] - r) / w_rad)
        })
        .collect::<Vec<_>>();
    let mut v = Vec::new();
    if !minus {
        v.push(Curve::new(
            "trapped (held at INS rate)",
            color_of(MethodId::Trapping),
            2,
            series(&|f| f.trapped[a]),
        ));
    }
    v.push(Curve::new(
        "rlgd stripped",
        color_of(MethodId::Estimator),
        1,
        series(&|f| f.stripped[a]),
    ));
    v.push(Curve::new("truth", TRUTH, 2, series(&|f| f.truth[a])));
    if minus {
        v.push(Curve {
            dots: Some(3),
            ..Curve::new(
                "trapped at cycle ends",
                color_of(MethodId::TrappingCycles),
                1,
                cycles,
            )
        });
    }
    (v, minus)
}

fn w_rad(r: &RunResult, a: usize) -> f64 {
    r.rlg_pulse_arcsec[a] * std::f64::consts::PI / 648_000.0
}

/// The first and last second: integrated angles at INS rate, in pulses
/// (the paper's Figs. 3-4), one row per axis.
pub fn start_end_panels(r: &RunResult) -> Vec<Panel> {
    let f = &r.figures;
    let mut v = Vec::new();
    for a in 0..3 {
        for (i, (frames, name)) in [(&f.start, "start"), (&f.end, "end")]
            .into_iter()
            .enumerate()
        {
            let t0 = frames.first().map_or(0.0, |x| x.t);
            let (curves, minus) = window_curves(frames, a, w_rad(r, a));
            let reference = if r.has_truth { "truth" } else { "stripped" };
            let mut p = Panel::new(
                format!(
                    "axis {}: {name}, from t = {:.1} s{}",
                    Axis::ALL[a],
                    t0,
                    if minus {
                        format!(" (minus {reference})")
                    } else {
                        String::new()
                    }
                ),
                "time in window (s)",
                &if minus {
                    format!("angle - {reference} (RLG pulses)")
                } else {
                    "angle (RLG pulses)".to_string()
                },
            );
            p.legend = a == 0 && i == 0;
            p.curves = curves;
            v.push(p);
        }
    }
    v
}

/// The rapid-attitude-change window of each axis (the paper's Fig. 2):
/// angle in deg and error against truth in arcsec, in ms around the peak.
pub fn rapid_panels(r: &RunResult) -> Vec<Panel> {
    let mut top = Vec::new();
    let mut bottom = Vec::new();
    for a in 0..3 {
        let rw = &r.figures.rapid[a];
        let t_peak = rw.frames.get(rw.peak).map_or(0.0, |x| x.t);
        let deg = 180.0 / std::f64::consts::PI;
        let series = |pick: &dyn Fn(&Frame) -> f64, scale: f64| -> Vec<(f64, f64)> {
            rw.frames
                .iter()
                .map(|f| ((f.t - t_peak) * 1e3, pick(f) * scale))
                .collect()
        };
        let mut p = Panel::new(
            format!(
                "axis {}: t = {:.3} s, |rate| {} deg/s",
                Axis::ALL[a],
                t_peak,
                super::fmt_num(rw.rate_dps)
            ),
            "time from peak rate (ms)",
            "angle (deg)",
        );
        p.legend = a == 0;
        p.curves
            .push(Curve::new("truth", TRUTH, 3, series(&|f| f.truth[a], deg)));
        p.curves.push(Curve::new(
            "trapped (held at INS rate)",
            color_of(MethodId::Trapping),
            2,
            series(&|f| f.trapped[a], deg),
        ));
        p.curves.push(Curve::new(
            "rlgd stripped",
            color_of(MethodId::Estimator),
            2,
            series(&|f| f.stripped[a], deg),
        ));
        top.push(p);
        let arcsec = 648_000.0 / std::f64::consts::PI;
        let (title, reference): (String, &dyn Fn(&Frame) -> f64) = if r.has_truth {
            (
                format!("axis {}: error vs truth", Axis::ALL[a]),
                &|f: &Frame| f.truth[a],
            )
        } else {
            (
                format!("axis {}: trapped - stripped", Axis::ALL[a]),
                &|f: &Frame| f.stripped[a],
            )
        };
        let y_desc = if r.has_truth {
            "error (arcsec)"
        } else {
            "trapped - stripped (arcsec)"
        };
        let mut q = Panel::new(title, "time from peak rate (ms)", y_desc);
        q.legend = a == 0;
        q.curves.push(Curve::new(
            "trapped (held at INS rate)",
            color_of(MethodId::Trapping),
            2,
            series(&|f| f.trapped[a] - reference(f), arcsec),
        ));
        if r.has_truth {
            q.curves.push(Curve::new(
                "rlgd stripped",
                color_of(MethodId::Estimator),
                2,
                series(&|f| f.stripped[a] - reference(f), arcsec),
            ));
        }
        bottom.push(q);
    }
    top.into_iter().chain(bottom).collect()
}

/// Estimates after the warm-up: V/F bias, K, dither frequency and phase
/// mismatch per axis (rows), against truth when given.
pub fn estimate_panels(r: &RunResult) -> Vec<Panel> {
    // in the order of FigureData::estimates
    let names = [
        ("gain K", "K (RLG/VF counts)"),
        ("V/F bias", "bias (deg/s)"),
        ("dither frequency - nominal", "offset (Hz)"),
        ("V/F phase lag", "lag (deg)"),
    ];
    let order = [1usize, 0, 2, 3]; // bias first, as in the issue
    let mut v = Vec::new();
    for &q in &order {
        for a in 0..3 {
            let (what, unit) = names[q];
            let mut p = Panel::new(format!("axis {}: {what}", Axis::ALL[a]), "time (s)", unit);
            p.legend = a == 0;
            let e = &r.figures.estimates;
            p.curves.push(Curve::band(
                color_of(MethodId::Estimator),
                0.35,
                &e[2 * q][a],
            ));
            p.curves.push(Curve::new(
                "rlgd estimate (band: min/max per column)",
                color_of(MethodId::Estimator),
                1,
                means(&e[2 * q][a], 1.0),
            ));
            if r.has_truth {
                p.curves.push(Curve::new(
                    "truth",
                    TRUTH,
                    1,
                    envelope(&e[2 * q + 1][a], 1.0),
                ));
            }
            v.push(p);
        }
    }
    v
}

/// Spectrum of the stripped increments around each dither frequency.
pub fn spectrum_panels(r: &RunResult) -> Vec<Panel> {
    let s = &r.figures.spectrum;
    let mut v = Vec::new();
    for a in 0..3 {
        let mut p = Panel::new(
            format!(
                "axis {}: around {:.2} Hz ({} blocks of 1 s)",
                Axis::ALL[a],
                s.center_hz[a],
                s.blocks
            ),
            "frequency - dither frequency (Hz)",
            "amplitude (RLG counts)",
        );
        p.legend = a == 0;
        p.y_scale = YScale::Log10;
        // the baselines first, rlgd over them, the oracle on top
        let rank = |m: &MethodId| match m {
            MethodId::Estimator => 1,
            MethodId::Oracle => 2,
            _ => 0,
        };
        let mut lanes: Vec<_> = s.lanes.iter().collect();
        lanes.sort_by_key(|(m, _)| rank(m));
        for (m, amp) in lanes {
            let pts = s
                .offsets_hz
                .iter()
                .zip(&amp[a])
                .filter(|(_, y)| **y > 0.0)
                .map(|(x, y)| (*x, y.log10()))
                .collect();
            let width = if *m == MethodId::Estimator { 2 } else { 1 };
            p.curves
                .push(Curve::new(m.label(), color_of(*m), width, pts));
        }
        v.push(p);
    }
    v
}

/// Draws every figure of `r` into `dir` as `<prefix>-<name>.png`; returns
/// the files in [`FIGURES`] order.
pub fn draw_all(
    r: &RunResult,
    dir: &Path,
    prefix: &str,
    title: &str,
) -> Result<Vec<String>, PlotError> {
    let mut files = Vec::new();
    for (name, size) in FIGURES {
        let (caption, grid, panels) = match name {
            "angle" => (
                format!("{title}: integrated angle over the run"),
                (2, 3),
                angle_panels(r),
            ),
            "start-end" => (
                format!("{title}: integrated angle at the start and the end (paper Figs. 3-4)"),
                (3, 2),
                start_end_panels(r),
            ),
            "rapid" => (
                format!("{title}: rapid attitude change at INS rate (paper Fig. 2)"),
                (2, 3),
                rapid_panels(r),
            ),
            "estimates" => (
                format!("{title}: estimates over time"),
                (4, 3),
                estimate_panels(r),
            ),
            _ => (
                format!("{title}: spectrum of the stripped rate around the dither frequency"),
                (1, 3),
                spectrum_panels(r),
            ),
        };
        let file = format!("{prefix}-{name}.png");
        draw_figure(&dir.join(&file), size, &caption, grid, &panels)?;
        files.push(file);
    }
    Ok(files)
}
