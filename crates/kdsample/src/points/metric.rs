//! Minkowski distances in *reduced* form (p = 2: squared; p = 1 and infinity: as they are; other p: the
//! sum of |d|^p), computed coordinate by coordinate in order, and their bounds over a node's box.

/// A Minkowski distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Metric {
    /// p = 1.
    Manhattan,
    /// p = 2.
    Euclidean,
    /// p = infinity.
    Chebyshev,
    /// Any other p >= 1.
    Minkowski(f64),
}

impl Metric {
    /// The metric for `p` (1 to infinity), or None for p < 1 or NaN.
    pub fn from_p(p: f64) -> Option<Metric> {
        Some(if p == 1.0 {
            Metric::Manhattan
        } else if p == 2.0 {
            Metric::Euclidean
        } else if p == f64::INFINITY {
            Metric::Chebyshev
        } else if p > 1.0 {
            Metric::Minkowski(p)
        } else {
            return None;
        })
    }

    /// One coordinate's share of a reduced distance.
    #[inline]
    fn part(self, d: f64) -> f64 {
        match self {
            Metric::Manhattan | Metric::Chebyshev => d.abs(),
            Metric::Euclidean => d * d,
            Metric::Minkowski(p) => d.abs().powf(p),
        }
    }

    #[inline]
    fn add(self, acc: f64, part: f64) -> f64 {
        match self {
            Metric::Chebyshev => acc.max(part),
            _ => acc + part,
        }
    }

    /// The reduced distance between `a` and `b`, coordinate by coordinate in order.
    #[inline]
    pub fn reduced(self, a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).fold(0.0, |acc, (x, y)| self.add(acc, self.part(x - y)))
    }

    /// The reduced distance in a periodic box (`period[i]` 0: coordinate `i` is not periodic): each
    /// coordinate's difference taken the short way round, as scipy's `BoxDist1D::wrap_distance`.
    #[inline]
    pub fn reduced_periodic(self, a: &[f64], b: &[f64], period: &[f64]) -> f64 {
        (0..a.len()).fold(0.0, |acc, i| self.add(acc, self.part(wrap_diff(a[i] - b[i], period[i]))))
    }

    /// A distance from its reduced form.
    pub fn distance(self, reduced: f64) -> f64 {
        match self {
            Metric::Manhattan | Metric::Chebyshev => reduced,
            Metric::Euclidean => reduced.sqrt(),
            Metric::Minkowski(p) => reduced.powf(1.0 / p),
        }
    }

    /// A distance in reduced form (infinity stays infinity).
    pub fn reduce(self, distance: f64) -> f64 {
        match self {
            Metric::Manhattan | Metric::Chebyshev => distance,
            Metric::Euclidean => distance * distance,
            Metric::Minkowski(p) => distance.powf(p),
        }
    }

    /// `(1 + eps)` in reduced form: the factor by which an approximate answer may be farther.
    pub fn eps_factor(self, eps: f64) -> f64 {
        if eps == 0.0 { 1.0 } else { self.reduce(1.0 + eps) }
    }
}

/// A difference `d` (within `[-l, l]`) taken the short way round a period `l` (0: none).
#[inline(always)]
pub(super) fn wrap_diff(d: f64, l: f64) -> f64 {
    if l > 0.0 {
        let h = 0.5 * l;
        if d < -h {
            d + l
        } else if d > h {
            d - l
        } else {
            d
        }
    } else {
        d
    }
}

/// `x` moved into `[0, l)` (unchanged for `l == 0`), as scipy's `BoxDist1D::wrap_position`.
pub(super) fn wrap_position(x: f64, l: f64) -> f64 {
    if l <= 0.0 {
        return x;
    }
    let mut y = x - (x / l).floor() * l;
    while y >= l {
        y -= l;
    }
    while y < 0.0 {
        y += l;
    }
    y
}

/// A metric's two operations, as a type: the walks are compiled once per metric (and for 2 and 3
/// coordinates), each doing exactly what [`Metric::reduced`] does.
pub(super) trait Kernel: Copy + Send + Sync {
    fn part(self, d: f64) -> f64;
    fn add(self, acc: f64, part: f64) -> f64;
}

impl Kernel for Metric {
    #[inline(always)]
    fn part(self, d: f64) -> f64 {
        Metric::part(self, d)
    }
    #[inline(always)]
    fn add(self, acc: f64, part: f64) -> f64 {
        Metric::add(self, acc, part)
    }
}

#[derive(Clone, Copy)]
pub(super) struct L1;
#[derive(Clone, Copy)]
pub(super) struct L2;
#[derive(Clone, Copy)]
pub(super) struct LInf;

impl Kernel for L1 {
    #[inline(always)]
    fn part(self, d: f64) -> f64 {
        d.abs()
    }
    #[inline(always)]
    fn add(self, acc: f64, part: f64) -> f64 {
        acc + part
    }
}

impl Kernel for L2 {
    #[inline(always)]
    fn part(self, d: f64) -> f64 {
        d * d
    }
    #[inline(always)]
    fn add(self, acc: f64, part: f64) -> f64 {
        acc + part
    }
}

impl Kernel for LInf {
    #[inline(always)]
    fn part(self, d: f64) -> f64 {
        d.abs()
    }
    #[inline(always)]
    fn add(self, acc: f64, part: f64) -> f64 {
        acc.max(part)
    }
}

/// How a tree measures: a kernel, the dimension (`D == 0`: `dim`), and the period when `P`.
#[derive(Clone, Copy)]
pub(super) struct Space<'a, K: Kernel, const D: usize, const P: bool> {
    pub k: K,
    pub dim: usize,
    pub period: &'a [f64],
}

impl<K: Kernel, const D: usize, const P: bool> Space<'_, K, D, P> {
    #[inline(always)]
    fn n(&self) -> usize {
        if D == 0 { self.dim } else { D }
    }

    /// The reduced distance of two points, as [`Metric::reduced`] (or `reduced_periodic`) computes it.
    #[inline(always)]
    pub fn point(&self, a: &[f64], b: &[f64]) -> f64 {
        let n = self.n();
        let (a, b) = (&a[..n], &b[..n]);
        let mut acc = 0.0;
        for i in 0..n {
            let d = if P { wrap_diff(a[i] - b[i], self.period[i]) } else { a[i] - b[i] };
            acc = self.k.add(acc, self.k.part(d));
        }
        acc
    }

    /// A lower bound of the reduced distance from `q` to any point of the box `lo..hi`: exact (the box's
    /// own distance, never more than a point's by monotonic rounding) without a period; with one, the
    /// short way round less a margin of 1e-12 periods (the two ways' roundings differ).
    #[inline(always)]
    pub fn box_near(&self, q: &[f64], lo: &[f64], hi: &[f64]) -> f64 {
        let n = self.n();
        let (q, lo, hi) = (&q[..n], &lo[..n], &hi[..n]);
        let mut acc = 0.0;
        for i in 0..n {
            let mut off = if q[i] < lo[i] {
                lo[i] - q[i]
            } else if q[i] > hi[i] {
                q[i] - hi[i]
            } else {
                0.0
            };
            if P && off > 0.0 {
                let l = self.period[i];
                if l > 0.0 {
                    off = (off.min(l - (hi[i] - lo[i]) - off) - l * 1e-12).max(0.0);
                }
            }
            acc = self.k.add(acc, self.k.part(off));
        }
        acc
    }

    /// An upper bound of the reduced distance from `q` to any point of the box (exact, by monotonic
    /// rounding); only without a period (callers do not use it with one).
    #[inline(always)]
    pub fn box_far(&self, q: &[f64], lo: &[f64], hi: &[f64]) -> f64 {
        let n = self.n();
        let (q, lo, hi) = (&q[..n], &lo[..n], &hi[..n]);
        let mut acc = 0.0;
        for i in 0..n {
            let off = (q[i] - lo[i]).abs().max((q[i] - hi[i]).abs());
            acc = self.k.add(acc, self.k.part(off));
        }
        acc
    }
}

/// Calls `$body` with `$s` bound to the [`Space`] for `metric`, `dim` and `period`: one compiled walk per
/// metric, for 2 and 3 coordinates without a period, and generic otherwise.
macro_rules! with_space {
    ($metric:expr, $dim:expr, $period:expr, |$s:ident| $body:expr) => {{
        use $crate::points::metric::{L1, L2, LInf, Space};
        let (metric, dim, period): (Metric, usize, Option<&[f64]>) = ($metric, $dim, $period);
        match (metric, period) {
            (Metric::Euclidean, None) if dim == 3 => {
                let $s = Space::<L2, 3, false> { k: L2, dim, period: &[] };
                $body
            }
            (Metric::Euclidean, None) if dim == 2 => {
                let $s = Space::<L2, 2, false> { k: L2, dim, period: &[] };
                $body
            }
            (Metric::Euclidean, None) => {
                let $s = Space::<L2, 0, false> { k: L2, dim, period: &[] };
                $body
            }
            (Metric::Manhattan, None) => {
                let $s = Space::<L1, 0, false> { k: L1, dim, period: &[] };
                $body
            }
            (Metric::Chebyshev, None) => {
                let $s = Space::<LInf, 0, false> { k: LInf, dim, period: &[] };
                $body
            }
            (Metric::Minkowski(_), None) => {
                let $s = Space::<Metric, 0, false> { k: metric, dim, period: &[] };
                $body
            }
            (Metric::Euclidean, Some(period)) => {
                let $s = Space::<L2, 0, true> { k: L2, dim, period };
                $body
            }
            (_, Some(period)) => {
                let $s = Space::<Metric, 0, true> { k: metric, dim, period };
                $body
            }
        }
    }};
}
pub(super) use with_space;
