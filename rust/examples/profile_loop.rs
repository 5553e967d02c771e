//! A tight loop over one slice, for profilers (`perf record`):
//! `cargo run --release -p vdt-core --example profile_loop [walk]`.
use vdt::{measure_slice, Method, TapeParams};
fn main() {
    let n = 2000;
    let xy: Vec<[f64; 2]> = (0..n)
        .map(|i| {
            let t = i as f64 / n as f64 * std::f64::consts::TAU;
            [0.15 * t.cos(), 0.15 * t.sin()]
        })
        .collect();
    let method = if std::env::args().nth(1).as_deref() == Some("walk") {
        Method::Walk
    } else {
        Method::Limit
    };
    let p = TapeParams {
        method,
        keep_footprint: false,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let k = if method == Method::Walk { 20 } else { 200 };
    for _ in 0..k {
        measure_slice(&xy, &p).unwrap();
    }
    println!("{:.3} ms/slice", t0.elapsed().as_secs_f64() * 1e3 / k as f64);
}
