//! One scan position: pulses on a regular angular grid, first returns only.
//!
//! Each pulse's true direction is the grid direction perturbed by the
//! instrument's angular noise; the beam is a cone (exit diameter plus
//! divergence), and the pulse is traced along one ray drawn uniformly across
//! that footprint, so thin twigs are hit now and then rather than never or
//! always. The measured range is the true range plus Gaussian noise, and the
//! point lies at that range along the pulse's nominal (commanded) direction,
//! as a scanner reports it. With mixed pixels on, two rays are traced across
//! the footprint; when they land on two different objects (a stem's edge and
//! the ground behind it) the scanner reports their mean range, the ghost
//! point seen at stem edges.
//!
//! Pulses are generated column by column (one azimuth at a time) from a
//! random stream seeded by the scan's seed and the column index, so the
//! result does not depend on the number of threads.

use parry3d::math::Vector;
use parry3d::query::Ray;
use parry3d::shape::CompositeShapeRef;
use rand_core::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;

use super::scene::Scene;
use crate::error::{invalid, Result, VdtError};

/// Settings of one scan position. Angles in radians, lengths in metres.
#[derive(Debug, Clone)]
pub struct ScanSettings {
    /// The scanner's optical centre (input coordinates).
    pub origin: [f64; 3],
    /// Angular step between pulses, horizontally and vertically.
    pub step: f64,
    /// Lowest and highest elevation scanned (0 = horizontal).
    pub elevation_range: (f64, f64),
    /// Nearest and farthest range that gives a return.
    pub range_limits: (f64, f64),
    /// Standard deviation of the range noise.
    pub range_sigma: f64,
    /// Standard deviation of the angular noise (each axis).
    pub angle_sigma: f64,
    /// Beam diameter at the exit aperture.
    pub beam_exit_diameter: f64,
    /// Full-angle beam divergence.
    pub beam_divergence: f64,
    /// Simulate mixed pixels at edges.
    pub mixed_pixels: bool,
    /// Seed of this scan's noise.
    pub seed: u64,
}

impl Default for ScanSettings {
    /// A Leica ScanStation C10 as in the paper: 4 mm range noise, 60 µrad
    /// angular accuracy, 4.5 mm spot; 1 mrad steps over the full dome.
    fn default() -> Self {
        ScanSettings {
            origin: [0.0, 0.0, 1.5],
            step: 1e-3,
            elevation_range: (-45f64.to_radians(), 90f64.to_radians()),
            range_limits: (0.1, 100.0),
            range_sigma: 0.004,
            angle_sigma: 60e-6,
            beam_exit_diameter: 0.0045,
            beam_divergence: 1e-4,
            mixed_pixels: false,
            seed: 0,
        }
    }
}

/// The returns of one scan, in pulse order (azimuth-major).
#[derive(Debug, Clone, Default)]
pub struct Returns {
    /// Measured points (input coordinates).
    pub points: Vec<[f64; 3]>,
    /// Index of the triangle each return came from (the nearer one for a mixed pixel).
    pub triangle: Vec<u32>,
    /// Measured range.
    pub range: Vec<f64>,
    /// Cosine of the angle between the beam and the surface normal.
    pub cos_incidence: Vec<f32>,
    /// Whether the return is a mixed pixel.
    pub mixed: Vec<bool>,
}

fn check(s: &ScanSettings) -> Result<()> {
    let pos = |name: &str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(invalid(format!("{name} must be positive, got {v}")))
        }
    };
    let nonneg = |name: &str, v: f64| {
        if v.is_finite() && v >= 0.0 {
            Ok(())
        } else {
            Err(invalid(format!("{name} must be zero or positive, got {v}")))
        }
    };
    pos("step", s.step)?;
    if s.step < 1e-5 {
        return Err(invalid(format!(
            "step {} rad would cast over {:.0} billion rays per scan; use 1e-5 rad or more",
            s.step,
            (std::f64::consts::TAU / s.step).powi(2) / 2e9
        )));
    }
    nonneg("range_sigma", s.range_sigma)?;
    nonneg("angle_sigma", s.angle_sigma)?;
    nonneg("beam_exit_diameter", s.beam_exit_diameter)?;
    nonneg("beam_divergence", s.beam_divergence)?;
    let (e0, e1) = s.elevation_range;
    if !(e0.is_finite()
        && e1.is_finite()
        && e0 < e1
        && e0 >= -std::f64::consts::FRAC_PI_2
        && e1 <= std::f64::consts::FRAC_PI_2)
    {
        return Err(invalid(format!(
            "elevation_range must satisfy -pi/2 <= low < high <= pi/2, got ({e0}, {e1})"
        )));
    }
    let (r0, r1) = s.range_limits;
    if !(r0.is_finite() && r1.is_finite() && r0 >= 0.0 && r0 < r1) {
        return Err(invalid(format!(
            "range_limits must satisfy 0 <= near < far, got ({r0}, {r1})"
        )));
    }
    if !s.origin.iter().all(|c| c.is_finite()) {
        return Err(invalid(format!("scanner origin is not finite: {:?}", s.origin)));
    }
    Ok(())
}

struct Pulse {
    point: [f64; 3],
    triangle: u32,
    range: f64,
    cos: f32,
    mixed: bool,
}

/// Scans `scene` from one position on `threads` threads (0 = all cores).
///
/// ```
/// use vdt::scanning::{scan, Scene, ScanSettings};
/// // A wall 10 m east of the scanner, 4 m wide and 4 m tall.
/// let v = [[10.0, -2.0, 0.0], [10.0, 2.0, 0.0], [10.0, 2.0, 4.0], [10.0, -2.0, 4.0]];
/// let scene = Scene::new(&v, &[[0, 1, 2], [0, 2, 3]], None).unwrap();
/// let settings = ScanSettings { origin: [0.0, 0.0, 2.0], step: 0.01, range_sigma: 0.0, ..Default::default() };
/// let r = scan(&scene, &settings, 1).unwrap();
/// assert!(r.points.len() > 100);
/// assert!(r.points.iter().all(|p| (p[0] - 10.0).abs() < 1e-3));
/// ```
pub fn scan(scene: &Scene, s: &ScanSettings, threads: usize) -> Result<Returns> {
    check(s)?;
    let n_az = (std::f64::consts::TAU / s.step).round().max(1.0) as usize;
    let az_step = std::f64::consts::TAU / n_az as f64;
    let (e0, e1) = s.elevation_range;
    let n_el = ((e1 - e0) / s.step).floor() as usize + 1;
    let o = [
        s.origin[0] - scene.offset[0],
        s.origin[1] - scene.offset[1],
        s.origin[2] - scene.offset[2],
    ];
    let column = |k: usize| -> Vec<Pulse> {
        let mut rng = Pcg64Mcg::seed_from_u64(s.seed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let mut uni = move || (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
        let mut out = Vec::new();
        let az0 = k as f64 * az_step;
        for l in 0..n_el {
            let el0 = e0 + l as f64 * s.step;
            let (az, el) = if s.angle_sigma > 0.0 {
                (
                    az0 + s.angle_sigma * gauss(&mut uni),
                    el0 + s.angle_sigma * gauss(&mut uni),
                )
            } else {
                (az0, el0)
            };
            let d = direction(az, el);
            let trace = |uni: &mut dyn FnMut() -> f64| trace_in_beam(scene, o, d, s, uni);
            let first = trace(&mut uni);
            let hit = if s.mixed_pixels {
                let second = trace(&mut uni);
                match (first, second) {
                    (Some(a), Some(b)) if scene.object[a.1 as usize] != scene.object[b.1 as usize] => {
                        let near = if a.0 <= b.0 { a } else { b };
                        Some(((a.0 + b.0) * 0.5, near.1, near.2, true))
                    }
                    (Some(a), _) => Some((a.0, a.1, a.2, false)),
                    (None, Some(b)) => Some((b.0, b.1, b.2, false)),
                    (None, None) => None,
                }
            } else {
                first.map(|a| (a.0, a.1, a.2, false))
            };
            let Some((true_range, triangle, cos, mixed)) = hit else {
                continue;
            };
            if true_range < s.range_limits.0 || true_range > s.range_limits.1 {
                continue;
            }
            let range = true_range + s.range_sigma * gauss(&mut uni);
            // Reported along the commanded direction: angular noise moves the point sideways.
            let dn = direction(az0, el0);
            out.push(Pulse {
                point: [
                    s.origin[0] + dn[0] * range,
                    s.origin[1] + dn[1] * range,
                    s.origin[2] + dn[2] * range,
                ],
                triangle,
                range,
                cos,
                mixed,
            });
        }
        out
    };
    let columns: Vec<Vec<Pulse>> = if threads == 1 {
        (0..n_az).map(column).collect()
    } else {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| VdtError::Internal(format!("cannot start {threads} threads: {e}")))?;
        pool.install(|| (0..n_az).into_par_iter().map(column).collect())
    };
    let n: usize = columns.iter().map(Vec::len).sum();
    let mut r = Returns {
        points: Vec::with_capacity(n),
        triangle: Vec::with_capacity(n),
        range: Vec::with_capacity(n),
        cos_incidence: Vec::with_capacity(n),
        mixed: Vec::with_capacity(n),
    };
    for p in columns.into_iter().flatten() {
        r.points.push(p.point);
        r.triangle.push(p.triangle);
        r.range.push(p.range);
        r.cos_incidence.push(p.cos);
        r.mixed.push(p.mixed);
    }
    Ok(r)
}

fn direction(az: f64, el: f64) -> [f64; 3] {
    let (se, ce) = el.sin_cos();
    let (sa, ca) = az.sin_cos();
    [ce * ca, ce * sa, se]
}

/// A standard normal deviate (Box-Muller).
fn gauss(uni: &mut dyn FnMut() -> f64) -> f64 {
    let u1 = uni().max(1e-300);
    let u2 = uni();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Traces one ray drawn uniformly across the beam's footprint around `d`:
/// returns (range along the beam, triangle, cos incidence).
fn trace_in_beam(
    scene: &Scene,
    o: [f64; 3],
    d: [f64; 3],
    s: &ScanSettings,
    uni: &mut dyn FnMut() -> f64,
) -> Option<(f64, u32, f32)> {
    // Two unit vectors across the beam.
    let a = if d[2].abs() < 0.9 {
        [0.0, 0.0, 1.0]
    } else {
        [1.0, 0.0, 0.0]
    };
    let u = normalise(cross(d, a));
    let v = cross(d, u);
    let disc = |uni: &mut dyn FnMut() -> f64| {
        let r = uni().sqrt();
        let t = std::f64::consts::TAU * uni();
        (r * t.cos(), r * t.sin())
    };
    let (px, py) = disc(uni);
    let (qx, qy) = disc(uni);
    let ro = s.beam_exit_diameter * 0.5;
    let ra = s.beam_divergence * 0.5;
    let origin = [
        o[0] + ro * (px * u[0] + py * v[0]),
        o[1] + ro * (px * u[1] + py * v[1]),
        o[2] + ro * (px * u[2] + py * v[2]),
    ];
    let dir = normalise([
        d[0] + ra * (qx * u[0] + qy * v[0]),
        d[1] + ra * (qx * u[1] + qy * v[1]),
        d[2] + ra * (qx * u[2] + qy * v[2]),
    ]);
    let ray = Ray::new(
        Vector::new(origin[0] as f32, origin[1] as f32, origin[2] as f32),
        Vector::new(dir[0] as f32, dir[1] as f32, dir[2] as f32),
    );
    let (tri, hit) =
        CompositeShapeRef(&scene.mesh).cast_local_ray_and_get_normal(&ray, s.range_limits.1 as f32, true)?;
    let n = hit.normal;
    let cos = (n.x * ray.dir.x + n.y * ray.dir.y + n.z * ray.dir.z).abs();
    Some((hit.time_of_impact as f64, tri, cos))
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalise(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}
