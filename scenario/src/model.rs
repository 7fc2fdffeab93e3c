//! The `[model]` table: what the controller and the estimators are told of the airframe, the
//! sensors and the start where they differ from the truth (a payload they do not know of, a
//! campaign's perturbation).

use plant::Params;
use serde::{Deserialize, Serialize};

/// The controller's and estimators' model of the airframe, as differences from the plant.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// The mass they assume, kg (default: the plant's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// The roll inertia they assume, kg·m² (default: the plant's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ixx: Option<f64>,
    /// The pitch inertia they assume, kg·m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iyy: Option<f64>,
    /// The yaw inertia they assume, kg·m².
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub izz: Option<f64>,
    /// The arm length they assume, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm_length: Option<f64>,
    /// The thrust coefficient they assume.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thrust_coefficient: Option<f64>,
    /// The yaw (drag-torque) coefficient they assume.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_coefficient: Option<f64>,
    /// The attitude sensor's σ the estimators assume, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_attitude: Option<f64>,
    /// The rate gyro's σ they assume, rad/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_rates: Option<f64>,
    /// The altimeter's σ they assume, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_altitude: Option<f64>,
    /// The position sensor's σ they assume, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_position: Option<f64>,
    /// The start the estimators believe (their initial estimate; default: the true `[initial]`).
    /// Its keys are those of `[initial]`, each defaulting to the paper's start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial: Option<crate::Initial>,
}

impl Model {
    /// True when the model is the plant.
    pub fn is_exact(&self) -> bool {
        *self == Self::default()
    }

    /// `p` as the controller and estimators see it: each value this model states replaces the
    /// plant's.
    pub fn apply(&self, p: &mut Params) {
        for (mine, theirs) in [
            (self.mass, &mut p.mass),
            (self.ixx, &mut p.ixx),
            (self.iyy, &mut p.iyy),
            (self.izz, &mut p.izz),
            (self.arm_length, &mut p.arm_length),
            (self.thrust_coefficient, &mut p.thrust_coefficient),
            (self.yaw_coefficient, &mut p.yaw_coefficient),
            (self.noise_attitude, &mut p.noise_attitude),
            (self.noise_rates, &mut p.noise_rates),
            (self.noise_altitude, &mut p.noise_altitude),
            (self.noise_position, &mut p.noise_position),
        ] {
            if let Some(v) = mine {
                *theirs = v;
            }
        }
    }
}
