//! The `ptvc` command: plan, inspect, simulate, compare, demo, dynamics.

fn main() {
    std::process::exit(ptvc_host::cli::main());
}
