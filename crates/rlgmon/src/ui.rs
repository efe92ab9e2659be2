//! The dashboard: one ratatui frame drawn from a [`Monitor`] (or from the
//! view frozen by `p`), with the selected axis' detail. Drawing is pure:
//! [`draw`] renders into any backend, [`render_lines`] into ratatui's
//! `TestBackend` and returns the screen as text (tests, captures).
//!
//! ```text
//!  rlgmon │ OK │ daemon running, health 0.04 s old │ config <embedded default> │ 2026-05-01T10:00:00Z
//! ┌ status ────────────────────────────────────────────────────────────────────────────┐
//! │ OK: stripping healthy on all three axes                                            │
//! └────────────────────────────────────────────────────────────────────────────────────┘
//! ┌ axes ──────────────────────────────────────────┐┌ pipeline ─────────────────────────┐
//! │ state, reason, K, V/F bias (counts, deg/h), ... ││ rate, gaps, lost frames, latency  │
//! └─────────────────────────────────────────────────┘└───────────────────────────────────┘
//! ┌ axis x: bias, K, dither over the last minutes ─┐┌ stages ───────────────────────────┐
//! └─────────────────────────────────────────────────┘└───────────────────────────────────┘
//!  q quit   p pause   ←/→ axis
//! ```

use ratatui::backend::TestBackend;
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Cell, Paragraph, Row, Sparkline, Table, Wrap};
use ratatui::{Frame, Terminal};

use rlg_types::Axis;

use crate::model::{AxisView, Daemon, DitherWarning, HistPoint, Monitor, Snapshot, Status};
use crate::text::{fixed, signed, utc_now};

/// A key the dashboard understands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    /// `q`, Esc or Ctrl-C.
    Quit,
    /// `p`: freeze or unfreeze the view.
    Pause,
    /// Left or up arrow: the previous axis.
    Prev,
    /// Right or down arrow: the next axis.
    Next,
}

/// What the user chose: the axis in detail, and a frozen view while paused.
#[derive(Debug, Clone)]
pub struct UiState {
    /// Axis shown in detail.
    pub selected: Axis,
    frozen: Option<Frozen>,
}

impl Default for UiState {
    fn default() -> Self {
        Self {
            selected: Axis::X,
            frozen: None,
        }
    }
}

#[derive(Debug, Clone)]
struct Frozen {
    snapshot: Snapshot,
    history: Vec<HistPoint>,
    at: String,
}

impl UiState {
    /// Axis x selected, not paused.
    pub fn new() -> Self {
        Self::default()
    }

    /// True while paused.
    pub fn paused(&self) -> bool {
        self.frozen.is_some()
    }

    /// Applies a key (`now_ns`: when, for the view `p` freezes); true if the
    /// user asked to quit.
    pub fn on_key(&mut self, key: Key, mon: &Monitor, now_ns: u64) -> bool {
        match key {
            Key::Quit => return true,
            Key::Pause => {
                self.frozen = match self.frozen {
                    Some(_) => None,
                    None => Some(Frozen {
                        snapshot: mon.snapshot(now_ns),
                        history: mon.history().copied().collect(),
                        at: utc_now(),
                    }),
                }
            }
            Key::Prev => self.selected = Axis::ALL[(self.selected.index() + 2) % 3],
            Key::Next => self.selected = Axis::ALL[(self.selected.index() + 1) % 3],
        }
        false
    }
}

fn status_color(s: Status) -> Color {
    match s {
        Status::Ok => Color::Green,
        Status::Degraded => Color::Yellow,
        Status::Failed => Color::Red,
    }
}

/// Draws the dashboard for `mon` at `now_ns` (or the frozen view).
pub fn draw(f: &mut Frame, mon: &Monitor, ui: &UiState, now_ns: u64) {
    match &ui.frozen {
        Some(z) => draw_view(f, &z.snapshot, &z.history, ui, Some(&z.at)),
        None => {
            let s = mon.snapshot(now_ns);
            let h: Vec<HistPoint> = mon.history().copied().collect();
            draw_view(f, &s, &h, ui, None);
        }
    }
}

/// Draws the dashboard into a `width` x `height` `TestBackend` and returns
/// its rows as text.
pub fn render_lines(
    mon: &Monitor,
    ui: &UiState,
    now_ns: u64,
    width: u16,
    height: u16,
) -> Vec<String> {
    // the test backend cannot fail (its error type is Infallible)
    let Ok(mut t) = Terminal::new(TestBackend::new(width, height));
    let Ok(_) = t.draw(|f| draw(f, mon, ui, now_ns));
    let buf = t.backend().buffer();
    let area = buf.area;
    (area.top()..area.bottom())
        .map(|y| {
            (area.left()..area.right())
                .map(|x| buf[(x, y)].symbol())
                .collect::<String>()
        })
        .collect()
}

fn draw_view(
    f: &mut Frame,
    s: &Snapshot,
    history: &[HistPoint],
    ui: &UiState,
    paused_at: Option<&str>,
) {
    let n_problems = s.problems.len().min(6) as u16;
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Length(1),
            Constraint::Length(n_problems + 3),
            Constraint::Length(19),
            Constraint::Min(9),
            Constraint::Length(1),
        ])
        .split(f.area());
    header(f, rows[0], s, paused_at);
    status(f, rows[1], s);
    let mid = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Percentage(62), Constraint::Percentage(38)])
        .split(rows[2]);
    axes(f, mid[0], s, ui.selected);
    pipeline(f, mid[1], s);
    let bottom = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Percentage(62), Constraint::Percentage(38)])
        .split(rows[3]);
    detail(f, bottom[0], s, history, ui.selected);
    stages(f, bottom[1], s);
    footer(f, rows[4], paused_at.is_some());
}

fn header(f: &mut Frame, area: Rect, s: &Snapshot, paused_at: Option<&str>) {
    let daemon = match s.daemon {
        Daemon::Running => format!("daemon running, health {} s old", fixed(s.health_age_s, 2)),
        Daemon::Waiting => "rlg/health open, waiting for the first message".into(),
        Daemon::NoDaemon => "no daemon".into(),
        Daemon::Stale => "daemon stale".into(),
    };
    let mut spans = vec![
        Span::styled(" rlgmon ", Style::default().add_modifier(Modifier::BOLD)),
        Span::raw("│ "),
        Span::styled(
            format!(" {} ", s.status.word()),
            Style::default()
                .fg(Color::Black)
                .bg(status_color(s.status))
                .add_modifier(Modifier::BOLD),
        ),
        Span::raw(format!(" │ {daemon} │ config {} │ ", s.config)),
    ];
    match paused_at {
        Some(at) => spans.push(Span::styled(
            format!("PAUSED at {at}"),
            Style::default()
                .fg(Color::Black)
                .bg(Color::Cyan)
                .add_modifier(Modifier::BOLD),
        )),
        None => spans.push(Span::raw(utc_now())),
    }
    f.render_widget(Paragraph::new(Line::from(spans)), area);
}

fn status(f: &mut Frame, area: Rect, s: &Snapshot) {
    let color = status_color(s.status);
    let bold = Style::default().fg(color).add_modifier(Modifier::BOLD);
    let head = match s.daemon {
        Daemon::NoDaemon => {
            let prefix = std::env::var("RLGD_IOX2_PREFIX").unwrap_or_else(|_| "default".into());
            format!(
                "NO DAEMON: no rlgd is publishing rlg/health (iceoryx2 prefix {prefix}); start `rlgd run`; looking again every 0.2 s"
            )
        }
        Daemon::Stale => match &s.last_seen {
            Some(l) => format!(
                "STALE: no health for {:.1} s (last seq {}): the daemon stopped publishing; its numbers are not shown",
                l.age_s, l.seq
            ),
            None => "STALE: rlg/health has a publisher but sends nothing".into(),
        },
        Daemon::Waiting => "WAITING for the first health message".into(),
        Daemon::Running => match s.status {
            Status::Ok => "OK: stripping healthy on all three axes".into(),
            st => format!(
                "{}: {} problem{}",
                st.word(),
                s.problems.len(),
                if s.problems.len() == 1 { "" } else { "s" }
            ),
        },
    };
    let mut lines = vec![Line::from(Span::styled(head, bold))];
    let shown = area.height.saturating_sub(3) as usize;
    for p in s.problems.iter().take(shown) {
        lines.push(Line::from(vec![
            Span::styled(
                format!(" {:<8} ", p.level.word()),
                Style::default().fg(status_color(p.level)),
            ),
            Span::raw(p.text.clone()),
        ]));
    }
    if s.problems.len() > shown {
        lines.push(Line::from(format!(
            " ... {} more (rlgmon --once --json lists all)",
            s.problems.len() - shown
        )));
    }
    let block = Block::default()
        .borders(Borders::ALL)
        .border_style(Style::default().fg(color))
        .title(" status ");
    f.render_widget(
        Paragraph::new(lines).block(block).wrap(Wrap { trim: true }),
        area,
    );
}

/// One row of the axes table: label, then a cell per axis.
fn axis_rows(axes: Option<&[AxisView]>) -> Vec<(String, [Cell<'static>; 3])> {
    let dash = || std::array::from_fn(|_| Cell::from("—"));
    type RowFn = fn(&AxisView) -> Cell<'static>;
    let rows: [(&str, RowFn); 16] = [
        ("state", |a| {
            let c = match a.state.as_str() {
                "converged" => Color::Green,
                "warming" => Color::Yellow,
                _ => Color::Red,
            };
            Cell::from(a.state.clone()).style(Style::default().fg(c))
        }),
        ("reason", |a| {
            let c = if a.reason == "ok" {
                Color::Green
            } else {
                Color::Red
            };
            Cell::from(a.reason.clone()).style(Style::default().fg(c))
        }),
        ("valid", |a| {
            if a.valid {
                Cell::from("yes").style(Style::default().fg(Color::Green))
            } else {
                Cell::from("NO").style(Style::default().fg(Color::Red))
            }
        }),
        ("K (nominal)", |a| {
            Cell::from(format!("{} ({:.4})", fixed(a.k_gain, 6), a.k_nominal))
        }),
        ("K - nominal", |a| {
            Cell::from(format!("{} %", signed(a.k_error_pct, 3)))
        }),
        ("V/F bias", |a| {
            Cell::from(format!("{} counts", signed(a.bias_counts, 5)))
        }),
        ("  as rate", |a| {
            Cell::from(format!("{} deg/h", signed(a.bias_deg_h, 2)))
        }),
        ("dither freq", |a| {
            Cell::from(format!("{} Hz", fixed(a.freq_hz, 3)))
        }),
        ("  - nominal", |a| {
            Cell::from(format!(
                "{} Hz (of {:.1})",
                signed(a.freq_offset_hz, 3),
                a.nominal_hz
            ))
        }),
        ("phase mismatch", |a| {
            Cell::from(format!(
                "{} mrad ({} deg)",
                fixed(a.phase_rad.map(|p| p * 1e3), 2),
                fixed(a.phase_rad.map(f64::to_degrees), 3)
            ))
        }),
        ("fit residual", |a| {
            Cell::from(format!("{} counts", fixed(a.residual_counts, 3)))
        }),
        ("dither RLG", |a| {
            Cell::from(format!(
                "{} cts {} deg/s",
                fixed(a.amp_rlg_counts, 1),
                fixed(a.dither_peak_dps, 1)
            ))
        }),
        ("dither V/F", |a| {
            Cell::from(format!("{} counts", fixed(a.amp_vf_counts, 1)))
        }),
        ("lock-in", |a| match a.dither_warning {
            None => Cell::from("no").style(Style::default().fg(Color::Green)),
            Some(DitherWarning::Stopped) => Cell::from("DITHER STOPPED").style(
                Style::default()
                    .fg(Color::White)
                    .bg(Color::Red)
                    .add_modifier(Modifier::BOLD),
            ),
            Some(DitherWarning::Collapsed) => Cell::from("DITHER COLLAPSED").style(
                Style::default()
                    .fg(Color::Black)
                    .bg(Color::Yellow)
                    .add_modifier(Modifier::BOLD),
            ),
        }),
        ("strip - trap", |a| {
            let c = if a.integrity_alarm {
                Color::Red
            } else {
                Color::Reset
            };
            Cell::from(format!(
                "{} p (worst {})",
                signed(a.integrity_pulses, 2),
                fixed(a.integrity_worst_pulses, 2)
            ))
            .style(Style::default().fg(c))
        }),
        ("stand-in", |a| {
            let s = if a.stand_in { "NOW" } else { "no" };
            let c = if a.stand_in { Color::Red } else { Color::Reset };
            Cell::from(format!("{s} ({} samples)", a.stand_in_samples))
                .style(Style::default().fg(c))
        }),
    ];
    rows.iter()
        .map(|(label, cell)| {
            let cells = match axes {
                Some(ax) if ax.len() == 3 => std::array::from_fn(|k| cell(&ax[k])),
                _ => dash(),
            };
            (label.to_string(), cells)
        })
        .collect()
}

fn axes(f: &mut Frame, area: Rect, s: &Snapshot, selected: Axis) {
    let header = Row::new(
        std::iter::once(Cell::from("")).chain(Axis::ALL.into_iter().map(|n| {
            if n == selected {
                Cell::from(format!("▶ axis {n}")).style(
                    Style::default()
                        .fg(Color::Cyan)
                        .add_modifier(Modifier::BOLD | Modifier::UNDERLINED),
                )
            } else {
                Cell::from(format!("  axis {n}"))
                    .style(Style::default().add_modifier(Modifier::BOLD))
            }
        })),
    );
    let rows = axis_rows(s.axes.as_deref())
        .into_iter()
        .map(|(label, cells)| Row::new(std::iter::once(Cell::from(label)).chain(cells)));
    let t = Table::new(
        rows,
        [
            Constraint::Length(15),
            Constraint::Ratio(1, 3),
            Constraint::Ratio(1, 3),
            Constraint::Ratio(1, 3),
        ],
    )
    .header(header)
    .block(Block::default().borders(Borders::ALL).title(" axes "));
    f.render_widget(t, area);
}

fn pipeline(f: &mut Frame, area: Rect, s: &Snapshot) {
    let block = Block::default().borders(Borders::ALL).title(" pipeline ");
    let Some(p) = &s.pipeline else {
        f.render_widget(Paragraph::new("—").block(block), area);
        return;
    };
    let kv = |k: &str, v: String| {
        Line::from(vec![
            Span::styled(
                format!("{k:<13}"),
                Style::default().add_modifier(Modifier::BOLD),
            ),
            Span::raw(v),
        ])
    };
    let integrity = s
        .axes
        .as_deref()
        .map(|ax| {
            ax.iter()
                .map(|a| format!("{} {}", a.axis, signed(a.integrity_pulses, 2)))
                .collect::<Vec<_>>()
                .join("  ")
        })
        .unwrap_or_default();
    let src = &p.source;
    let lines = vec![
        kv(
            "sample rate",
            format!("{:.1} Hz (nominal {:.0})", p.rate_hz, p.nominal_rate_hz),
        ),
        kv("seq", format!("{}  published {}", p.seq, p.published)),
        kv("source", format!("{} samples", src.samples)),
        kv(
            "latency",
            format!(
                "p50 {}  p99 {}  max {} us",
                fixed(p.latency_us.p50, 0),
                fixed(p.latency_us.p99, 0),
                fixed(p.latency_us.max, 0)
            ),
        ),
        kv(
            "gaps",
            format!(
                "{} samples (source {}, periods missing {})",
                p.gap_samples, src.gaps, src.missing
            ),
        ),
        kv(
            "lost frames",
            format!(
                "{}  late {}  dropped {}",
                src.lost_frames, src.late_frames, src.dropped_frames
            ),
        ),
        kv(
            "frames",
            format!(
                "{}  dup {}  reordered {}  resyncs {}",
                src.frames, src.duplicates, src.reordered, src.resyncs
            ),
        ),
        kv("fusion drops", format!("{}", p.fusion_dropped)),
        kv(
            "errors",
            format!(
                "{} (+{} in {:.0} s)",
                p.errors, p.errors_in_window, p.window_s
            ),
        ),
        kv("stand-ins", format!("{} messages", p.stand_ins)),
        kv("restarts", format!("{} axis (re)starts", p.restarts)),
        kv("strip - trap", format!("{integrity} pulses")),
        kv("source age", format!("{} s", fixed(p.source_age_s, 2))),
    ];
    f.render_widget(Paragraph::new(lines).block(block), area);
}

/// `values` scaled to 8..=100 between their min and max (the minimum still
/// shows as a low bar; NaN: absent), with that min and max.
fn scaled(values: &[f64]) -> (Vec<Option<u64>>, Option<(f64, f64)>) {
    let (lo, hi) = values
        .iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    if !lo.is_finite() {
        return (vec![None; values.len()], None);
    }
    let span = hi - lo;
    let bars = values
        .iter()
        .map(|&v| {
            v.is_finite().then(|| {
                if span > 0.0 {
                    8 + ((v - lo) / span * 92.0).round() as u64
                } else {
                    50
                }
            })
        })
        .collect();
    (bars, Some((lo, hi)))
}

fn detail(f: &mut Frame, area: Rect, s: &Snapshot, history: &[HistPoint], axis: Axis) {
    let (name, a) = (axis, axis.index());
    let width = area.width.saturating_sub(2) as usize;
    let pts = &history[history.len().saturating_sub(width)..];
    let span_s = match (pts.first(), pts.last()) {
        (Some(p0), Some(p1)) => (p1.t_ns.saturating_sub(p0.t_ns)) as f64 / 1e9,
        _ => 0.0,
    };
    let block = Block::default().borders(Borders::ALL).title(format!(
        " axis {name}: V/F bias, K and dither over the last {span_s:.0} s (1 point/s; ←/→ picks the axis) "
    ));
    let inner = block.inner(area);
    f.render_widget(block, area);
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Length(1),
            Constraint::Length(1),
            Constraint::Fill(1),
            Constraint::Length(1),
            Constraint::Fill(1),
            Constraint::Length(1),
            Constraint::Fill(1),
        ])
        .split(inner);
    let now = s.axes.as_deref().and_then(|ax| ax.get(a));
    let facts = match now {
        Some(v) => format!(
            "{} ({}) │ cycles {} │ seq {} │ strip - trap {} p (worst {}) │ stood in {} samples",
            v.state,
            v.reason,
            v.dither_cycles,
            v.last_seq,
            signed(v.integrity_pulses, 2),
            fixed(v.integrity_worst_pulses, 2),
            v.stand_in_samples
        ),
        None => "no current values (see the status above); the history stays".into(),
    };
    f.render_widget(Paragraph::new(facts), rows[0]);
    let rows = &rows[1..];
    type Series = (
        &'static str,
        fn(&HistPoint, usize) -> f64,
        Option<f64>,
        usize,
        &'static str,
    );
    let series: [Series; 3] = [
        (
            "V/F bias",
            |p, a| p.bias_deg_h[a],
            now.and_then(|v| v.bias_deg_h),
            2,
            "deg/h",
        ),
        ("K", |p, a| p.k_gain[a], now.and_then(|v| v.k_gain), 6, ""),
        (
            "dither RLG",
            |p, a| p.amp_rlg_counts[a],
            now.and_then(|v| v.amp_rlg_counts),
            1,
            "counts",
        ),
    ];
    for (k, (label, get, current, d, unit)) in series.iter().enumerate() {
        let values: Vec<f64> = pts.iter().map(|p| get(p, a)).collect();
        let (bars, range) = scaled(&values);
        let range = range
            .map(|(lo, hi)| format!("range {lo:.d$} .. {hi:.d$}", d = *d))
            .unwrap_or_else(|| "no history yet".into());
        let text = format!("{label:<11} now {} {unit}   {range}", fixed(*current, *d));
        if let Some(r) = rows.get(2 * k) {
            f.render_widget(
                Paragraph::new(text).style(Style::default().add_modifier(Modifier::BOLD)),
                *r,
            );
        }
        if let Some(r) = rows.get(2 * k + 1) {
            let color = [Color::Magenta, Color::Cyan, Color::Blue][k];
            f.render_widget(
                Sparkline::default()
                    .data(bars)
                    .max(100)
                    .style(Style::default().fg(color)),
                *r,
            );
        }
    }
}

fn stages(f: &mut Frame, area: Rect, s: &Snapshot) {
    let Some(v) = &s.stages else {
        f.render_widget(
            Paragraph::new("no rlg/stages (no supervisor seen)")
                .block(Block::default().borders(Borders::ALL).title(" stages ")),
            area,
        );
        return;
    };
    let title = if v.stale {
        format!(" stages: STALE ({:.0} s old) ", v.age_s)
    } else {
        format!(" stages (supervisor CPU {:.1} %) ", v.supervisor_cpu_pct)
    };
    let header = Row::new(["stage", "up", "pid", "CPU %", "RSS MiB", "restarts"])
        .style(Style::default().add_modifier(Modifier::BOLD));
    let rows = v.stages.iter().map(|st| {
        let up = if st.up {
            Cell::from("up").style(Style::default().fg(Color::Green))
        } else {
            Cell::from("DOWN").style(Style::default().fg(Color::Red))
        };
        Row::new([
            Cell::from(st.name),
            up,
            Cell::from(st.pid.to_string()),
            Cell::from(format!("{:.1}", st.cpu_pct)),
            Cell::from(format!("{:.1}", st.rss_kib as f64 / 1024.0)),
            Cell::from(st.restarts.to_string()).style(Style::default().fg(if st.restarts > 0 {
                Color::Yellow
            } else {
                Color::Reset
            })),
        ])
    });
    let t = Table::new(
        rows,
        [
            Constraint::Length(12),
            Constraint::Length(5),
            Constraint::Length(8),
            Constraint::Length(6),
            Constraint::Length(8),
            Constraint::Length(8),
        ],
    )
    .header(header)
    .block(Block::default().borders(Borders::ALL).title(title));
    f.render_widget(t, area);
}

fn footer(f: &mut Frame, area: Rect, paused: bool) {
    let key = |k: &'static str| Span::styled(k, Style::default().add_modifier(Modifier::REVERSED));
    let mut spans = vec![
        Span::raw(" "),
        key(" q "),
        Span::raw(" quit  "),
        key(" p "),
        Span::raw(if paused { " resume  " } else { " pause  " }),
        key(" ←/→ "),
        Span::raw(" axis  "),
        Span::raw("│ rlgmon --once --json for scripts, --watch for logs"),
    ];
    if paused {
        spans.push(Span::styled(
            "   PAUSED: the view is frozen",
            Style::default()
                .fg(Color::Cyan)
                .add_modifier(Modifier::BOLD),
        ));
    }
    f.render_widget(Paragraph::new(Line::from(spans)), area);
}
