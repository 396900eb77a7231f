//! Where the pipeline's output goes: the [`Sink`] trait. Its own module, beside the
//! estimates and the smoother's segments it carries, so that neither of those depends on the
//! other.

use crate::align::Alignment;
use crate::estimate::{Estimate, Footfall, Stance};
use crate::smoother::Segment;

/// Where the pipeline's output goes. Every method has a no-op default.
pub trait Sink {
    fn aligned(&mut self, _alignment: &Alignment) {}
    fn estimate(&mut self, _estimate: &Estimate) {}
    fn footfall(&mut self, _footfall: &Footfall) {}
    fn stance(&mut self, _stance: &Stance) {}
    /// A smoothed walk's segment, whose estimates are due (smoothing only; see
    /// [`crate::smoother`]). By default it is smoothed here and now, into
    /// [`estimate`](Sink::estimate). A sink may instead take it away to smooth elsewhere
    /// (another thread), leaving an empty segment in its place, if it hands
    /// the estimates on in their place among its other calls.
    fn segment(&mut self, segment: &mut Segment) {
        segment.smooth(|e| self.estimate(e));
    }
}

impl Sink for () {}

impl<S: Sink + ?Sized> Sink for &mut S {
    fn aligned(&mut self, a: &Alignment) {
        (**self).aligned(a);
    }
    fn estimate(&mut self, e: &Estimate) {
        (**self).estimate(e);
    }
    fn footfall(&mut self, f: &Footfall) {
        (**self).footfall(f);
    }
    fn stance(&mut self, s: &Stance) {
        (**self).stance(s);
    }
    fn segment(&mut self, s: &mut Segment) {
        (**self).segment(s);
    }
}

/// An output that may be switched off.
impl<S: Sink> Sink for Option<S> {
    fn aligned(&mut self, a: &Alignment) {
        if let Some(s) = self {
            s.aligned(a);
        }
    }
    fn estimate(&mut self, e: &Estimate) {
        if let Some(s) = self {
            s.estimate(e);
        }
    }
    fn footfall(&mut self, f: &Footfall) {
        if let Some(s) = self {
            s.footfall(f);
        }
    }
    fn stance(&mut self, st: &Stance) {
        if let Some(s) = self {
            s.stance(st);
        }
    }
    fn segment(&mut self, seg: &mut Segment) {
        match self {
            Some(s) => s.segment(seg),
            // Nobody reads its estimates: not worth smoothing.
            None => seg.clear(),
        }
    }
}

/// A sink that fans out to two.
impl<A: Sink, B: Sink> Sink for (A, B) {
    fn aligned(&mut self, a: &Alignment) {
        self.0.aligned(a);
        self.1.aligned(a);
    }
    fn estimate(&mut self, e: &Estimate) {
        self.0.estimate(e);
        self.1.estimate(e);
    }
    fn footfall(&mut self, f: &Footfall) {
        self.0.footfall(f);
        self.1.footfall(f);
    }
    fn stance(&mut self, s: &Stance) {
        self.0.stance(s);
        self.1.stance(s);
    }
}
