//! Prints the size in bytes of one table row and of the tracker state, for the paper's robots
//! and generic serial chains of 6 and 7 joints, in f32 and f64:
//! `cargo run -p ptvc-core --example sizes`.

use ptvc_core::robot::{Anthropomorphic3, Planar2, SerialChain};
use ptvc_core::table::row_bytes;
use ptvc_core::Tracker;

fn main() {
    println!("| robot | N | scalar | table row (bytes) | tracker state (bytes) |");
    println!("|---|---:|---|---:|---:|");
    println!(
        "| planar2 | 2 | f32 | {} | {} |",
        row_bytes(2, 4),
        size_of::<Tracker<'static, f32, Planar2<f32>, 2>>()
    );
    println!(
        "| planar2 | 2 | f64 | {} | {} |",
        row_bytes(2, 8),
        size_of::<Tracker<'static, f64, Planar2<f64>, 2>>()
    );
    println!(
        "| anthropomorphic3 | 3 | f32 | {} | {} |",
        row_bytes(3, 4),
        size_of::<Tracker<'static, f32, Anthropomorphic3<f32>, 3>>()
    );
    println!(
        "| anthropomorphic3 | 3 | f64 | {} | {} |",
        row_bytes(3, 8),
        size_of::<Tracker<'static, f64, Anthropomorphic3<f64>, 3>>()
    );
    for (n, scalar, row, tracker) in [
        (6, "f32", row_bytes(6, 4), size_of::<Tracker<'static, f32, SerialChain<f32, 6>, 6>>()),
        (6, "f64", row_bytes(6, 8), size_of::<Tracker<'static, f64, SerialChain<f64, 6>, 6>>()),
        (7, "f32", row_bytes(7, 4), size_of::<Tracker<'static, f32, SerialChain<f32, 7>, 7>>()),
        (7, "f64", row_bytes(7, 8), size_of::<Tracker<'static, f64, SerialChain<f64, 7>, 7>>()),
    ] {
        println!("| serial chain | {n} | {scalar} | {row} | {tracker} |");
    }
}
