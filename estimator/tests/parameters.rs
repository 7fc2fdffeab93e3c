//! The GF's parameter individuals against known answers: a plant heavier than the model (the mass
//! is the plant's), and thrusts whose roll torque differs from what the model is told by a known
//! amount (the roll bias is that torque over Ixx).
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

use estimator::parameters::{ParameterConfig, ParameterIndividuals};
use estimator::quad::{QuadModel, to_vector};
use plant::{Params, Plant, State, derivatives, hover_trim};

/// Flies `plant_params` open loop about hover for `seconds` with a collective that varies (so the
/// mass shows), telling the estimator the applied thrust plus `told_offset`; returns the estimates
/// after every second.
fn estimates(
    plant_params: &Params,
    model_params: &Params,
    told_offset: [f64; 4],
    seconds: usize,
) -> Vec<[f64; 2]> {
    let mut plant = Plant::new(plant_params.clone(), State::hover(0.0, 0.0, 50.0, 0.0), 1).unwrap();
    let model = QuadModel::new(model_params, 1e-3);
    let mut pga = ParameterIndividuals::new(model, ParameterConfig::default(), 5);
    let trim = hover_trim(plant_params);
    let mut out = Vec::new();
    for k in 0..seconds * 1000 {
        let m = plant.measure();
        let (mut z, mut present) = ([0.0; 10], [false; 10]);
        to_vector(&m, &mut z, &mut present);
        let x: Vec<f64> = plant.state().x.iter().copied().collect();
        let applied = plant.applied_thrust();
        let told: [f64; 4] = std::array::from_fn(|i| applied[i] + told_offset[i]);
        pga.push(&told, &x, &z, &present);
        let d = 0.3 * (k as f64 * 2e-3).sin();
        plant.step(trim.map(|f| f + d), 1e-3).unwrap();
        if (k + 1) % 1000 == 0 {
            out.push(pga.estimate());
        }
    }
    out
}

#[test]
fn the_mass_estimate_finds_a_plant_fifteen_percent_heavier_than_the_model() {
    let model = Params::default().without_disturbance();
    for (noise, tolerance) in [(false, 0.002), (true, 0.02)] {
        let mut plant = if noise {
            model.clone()
        } else {
            model.clone().without_sensor_noise()
        };
        plant.mass = 0.92;
        let model = Params {
            mass: 0.8,
            ..plant.clone()
        };
        let e = estimates(&plant, &model, [0.0; 4], 10);
        // From 0.8 kg to within the tolerance of 0.92 kg within 3 s, and it stays there.
        for (s, [m, _]) in e.iter().enumerate().skip(3) {
            assert!(
                (m / 0.92 - 1.0).abs() < tolerance,
                "noise {noise}: {m} kg after {} s, the plant weighs 0.92 kg",
                s + 1
            );
        }
    }
}

#[test]
fn the_roll_bias_estimate_is_the_unreported_roll_torque_over_ixx() {
    let plant = Params::default().without_disturbance().without_sensor_noise();
    // Tell the model 5 mN less on rotor 1 and 5 mN more on rotor 2 than the plant applies.
    let offset = [-0.005, 0.005, 0.0, 0.0];
    let hover = State::hover(0.0, 0.0, 50.0, 0.0);
    let trim = hover_trim(&plant);
    let told: [f64; 4] = std::array::from_fn(|i| trim[i] + offset[i]);
    // What the model misses: the plant's roll acceleration minus the one it computes.
    let want = derivatives(&plant, &hover.x, &trim, 0.0)[plant::state::P]
        - derivatives(&plant, &hover.x, &told, 0.0)[plant::state::P];
    assert!(want.abs() > 0.02, "the offset must make a roll torque ({want})");
    let e = estimates(&plant, &plant, offset, 4);
    for (s, [m, b]) in e.iter().enumerate().skip(1) {
        assert!(
            (b - want).abs() < 0.05 * want.abs(),
            "{b} rad/s² after {} s, the unreported torque gives {want}",
            s + 1
        );
        assert!(
            (m / plant.mass - 1.0).abs() < 0.01,
            "mass {m} with the right mass"
        );
    }
}
