//! The scene to be scanned: one triangle mesh of everything (ground, stems,
//! branches, leaves), centred in `f64` before parry3d's `f32` sees it.

use parry3d::math::Vector;
use parry3d::shape::TriMesh;

use crate::error::{invalid, Result};

/// A triangle mesh with a bounding-volume hierarchy, ready for ray casts.
pub struct Scene {
    pub(crate) mesh: TriMesh,
    /// Subtracted from the input coordinates (the bounding-box centre).
    pub offset: [f64; 3],
    /// Number of triangles.
    pub n_triangles: usize,
    /// Which object (stem, branch, leaf, patch of ground...) each triangle belongs to.
    pub(crate) object: Vec<u32>,
}

impl Scene {
    /// Builds the scene from vertices (metres), triangles (vertex indices) and,
    /// optionally, the object each triangle belongs to (for mixed pixels: a
    /// beam straddling two objects; by default all triangles are one object).
    ///
    /// ```
    /// use vdt::scanning::Scene;
    /// let v = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    /// let s = Scene::new(&v, &[[0, 1, 2]], None).unwrap();
    /// assert_eq!(s.n_triangles, 1);
    /// ```
    pub fn new(vertices: &[[f64; 3]], triangles: &[[u32; 3]], object: Option<&[u32]>) -> Result<Self> {
        if triangles.is_empty() || vertices.len() < 3 {
            return Err(invalid("the scene mesh is empty: it needs vertices and triangles"));
        }
        if let Some(i) = vertices.iter().position(|v| !v.iter().all(|c| c.is_finite())) {
            return Err(invalid(format!("scene vertex {i} is not finite: {:?}", vertices[i])));
        }
        let n = vertices.len() as u32;
        if let Some(t) = triangles.iter().position(|t| t.iter().any(|&k| k >= n)) {
            return Err(invalid(format!(
                "triangle {t} refers to vertex {:?}, but there are only {n} vertices",
                triangles[t]
            )));
        }
        let object = match object {
            Some(o) if o.len() != triangles.len() => {
                return Err(invalid(format!(
                    "{} object ids for {} triangles; give one per triangle",
                    o.len(),
                    triangles.len()
                )))
            }
            Some(o) => o.to_vec(),
            None => vec![0; triangles.len()],
        };
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in vertices {
            for a in 0..3 {
                lo[a] = lo[a].min(v[a]);
                hi[a] = hi[a].max(v[a]);
            }
        }
        let offset = [(lo[0] + hi[0]) * 0.5, (lo[1] + hi[1]) * 0.5, (lo[2] + hi[2]) * 0.5];
        let verts: Vec<Vector> = vertices
            .iter()
            .map(|v| {
                Vector::new(
                    (v[0] - offset[0]) as f32,
                    (v[1] - offset[1]) as f32,
                    (v[2] - offset[2]) as f32,
                )
            })
            .collect();
        let mesh = TriMesh::new(verts, triangles.to_vec())
            .map_err(|e| invalid(format!("the scene mesh is not valid: {e:?}")))?;
        Ok(Scene {
            mesh,
            offset,
            n_triangles: triangles.len(),
            object,
        })
    }
}
