//! The wind model's settings as the FMU's flat parameters: the steady vector, Dryden's three
//! values and a fixed number of gust slots (FMI 2 variables are scalars, declared once in the
//! table, so a list becomes slots; a slot whose `length` is 0 is unused).

use plant::wind::{Dryden, Gust, WindSettings};
use serde::{Deserialize, Serialize};

/// How many gusts the FMU's parameters hold.
pub const GUST_SLOTS: usize = 4;

/// One gust slot: [`Gust`] with `length` 0 meaning "no gust here".
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct GustSlot {
    /// Start, s.
    pub start: f64,
    /// Rise time, s (0: unused).
    pub length: f64,
    /// Full velocity, NED, m/s.
    pub velocity: [f64; 3],
    /// Whether it falls back.
    pub returns: bool,
}

/// The FMU's wind parameters. All zero (the default) is calm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FmuWind {
    /// Steady wind, NED, m/s.
    pub steady: [f64; 3],
    /// Dryden's wind at 6 m, m/s (0: no turbulence).
    pub dryden_wind_at_6m: f64,
    /// Dryden's height above ground, m.
    pub dryden_altitude: f64,
    /// Dryden's airspeed, m/s.
    pub dryden_airspeed: f64,
    /// The turbulence's sample period, s.
    pub sample_period: f64,
    /// The gusts.
    pub gusts: [GustSlot; GUST_SLOTS],
}

impl Default for FmuWind {
    fn default() -> Self {
        let d = WindSettings::default();
        Self {
            steady: d.steady,
            dryden_wind_at_6m: 0.0,
            dryden_altitude: 10.0,
            dryden_airspeed: 5.0,
            sample_period: d.sample_period,
            gusts: [GustSlot::default(); GUST_SLOTS],
        }
    }
}

impl FmuWind {
    /// The slots that carry `settings`; refused when it has more gusts than slots.
    pub fn from_settings(settings: &WindSettings) -> Result<Self, String> {
        if settings.gusts.len() > GUST_SLOTS {
            return Err(format!(
                "the wind has {} gusts; the FMU's parameters hold at most {GUST_SLOTS}",
                settings.gusts.len()
            ));
        }
        let mut w = Self {
            steady: settings.steady,
            sample_period: settings.sample_period,
            ..Self::default()
        };
        if let Some(d) = settings.dryden {
            w.dryden_wind_at_6m = d.wind_at_6m;
            w.dryden_altitude = d.altitude;
            w.dryden_airspeed = d.airspeed;
        }
        for (slot, g) in w.gusts.iter_mut().zip(&settings.gusts) {
            *slot = GustSlot {
                start: g.start,
                length: g.length,
                velocity: g.velocity,
                returns: g.returns,
            };
        }
        Ok(w)
    }

    /// The settings these parameters say (checked by the plant when it is built).
    pub fn settings(&self) -> WindSettings {
        WindSettings {
            steady: self.steady,
            gusts: self
                .gusts
                .iter()
                .filter(|g| g.length != 0.0)
                .map(|g| Gust {
                    start: g.start,
                    length: g.length,
                    velocity: g.velocity,
                    returns: g.returns,
                })
                .collect(),
            dryden: (self.dryden_wind_at_6m != 0.0).then_some(Dryden {
                wind_at_6m: self.dryden_wind_at_6m,
                altitude: self.dryden_altitude,
                airspeed: self.dryden_airspeed,
            }),
            sample_period: self.sample_period,
        }
    }
}
