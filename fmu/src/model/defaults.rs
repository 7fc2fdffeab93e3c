//! Every variable at its start value, for the default plant or an airframe's.

use plant::{Params, hover_trim};

use super::{FmuWind, Model, default_sample_period};

impl Default for Model {
    fn default() -> Self {
        Self::with_params(Params::default())
    }
}

impl Model {
    /// Every variable at its start value, the plant's parameters `params` (an airframe's) and the
    /// thrust inputs at their hover trim.
    pub fn with_params(params: Params) -> Self {
        let mut initial = [0.0; 12];
        initial[2] = 50.0;
        Self {
            thrust: hover_trim(&params),
            params,
            seed: 1,
            seed_high: 0,
            initial,
            disturbance_on: true,
            plant: None,
            meas: [0.0; 10],
            valid: [true; 4],
            taken: 0.0,
            samples: 0,
            sample_period: default_sample_period(),
            model_exchange: false,
            wind: FmuWind::default(),
            wind_input: [0.0; 3],
            intermediate: None,
        }
    }
}
