//! Compiles the host side's variadic logger shim (see csrc/host_logger.c).
fn main() {
    println!("cargo:rerun-if-changed=csrc/host_logger.c");
    cc::Build::new()
        .file("csrc/host_logger.c")
        .flag("-fvisibility=hidden")
        .compile("pida_host_logger");
}
