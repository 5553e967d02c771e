//! Speed of the tape from Rust, without Python: `cargo bench -p vdt-core`.
//!
//! Prints ms per slice and slices per second for `walk` and `limit` on the
//! reference slice (a 30 cm stem, 2,000 points, default settings: 1 mm cells),
//! on 1 and 2 threads.

use std::time::Instant;

use vdt::{measure_slices, Method, TapeParams};

fn main() {
    let n = 2000;
    let one: Vec<[f64; 2]> = (0..n)
        .map(|i| {
            let t = (i as f64 + 0.5) / n as f64 * std::f64::consts::TAU;
            [0.15 * t.cos(), 0.15 * t.sin()]
        })
        .collect();
    println!("| method | threads | slices | ms/slice | slices/s |");
    println!("| --- | --- | --- | --- | --- |");
    for (method, count) in [(Method::Limit, 400), (Method::Walk, 40)] {
        let points: Vec<[f64; 2]> = (0..count).flat_map(|_| one.iter().copied()).collect();
        let offsets: Vec<usize> = (0..=count).map(|k| k * n).collect();
        let params = TapeParams {
            method,
            keep_footprint: false,
            ..Default::default()
        };
        for threads in [1, 2] {
            let t0 = Instant::now();
            let out = measure_slices(&points, &offsets, &params, threads).expect("valid batch");
            let dt = t0.elapsed().as_secs_f64();
            assert!(out.iter().all(|r| r.as_ref().is_ok_and(|m| m.closed)));
            println!(
                "| {} | {threads} | {count} | {:.2} | {:.1} |",
                method.name(),
                dt * 1e3 / count as f64,
                count as f64 / dt
            );
        }
    }
}
