//! Walk against exact limit on three shapes (circle, lobed, fluted): areas,
//! girths, bounces and times, for three seeds.
//!
//! `cargo run --release -p vdt-core --example walk_vs_limit [tol] [window]`
use std::time::Instant;
use vdt::{measure_slice, Method, TapeParams, TapeRun};

fn shape(n: usize, f: impl Fn(f64) -> f64) -> Vec<[f64; 2]> {
    (0..n)
        .map(|i| {
            let t = i as f64 / n as f64 * std::f64::consts::TAU;
            let r = f(t);
            [r * t.cos(), r * t.sin()]
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let tol: f64 = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(1e-4);
    let window: u32 = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(1000);
    let shapes: Vec<(&str, Vec<[f64; 2]>)> = vec![
        ("circle", shape(2000, |_| 0.15)),
        ("lobed", shape(2000, |t| 0.15 * (1.0 + 0.15 * (5.0 * t).cos()))),
        ("fluted", shape(3000, |t| 0.15 * (1.0 + 0.03 * (12.0 * t).cos()))),
    ];
    for (name, xy) in shapes {
        let t0 = Instant::now();
        let lim = measure_slice(
            &xy,
            &TapeParams {
                method: Method::Limit,
                ..Default::default()
            },
        )
        .unwrap();
        let tl = t0.elapsed().as_secs_f64();
        for seed in 0..3 {
            let t0 = Instant::now();
            let w = measure_slice(
                &xy,
                &TapeParams {
                    seed,
                    tol,
                    window,
                    ..Default::default()
                },
            )
            .unwrap();
            let tw = t0.elapsed().as_secs_f64();
            let (a, b) = (lim.main().unwrap(), w.main().unwrap());
            let TapeRun::Walk(s) = &w.run else { panic!() };
            println!("{name:7} seed {seed} limit area {:.6} ({:.2} ms) walk {:.6} rel {:+.4}% girth L {:.5} W {:.5} bounces {} hits {} conv {} {:.1} ms R {:.4} cell {:.5}",
                a.area, tl * 1e3, b.area, (b.area / a.area - 1.0) * 100.0, a.girth_diameter(), b.girth_diameter(), s.bounces, s.point_hits, s.converged, tw * 1e3, w.params.detector_radius, w.params.cell);
        }
    }
}
