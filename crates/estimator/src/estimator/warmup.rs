//! The warm-up: samples buffered until convergence, then replayed at the
//! acquired frequency so that warm-up errors do not stay in the angle.

use super::recon::{advance_increments, predict};
use crate::fit::{Fit, Fitted};
use crate::lse::VF;
use crate::osc::Osc;

/// A buffered sample: its counts, periods, the bias sum it was (or, after
/// the replay, is) stripped with, the model phasor `e^{j p}` at its end and
/// the V/F dither phasor there (NaN: none; see
/// [`super::bias::Bias`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Entry {
    pub vf: f64,
    pub rlg: f64,
    pub span: u32,
    pub missing: u32,
    pub bias: f64,
    pub ph: (f64, f64),
    pub dither: (f64, f64),
}

impl Default for Entry {
    fn default() -> Self {
        Self {
            vf: 0.0,
            rlg: 0.0,
            span: 0,
            missing: 0,
            bias: 0.0,
            ph: (1.0, 0.0),
            dither: (f64::NAN, f64::NAN),
        }
    }
}

/// The warm-up buffer.
///
/// Invariant: `Theta` (the live sum, [`super::recon::Recon::theta`]) counts
/// every pulse once: the buffer's entries plus the frozen part
/// (`theta_frozen`, the oldest halves dropped from a full buffer) are all
/// the increments since the start.
#[derive(Debug, Clone)]
pub(crate) struct Warmup {
    /// The buffered entries.
    pub buf: Vec<Entry>,
    /// The replay's indices of the entries in its fit.
    idx: Vec<u32>,
    /// The frozen entries' sum of `vf - b`.
    theta_frozen: f64,
    /// Entries the warm-up buffer holds.
    cap: usize,
    /// Period before the buffer's first entry (the replay's start).
    pub start: u64,
    /// After a drain: the last two frozen increments `(delta_{k-1}, delta_k)`.
    frozen_tail: Option<(f64, f64)>,
    /// The virtual increments `(delta_{-1}, delta_{-2})` before the first
    /// entry, taken before the first drain.
    start_virtual: (f64, f64),
}

/// `Theta` recomputed over the buffer ([`Warmup::rebuild`]).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Rebuilt {
    pub theta: f64,
    pub d_last: f64,
    pub d_prev: f64,
    /// The constants of the segment boundaries inside the warm-up (gaps).
    pub corr: f64,
    /// The virtual increments `(delta_{-1}, delta_{-2})` before the start,
    /// whose taps' term the reconstruction adds with the taps of the moment
    /// ([`super::recon::Recon::start`]).
    pub start: (f64, f64),
}

impl Warmup {
    /// A buffer of `cap` entries (allocated here only).
    pub fn new(cap: usize) -> Self {
        Self {
            buf: Vec::with_capacity(cap),
            idx: Vec::with_capacity(cap),
            theta_frozen: 0.0,
            cap,
            start: 0,
            frozen_tail: None,
            start_virtual: (0.0, 0.0),
        }
    }

    /// Empties the buffer and the frozen part (the start stays).
    pub fn reset(&mut self) {
        self.buf.clear();
        self.idx.clear();
        self.theta_frozen = 0.0;
        self.frozen_tail = None;
        self.start_virtual = (0.0, 0.0);
    }

    /// Appends to the buffer; a full buffer (a warm-up longer than it
    /// holds) first freezes its oldest half: their increments `vf - b`
    /// (with the biases they were stripped with live) leave the replay and
    /// are kept as `theta_frozen`; the virtual increments before the start
    /// and the last two frozen increments are kept for the replay's start.
    /// `Theta` is the live sum over all of them and is not touched: each
    /// pulse counts once. `cw = cos Omega`.
    #[inline]
    pub fn push(&mut self, e: Entry, cw: f64) {
        // the capacity given at construction (a clone's Vec may have less)
        if self.buf.len() >= self.cap {
            self.freeze_oldest(self.buf.len() / 2, cw);
        }
        self.buf.push(e);
    }

    /// Freezes the buffer's oldest `count` entries (see [`Self::push`]);
    /// the replay then starts after them.
    fn freeze_oldest(&mut self, count: usize, cw: f64) {
        let count = count.min(self.buf.len());
        if count == 0 {
            return;
        }
        if self.frozen_tail.is_none() {
            self.start_virtual = self.start_virtual(cw);
        }
        let (mut d_prev, mut d_last) = self.frozen_tail.unwrap_or((0.0, 0.0));
        let mut frozen = 0.0;
        for x in self.buf.drain(..count) {
            let d = x.vf - x.bias;
            frozen += d;
            (d_prev, d_last) = advance_increments(d_prev, d_last, d, x.span, cw);
            self.start += x.missing as u64 + x.span as u64;
        }
        self.theta_frozen += frozen;
        self.frozen_tail = Some((d_prev, d_last));
        self.idx.clear();
    }

    /// The virtual increments before the warm-up's first real entry,
    /// `(delta_{-1}, delta_{-2})`, continued backwards by the sinusoid
    /// recursion from its first two increments.
    fn start_virtual(&self, cw: f64) -> (f64, f64) {
        let mut real = self.buf.iter();
        let (Some(e0), Some(e1)) = (real.next(), real.next()) else {
            return (0.0, 0.0);
        };
        if e0.span != 1 || e1.span != 1 || e1.missing != 0 {
            return (0.0, 0.0);
        }
        let (d0, d1) = (e0.vf - e0.bias, e1.vf - e1.bias);
        let dm1 = 2.0 * cw * d0 - d1;
        (dm1, 2.0 * cw * dm1 - d0)
    }

    /// Replays the buffer through the rectangular fit `rf` at the acquired
    /// frequency `omega`: each entry's window (left edge for the first
    /// window's rows, causal for the rest) gives its bias (`x3`, what the
    /// level filter's replay starts from) and its dither phasor (the
    /// filter's measurement). Each entry's causal window also goes to
    /// `window(fit, periods)` (the gain average's replay). Returns the
    /// replay's oscillator.
    pub fn replay(
        &mut self,
        rf: &mut Fit,
        omega: f64,
        n: usize,
        mut window: impl FnMut(&Fitted, f64),
    ) -> Osc {
        let mut osc = Osc::new(omega);
        let cs = osc.cs();
        replay(
            rf,
            &mut osc,
            &mut self.buf,
            &mut self.idx,
            self.start,
            n,
            |e| [e.vf, e.rlg],
            |e, f, m, tau, causal| {
                e.bias = f.bias_sum(VF, m, tau);
                e.dither = super::bias::phasor_at(f, cs, e.ph);
                if causal {
                    window(f, e.span as f64);
                }
            },
        );
        osc
    }

    /// `Theta` in order, the virtual increments before the start and the
    /// segment constants of every gap of the warm-up (backward recursion
    /// from the two increments after it), the latter with the taps `(u,
    /// v)` of now. A drained buffer continues the frozen part's increments
    /// and keeps the virtual increments taken before the first drain.
    pub fn rebuild(&self, (u, v): (f64, f64), cw: f64, n: usize) -> Rebuilt {
        let len = self.buf.len();
        let drained = self.frozen_tail.is_some();
        let mut theta = self.theta_frozen;
        let (mut d_prev, mut d_last) = self.frozen_tail.unwrap_or((0.0, 0.0));
        let mut corr = 0.0;
        let mut start = if drained {
            self.start_virtual
        } else {
            (0.0, 0.0)
        };
        let mut first = !drained;
        for i in 0..len {
            let e = self.buf[i];
            let d = e.vf - e.bias;
            if first || e.missing > 0 {
                if !first {
                    corr += u * d_last + v * d_prev;
                }
                let next = self
                    .buf
                    .get(i + 1)
                    .filter(|x| x.missing == 0 && x.span == 1);
                let (v1, v2) = match next {
                    Some(x) if e.span == 1 => {
                        let d1 = x.vf - x.bias;
                        let dm1 = 2.0 * cw * d - d1;
                        (dm1, 2.0 * cw * dm1 - d)
                    }
                    _ if !first && e.missing as usize <= n => {
                        predict(d_prev, d_last, e.missing as u64, cw)
                    }
                    _ => (0.0, 0.0),
                };
                if first {
                    start = (v1, v2);
                } else {
                    corr -= u * v1 + v * v2;
                }
                d_last = v1;
                d_prev = v2;
                first = false;
            }
            theta += d;
            (d_prev, d_last) = advance_increments(d_prev, d_last, d, e.span, cw);
        }
        Rebuilt {
            theta,
            d_last,
            d_prev,
            corr,
            start,
        }
    }
}

/// Replays the warm-up buffer through `rf` (emptied first) at the oscillator
/// `osc`, observations `z(entry)` on the two channels. `put(entry, fit, m,
/// tau_sum, causal)` receives, once per entry, the solved window that
/// estimates it: the window where it is the oldest row for the first window's
/// rows (left edge), the window it ends otherwise (causal).
#[allow(clippy::too_many_arguments)]
fn replay(
    rf: &mut Fit,
    osc: &mut Osc,
    wbuf: &mut [Entry],
    idx: &mut Vec<u32>,
    start: u64,
    n: usize,
    z: impl Fn(&Entry) -> [f64; 2],
    mut put: impl FnMut(&mut Entry, &Fitted, f64, f64, bool),
) {
    rf.reset(start);
    idx.clear();
    let mut period = start;
    let mut assigned = 0usize;
    let mut last: Option<Fitted> = None;
    for i in 0..wbuf.len() {
        let e = wbuf[i];
        period += e.missing as u64 + e.span as u64;
        let zz = z(&e);
        let mut row = super::build_row(osc, n, period, &e, zz[1]);
        row.z = zz;
        // a synthetic entry (NaN phasor) is no measurement
        if wbuf[i].ph.0.is_finite() {
            wbuf[i].ph = (osc.re, osc.im);
        }
        wbuf[i].dither = (f64::NAN, f64::NAN);
        let in_fit = (e.span as usize) <= (n / 4).max(1);
        if in_fit {
            rf.push(row);
            idx.push(i as u32);
        }
        let sol = if rf.is_full() { rf.solve().ok() } else { None };
        if let Some(f) = sol {
            last = Some(f);
            if idx.len() >= n || !in_fit {
                put(&mut wbuf[i], &f, row.h[2], row.h[3], true);
            }
            if assigned + 1 < n && idx.len() >= n {
                let j = idx[idx.len() - n] as usize;
                if let Some((tau, m)) = rf.oldest_tau_m() {
                    put(&mut wbuf[j], &f, m, tau, false);
                }
                assigned += 1;
            }
        } else if let (false, Some(f)) = (in_fit, last) {
            put(&mut wbuf[i], &f, e.span as f64, 0.0, true);
        }
    }
}
