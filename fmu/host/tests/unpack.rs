//! An archive is unpacked into a fresh folder: one left under the same name by an earlier process
//! that had this process's id (ids are reused) must not lend its files to this FMU. Its own test
//! process, so that this FMU is the process's first unpacked (`pida-fmu-<pid>-0`).
#![allow(clippy::unwrap_used)] // test: a failed unwrap is a failed test

use fmu_host::Fmu;

#[test]
fn an_archive_is_unpacked_into_a_fresh_folder_whatever_an_earlier_process_left_there() {
    let lib = fmu_host::package::built_library().expect("libfmu.so next to the test binary");
    let work = std::env::temp_dir().join(format!("pida-fmu-unpack-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).unwrap();
    let archive = work.join("plain.fmu");
    fmu_host::package::write_fmu(&lib, &archive).unwrap();
    // What an earlier airframe FMU's unpacking left under the name this one will use.
    let stale = std::env::temp_dir().join(format!("pida-fmu-{}-0", std::process::id()));
    let _ = std::fs::remove_dir_all(&stale);
    std::fs::create_dir_all(stale.join("resources")).unwrap();
    let params = plant::Params {
        mass: 0.5,
        ..plant::Params::default()
    };
    std::fs::write(
        stale.join("resources").join(fmu::airframe::FILE),
        fmu::airframe::resource_json(&params),
    )
    .unwrap();
    let fmu = Fmu::open(&archive).unwrap();
    assert!(
        !stale.join("resources").join(fmu::airframe::FILE).exists(),
        "the earlier process's file is gone"
    );
    // With the stray airframe file the library would compute the airframe's GUID and refuse.
    fmu.instantiate("fresh").unwrap();
    let _ = std::fs::remove_dir_all(&work);
}
