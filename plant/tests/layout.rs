//! The rotor layout docs/plant.md states, found the way a user would find it: each rotor given more
//! thrust than the others, alone, from a level hover; the signs of the body rates that follow are the
//! table's (where the rotor sits, which way it spins).
#![allow(clippy::unwrap_used)] // a failed unwrap is a failed test

use plant::state::{P, Q, R};
use plant::{Params, Plant, State, hover_trim};

/// (rotor, sign of p, sign of q, sign of r) after 0.1 s with 0.05 N more on that rotor: the table of
/// docs/plant.md (1 rear CW, 2 left CCW, 3 front CW, 4 right CCW).
const TABLE: [(usize, f64, f64, f64); 4] = [
    (1, 0.0, -1.0, -1.0),
    (2, 1.0, 0.0, 1.0),
    (3, 0.0, 1.0, -1.0),
    (4, -1.0, 0.0, 1.0),
];

#[test]
fn each_rotor_alone_turns_the_body_as_docs_plant_md_says() {
    let params = Params::noise_free();
    let trim = hover_trim(&params);
    for (rotor, p, q, r) in TABLE {
        let mut plant = Plant::new(params.clone(), State::default(), 1).unwrap();
        let mut f = trim;
        f[rotor - 1] += 0.05;
        for _ in 0..100 {
            plant.step(f, 1e-3).unwrap();
        }
        let x = &plant.state().x;
        // Roll and pitch: 0.01 N·m for 0.1 s, about 0.03 rad/s. Yaw: c·0.05 N = 1.5e-6 N·m, about
        // 3e-6 rad/s (the paper's tiny yaw authority).
        for (axis, want, name, at_least) in [(P, p, "p", 1e-2), (Q, q, "q", 1e-2), (R, r, "r", 1e-6)] {
            let got = x[axis];
            if want == 0.0 {
                // Untouched by this rotor but for the gyroscopic coupling (Ω_r changes): tiny.
                assert!(
                    got.abs() < 1e-3,
                    "rotor {rotor}: {name} = {got}, expected about 0"
                );
            } else {
                assert!(
                    got * want > at_least,
                    "rotor {rotor}: {name} = {got}, expected sign {want}"
                );
            }
        }
    }
}
