//! `pida fmu --cross-check DIR`: the fmi-cross-check layouts (FMI 2.0 and 3.0), checked by FMPy's own cross-check code
//! (the vendor repository rules, then FMPy importing the FMU with the input signal and the experiment
//! and matching the reference), `support/cross_check.py`.
#![allow(clippy::unwrap_used)] // test helpers: a failed unwrap is a failed test

mod support;

use std::process::Command;

use support::{ok, pida, root, tempdir};

#[test]
fn the_cross_check_layout_passes_fmpys_validation_and_fmpy_reproduces_the_reference() {
    let dir = tempdir("cross-check");
    let said = ok(pida().args(["fmu", "--cross-check"]).arg(&dir).output().unwrap());
    assert!(said.contains("wrote the cross-check layout"), "{said}");
    let folder = |tree: &str| {
        dir.join(format!(
            "fmus/{tree}/pida-cosim/{}/quadcopter",
            env!("CARGO_PKG_VERSION")
        ))
    };
    let model = folder("2.0/cs/linux64");
    for m in [&model, &folder("3.0/cs/x86_64-linux")] {
        for f in [
            "quadcopter.fmu",
            "quadcopter_in.csv",
            "quadcopter_ref.csv",
            "quadcopter_ref.opt",
            "ReadMe.txt",
        ] {
            assert!(m.join(f).is_file(), "{} missing", m.join(f).display());
        }
    }
    // The two references are the same model run the same way: equal, byte for byte.
    assert_eq!(
        std::fs::read(model.join("quadcopter_ref.csv")).unwrap(),
        std::fs::read(folder("3.0/cs/x86_64-linux").join("quadcopter_ref.csv")).unwrap()
    );
    let python = root().join(".venv").join("bin").join("python");
    let said = ok(Command::new(&python)
        .arg(root().join("tests/support/cross_check.py"))
        .arg(&dir)
        .output()
        .unwrap());
    assert!(said.contains("cross-check: ok, 2 FMUs, 1001 rows"), "{said}");
    // The check can fail: a reference shifted by one row is refused.
    let ref_csv = model.join("quadcopter_ref.csv");
    let text = std::fs::read_to_string(&ref_csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // Row i gets the values of row i + 1 (the last keeps its own): one step early.
    let mut shifted = vec![lines[0].to_owned()];
    for (a, b) in lines[1..lines.len() - 1].iter().zip(&lines[2..]) {
        let t = a.split(',').next().unwrap();
        let rest: Vec<&str> = b.split(',').skip(1).collect();
        shifted.push(format!("{t},{}", rest.join(",")));
    }
    shifted.push(lines[lines.len() - 1].to_owned());
    let mut shifted = shifted.join("\n");
    shifted.push('\n');
    std::fs::write(&ref_csv, &shifted).unwrap();
    let o = Command::new(&python)
        .arg(root().join("tests/support/cross_check.py"))
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!o.status.success(), "a shifted reference passed");
}
