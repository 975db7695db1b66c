//! Prints the size in bytes of one table row and of the tracker state, for the paper's robots
//! in f32 and f64: `cargo run -p ptvc-core --example sizes`.

use ptvc_core::robot::{Anthropomorphic3, Planar2};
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
}
