fn main() {
    // No C runtime: the binary brings its own `_start`. Passed to the binary only, not to
    // build scripts (which RUSTFLAGS would reach).
    println!("cargo:rustc-link-arg-bins=-nostartfiles");
    println!("cargo:rustc-link-arg-bins=-nostdlib");
    println!("cargo:rustc-link-arg-bins=-static");
}
