//! The delayed EKF's whole memory as bytes and back, bit for bit: the horizon, the present, the
//! periods between them (thrust, transition, inflation) and how the window's product is split, so
//! that a restored filter rebuilds the same product from them.

use super::{DelayedEkf, Mat, Period};
use crate::snapshot::{Reader, SnapshotError, Writer};

impl DelayedEkf {
    /// The whole memory as bytes.
    pub fn snapshot(&self) -> Vec<u8> {
        let mut w = Writer::new(self.tag());
        w.f64s(self.x.as_slice());
        w.f64s(self.p.as_slice());
        w.u64(self.at);
        w.u64(self.fused.map_or(0, |f| f + 1));
        w.u64(self.now.map_or(0, |n| n + 1));
        w.f64s(self.x_now.as_slice());
        w.f64s(self.p_now.as_slice());
        w.u64(u64::from(self.present_is_prediction));
        w.u64(self.since_anchor);
        w.u64(self.periods.len() as u64);
        w.u64(self.window.front_len() as u64);
        for period in &self.periods {
            w.f64s(&period.u);
            w.f64s(period.f.as_slice());
            w.f64s(&[period.inflation]);
        }
        self.health.save(&mut w);
        w.f64s(&[self.inflation]);
        w.u64(self.rejected);
        w.finish()
    }

    /// Restores [`DelayedEkf::snapshot`] of a filter built the same way.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), SnapshotError> {
        let mut r = Reader::new(bytes, self.tag())?;
        r.f64s("x", self.x.as_mut_slice())?;
        r.f64s("P", self.p.as_mut_slice())?;
        self.at = r.u64()?;
        self.fused = r.u64()?.checked_sub(1);
        self.now = r.u64()?.checked_sub(1);
        r.f64s("x now", self.x_now.as_mut_slice())?;
        r.f64s("P now", self.p_now.as_mut_slice())?;
        self.present_is_prediction = r.u64()? != 0;
        self.since_anchor = r.u64()?;
        let n = r.u64()? as usize;
        if n > self.cfg.horizon + 1 {
            return Err(SnapshotError::Size {
                field: "periods since the horizon",
                expected: self.cfg.horizon + 1,
                found: n,
            });
        }
        let front_len = r.u64()? as usize;
        if front_len > n {
            return Err(SnapshotError::Size {
                field: "window front",
                expected: n,
                found: front_len,
            });
        }
        self.periods.clear();
        for _ in 0..n {
            let mut period = Period {
                u: [0.0; 4],
                f: Mat::zeros(),
                inflation: 0.0,
            };
            r.f64s("period thrust", &mut period.u)?;
            r.f64s("period transition", period.f.as_mut_slice())?;
            let mut l = [0.0];
            r.f64s("period inflation", &mut l)?;
            period.inflation = l[0];
            self.periods.push_back(period);
        }
        self.window.rebuild(self.periods.iter().map(|p| &p.f), front_len);
        self.health.load(&mut r)?;
        let mut l = [0.0];
        r.f64s("inflation", &mut l)?;
        self.inflation = l[0];
        self.rejected = r.u64()?;
        r.finish()
    }

    fn tag(&self) -> &'static str {
        if self.cfg.parameters { "ekf-params" } else { "ekf" }
    }
}
