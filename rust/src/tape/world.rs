//! The 2D physics world of one slice: points as solid discs, walls around them.
//!
//! Collisions between the moving detector and the point discs are found by
//! rapier2d's query pipeline (a shape cast of the detector's ball through the
//! bounding-volume hierarchy of the points). The time of impact it returns is
//! then refined in `f64` against the disc it hit, which for two balls has a
//! closed form: the contact is exact to rounding, far below a raster cell.
//! The four walls of the virtual space are axis-aligned lines, hit at a time
//! computed in closed form as well.

use rapier2d::parry::query::{DefaultQueryDispatcher, ShapeCastOptions};
use rapier2d::parry::shape::Ball;
use rapier2d::prelude::{
    BroadPhaseBvh, ColliderBuilder, ColliderSet, IntegrationParameters, Pose, QueryFilter, RigidBodySet, Vector,
};

/// What the detector ran into.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Obstacle {
    /// The point with this index in the slice.
    Point(usize),
    /// A wall of the virtual space.
    Wall,
}

/// The end of one straight flight.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    /// Distance travelled (m).
    pub distance: f64,
    /// Unit normal of the obstacle at the contact, pointing back at the detector.
    pub normal: [f64; 2],
    /// What was hit.
    pub obstacle: Obstacle,
}

/// Points as static rapier2d ball colliders inside rigid walls.
pub struct World {
    points: Vec<[f64; 2]>,
    colliders: ColliderSet,
    bodies: RigidBodySet,
    broad_phase: BroadPhaseBvh,
    dispatcher: DefaultQueryDispatcher,
    detector: Ball,
    reach: f64,
    gap: f64,
    /// Where the detector's centre may be: walls shrunk by the detector radius.
    centre_bounds: [f64; 4],
}

impl World {
    /// Builds the world: one ball collider of radius `point_radius` per point,
    /// walls at `walls` (`[xmin, ymin, xmax, ymax]`), a detector of radius
    /// `detector_radius`. Coordinates must be centred (small), in metres.
    pub fn new(points: &[[f64; 2]], point_radius: f64, detector_radius: f64, walls: [f64; 4]) -> Self {
        let mut colliders = ColliderSet::with_capacity(points.len());
        let mut broad_phase = BroadPhaseBvh::new();
        // rapier's tolerances (AABB skins among them) scale with the length
        // unit, which defaults to one metre; millimetre discs need it near
        // their own size or every cast would wade through centimetre-fat boxes.
        let params = IntegrationParameters {
            length_unit: detector_radius as f32,
            ..Default::default()
        };
        for (k, p) in points.iter().enumerate() {
            let collider = ColliderBuilder::ball(point_radius as f32)
                .translation(Vector::new(p[0] as f32, p[1] as f32))
                .user_data(k as u128)
                .build();
            let aabb = collider.compute_aabb();
            let handle = colliders.insert(collider);
            broad_phase.set_aabb(&params, handle, aabb);
        }
        World {
            points: points.to_vec(),
            colliders,
            bodies: RigidBodySet::new(),
            broad_phase,
            dispatcher: DefaultQueryDispatcher,
            detector: Ball::new(detector_radius as f32),
            reach: detector_radius + point_radius,
            // The detector stops this far short of contact, so rounding can
            // never leave it overlapping a disc it is about to leave.
            gap: detector_radius * 1e-4,
            centre_bounds: [
                walls[0] + detector_radius,
                walls[1] + detector_radius,
                walls[2] - detector_radius,
                walls[3] - detector_radius,
            ],
        }
    }

    /// Whether the detector can sit at `p` without touching a point or a wall.
    pub fn is_free(&self, p: [f64; 2]) -> bool {
        let b = self.centre_bounds;
        p[0] > b[0]
            && p[1] > b[1]
            && p[0] < b[2]
            && p[1] < b[3]
            && self
                .points
                .iter()
                .all(|q| (q[0] - p[0]).hypot(q[1] - p[1]) > self.reach)
    }

    /// Flies the detector from `pos` along the unit vector `dir` until it hits
    /// something.
    pub fn cast(&self, pos: [f64; 2], dir: [f64; 2]) -> Hit {
        let b = self.centre_bounds;
        let mut wall = (f64::INFINITY, [0.0, 0.0]);
        for (axis, (lo, hi)) in [(b[0], b[2]), (b[1], b[3])].into_iter().enumerate() {
            let v = dir[axis];
            let (t, n) = if v > 0.0 {
                ((hi - pos[axis]) / v, -1.0)
            } else if v < 0.0 {
                ((lo - pos[axis]) / v, 1.0)
            } else {
                continue;
            };
            if t < wall.0 {
                let mut normal = [0.0, 0.0];
                normal[axis] = n;
                wall = (t.max(0.0), normal);
            }
        }
        let query =
            self.broad_phase
                .as_query_pipeline(&self.dispatcher, &self.bodies, &self.colliders, QueryFilter::default());
        let options = ShapeCastOptions {
            max_time_of_impact: wall.0 as f32,
            target_distance: 0.0,
            stop_at_penetration: false,
            compute_impact_geometry_on_penetration: true,
        };
        let start = Pose::translation(pos[0] as f32, pos[1] as f32);
        let vel = Vector::new(dir[0] as f32, dir[1] as f32);
        if let Some((handle, _)) = query.cast_shape(&start, vel, &self.detector, options) {
            let k = self.colliders[handle].user_data as usize;
            let hit = self.contact(pos, dir, k);
            if hit.distance <= wall.0 {
                return hit;
            }
        }
        Hit {
            distance: wall.0,
            normal: wall.1,
            obstacle: Obstacle::Wall,
        }
    }

    /// Exact contact of the detector flying from `pos` along `dir` with point
    /// `k`: the first `t` with `|pos + t dir - p| = reach + gap`.
    fn contact(&self, pos: [f64; 2], dir: [f64; 2], k: usize) -> Hit {
        let p = self.points[k];
        let (wx, wy) = (pos[0] - p[0], pos[1] - p[1]);
        let rr = self.reach + self.gap;
        let bq = wx * dir[0] + wy * dir[1];
        let c = wx * wx + wy * wy - rr * rr;
        // A graze rapier saw in f32 but f64 misses by a hair stops the detector
        // at its closest approach: letting it fly on could skip a point behind.
        let disc = (bq * bq - c).max(0.0);
        let t = (-bq - disc.sqrt()).max(0.0);
        let at = [pos[0] + t * dir[0], pos[1] + t * dir[1]];
        let (nx, ny) = (at[0] - p[0], at[1] - p[1]);
        let n = nx.hypot(ny);
        Hit {
            distance: t,
            normal: [nx / n, ny / n],
            obstacle: Obstacle::Point(k),
        }
    }
}
