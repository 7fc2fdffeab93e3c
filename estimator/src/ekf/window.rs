//! The product of the transition matrices over a sliding window of periods, oldest dropped first.
//!
//! Why a two-stack queue and not the product recomputed: the delayed EKF needs, at every fusion,
//! the transition from its horizon to the present (the product of up to 256 matrices), while one
//! period joins at the present's end and one leaves at the horizon's each step. Recomputing is as
//! many products as periods; keeping the newer periods' product (`back`) and the older ones' suffix
//! products (`front`) makes a push one product, a drop amortised one and the whole product one.
//! The stacks are a function of the periods and of how many sit in `front` only, so a filter
//! restored from its periods and that count holds the same bits.

use super::Mat;

/// The window's product, `F_newest · … · F_oldest`.
#[derive(Debug, Clone, Default)]
pub(super) struct Window {
    /// Suffix products of the older periods: `front[i]` = F_newest_of_front · … · F_i, the oldest's
    /// product (that of all of them) last.
    front: Vec<Mat>,
    /// The newer periods' product and how many there are.
    back: Option<Mat>,
    back_len: usize,
}

impl Window {
    /// The periods in the front stack (for a snapshot).
    pub(super) fn front_len(&self) -> usize {
        self.front.len()
    }

    pub(super) fn clear(&mut self) {
        self.front.clear();
        self.back = None;
        self.back_len = 0;
    }

    /// A newer period joins.
    pub(super) fn push(&mut self, f: &Mat) {
        self.back = Some(match &self.back {
            Some(b) => f * b,
            None => *f,
        });
        self.back_len += 1;
    }

    /// The oldest period leaves; `periods` are the window's transitions, oldest first, before it
    /// leaves (the front stack is rebuilt from them when it runs out).
    pub(super) fn pop<'a>(&mut self, periods: impl DoubleEndedIterator<Item = &'a Mat> + ExactSizeIterator) {
        if self.front.is_empty() {
            self.refill(periods.take(self.back_len));
        }
        self.front.pop();
    }

    /// Moves the newer periods (`newer`, oldest first) to the front stack.
    fn refill<'a>(&mut self, newer: impl DoubleEndedIterator<Item = &'a Mat> + ExactSizeIterator) {
        let mut acc: Option<Mat> = None;
        for f in newer.rev() {
            let s = match &acc {
                Some(a) => a * f,
                None => *f,
            };
            self.front.push(s);
            acc = Some(s);
        }
        self.back = None;
        self.back_len = 0;
    }

    /// The whole window's product (the identity when empty).
    pub(super) fn product(&self) -> Mat {
        match (&self.back, self.front.last()) {
            (Some(b), Some(f)) => b * f,
            (Some(b), None) => *b,
            (None, Some(f)) => *f,
            (None, None) => Mat::identity(),
        }
    }

    /// The window as it was: `front_len` of the oldest `periods` (oldest first) in the front stack,
    /// the rest in the back, built with the same products as pushing and refilling did.
    pub(super) fn rebuild<'a>(
        &mut self,
        periods: impl DoubleEndedIterator<Item = &'a Mat> + ExactSizeIterator + Clone,
        front_len: usize,
    ) {
        self.clear();
        let n = periods.len();
        let older = periods.clone().take(front_len.min(n));
        self.refill(older);
        for f in periods.skip(front_len.min(n)) {
            self.push(f);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::VecDeque;

    fn m(seed: usize) -> Mat {
        Mat::from_fn(|r, c| {
            (((r * 31 + c * 17 + seed * 7) % 13) as f64 - 6.0) * 0.05 + if r == c { 1.0 } else { 0.0 }
        })
    }

    /// Against the product computed from scratch, period by period, through pushes and pops in an
    /// irregular pattern; and a window rebuilt from its periods and front count holds the same bits.
    #[test]
    fn the_window_product_is_the_product_of_its_periods() {
        let mut periods: VecDeque<Mat> = VecDeque::new();
        let mut w = Window::default();
        for step in 0..200usize {
            let f = m(step);
            w.push(&f);
            periods.push_back(f);
            let drops = match step % 7 {
                0 => 0,
                3 => 3,
                _ => 1,
            };
            for _ in 0..drops.min(periods.len().saturating_sub(1)) {
                w.pop(periods.iter());
                periods.pop_front();
            }
            let reference = periods.iter().fold(Mat::identity(), |acc, f| f * acc);
            let got = w.product();
            let scale = reference.amax().max(1.0);
            assert!(
                (got - reference).amax() <= 1e-12 * scale,
                "step {step}: {}",
                (got - reference).amax()
            );
            let mut again = Window::default();
            again.rebuild(periods.iter(), w.front_len());
            assert_eq!(again.product(), got, "step {step}: rebuilt");
        }
        w.clear();
        assert_eq!(w.product(), Mat::identity());
    }
}
