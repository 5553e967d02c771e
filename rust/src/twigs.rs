//! Twig lines: how evenly points fill the tube round a line leaving a
//! branch's bark, for the branches stage's twig search
//! (`vdt.branches.twig_lines` in Python).
//!
//! A twig is a centimetre thick, too thin for a ring in a slice, and the
//! wood score cannot tell its points from the leaves'. But its points lie
//! along a line, where a leaf's lie on a patch: a line drawn from a point
//! near the bark through a point further out is a twig's if the points
//! round it fill a thin tube along it evenly, step after step. The search
//! tries tens of thousands of lines per plot, each against a few thousand
//! points, which is why this count lives in the core. All lengths are
//! metres.

use crate::error::{invalid, Result};
use crate::neighbours::per_point;

/// What [`tube_cover`] counts for each line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TubeCover {
    /// Steps of the line that hold at least one point in its tube.
    pub steps: Vec<u32>,
    /// Points in its tube.
    pub held: Vec<u32>,
}

/// For each line (a unit direction from one of `sources`), how many of its
/// `step`-long steps along its first `span` hold a point of its tube (the
/// points within `tube` of the line, ahead of the source), and how many
/// points the tube holds. A line's candidates are its source's points,
/// `points[rows[at[s]..at[s + 1]]]` (e.g. those
/// [`crate::neighbours::points_within`] finds within `span + tube`);
/// `line_source[l]` is line `l`'s source. Runs on `threads` threads (`0` =
/// all cores); the counts do not depend on their number.
///
/// Errors: non-finite coordinates or directions, lengths that are not
/// positive and finite, offsets that do not fit the rows or the rows the
/// points, a line's source out of range, or threads that cannot be started.
///
/// ```
/// use vdt::twigs::tube_cover;
/// // Points every 2 cm along x, and one off the line.
/// let mut pts: Vec<[f64; 3]> = (0..10).map(|i| [0.02 * i as f64, 0.0, 0.0]).collect();
/// pts.push([0.1, 0.1, 0.0]);
/// let rows: Vec<usize> = (0..pts.len()).collect();
/// let lines = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
/// let c = tube_cover(&pts, &[[0.0; 3]], &rows, &[0, rows.len()], &lines, &[0, 0], 0.005, 0.2, 0.025, 1).unwrap();
/// assert_eq!(c.steps, vec![8, 1]); // along x all 8 steps are filled; along y only the source's own
/// assert_eq!(c.held, vec![10, 1]);
/// ```
#[allow(clippy::too_many_arguments)]
pub fn tube_cover(
    points: &[[f64; 3]],
    sources: &[[f64; 3]],
    rows: &[usize],
    at: &[usize],
    lines: &[[f64; 3]],
    line_source: &[usize],
    tube: f64,
    span: f64,
    step: f64,
    threads: usize,
) -> Result<TubeCover> {
    for (name, v) in [("tube", tube), ("span", span), ("step", step)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(invalid(format!("{name} must be a positive length in metres, got {v}")));
        }
    }
    let finite = |p: &[f64; 3]| p.iter().all(|c| c.is_finite());
    if let Some(i) = points.iter().position(|p| !finite(p)) {
        return Err(invalid(format!(
            "point {i} has a NaN or infinite coordinate; drop such points first"
        )));
    }
    if let Some(i) = sources.iter().position(|p| !finite(p)) {
        return Err(invalid(format!("source {i} has a NaN or infinite coordinate")));
    }
    if let Some(i) = lines.iter().position(|p| !finite(p)) {
        return Err(invalid(format!("line {i} has a NaN or infinite direction")));
    }
    if line_source.len() != lines.len() {
        return Err(invalid(format!(
            "{} lines but {} sources of lines",
            lines.len(),
            line_source.len()
        )));
    }
    if at.len() != sources.len() + 1 || at.windows(2).any(|w| w[0] > w[1]) || at.last().is_some_and(|&e| e > rows.len())
    {
        return Err(invalid(format!(
            "the offsets must rise from 0 to at most {} rows, one more than the {} sources",
            rows.len(),
            sources.len()
        )));
    }
    if let Some(&r) = rows.iter().find(|&&r| r >= points.len()) {
        return Err(invalid(format!("row {r} is past the {} points", points.len())));
    }
    if let Some(&s) = line_source.iter().find(|&&s| s >= sources.len()) {
        return Err(invalid(format!(
            "source {s} of a line is past the {} sources",
            sources.len()
        )));
    }
    let n_steps = (span / step).round().max(1.0) as usize;
    let tube2 = tube * tube;
    let counts = per_point(lines.len(), threads, |_, l| {
        let (src, d) = (&sources[line_source[l]], &lines[l]);
        let mut filled = vec![false; n_steps];
        let mut held = 0u32;
        for &r in &rows[at[line_source[l]]..at[line_source[l] + 1]] {
            let q = [points[r][0] - src[0], points[r][1] - src[1], points[r][2] - src[2]];
            let along = q[0] * d[0] + q[1] * d[1] + q[2] * d[2];
            let qq = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
            if along >= 0.0 && along < span && qq - along * along <= tube2 {
                filled[((along / step) as usize).min(n_steps - 1)] = true;
                held += 1;
            }
        }
        (filled.iter().filter(|&&f| f).count() as u32, held)
    })?;
    let (steps, held) = counts.into_iter().unzip();
    Ok(TubeCover { steps, held })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_do_not_hang_on_threads_and_bad_input_is_refused() {
        let pts: Vec<[f64; 3]> = (0..2000)
            .map(|i| {
                let t = i as f64;
                [0.3 * (t * 0.37).sin(), 0.3 * (t * 0.91).cos(), 0.3 * ((t * 0.13) % 1.0)]
            })
            .collect();
        let rows: Vec<usize> = (0..pts.len()).collect();
        let sources = [[0.0; 3], [0.1, 0.0, 0.0]];
        let at = [0, 1000, 2000];
        let lines: Vec<[f64; 3]> = (0..300)
            .map(|i| {
                let a = i as f64 * 0.1;
                [a.cos() * 0.6, a.sin() * 0.6, 0.8]
            })
            .collect();
        let src: Vec<usize> = (0..300).map(|i| i % 2).collect();
        let one = tube_cover(&pts, &sources, &rows, &at, &lines, &src, 0.02, 0.35, 0.025, 1).unwrap();
        assert_eq!(
            one,
            tube_cover(&pts, &sources, &rows, &at, &lines, &src, 0.02, 0.35, 0.025, 2).unwrap()
        );
        assert!(one.steps.iter().zip(&one.held).all(|(&s, &h)| s <= 14 && s <= h));
        assert!(tube_cover(
            &pts,
            &sources,
            &rows,
            &[0, 3000, 2000],
            &lines,
            &src,
            0.02,
            0.35,
            0.025,
            1
        )
        .is_err());
        assert!(tube_cover(&pts, &sources, &rows, &at, &lines, &src[1..], 0.02, 0.35, 0.025, 1).is_err());
        assert!(tube_cover(&pts, &sources, &rows, &at, &lines, &src, 0.0, 0.35, 0.025, 1).is_err());
        assert!(tube_cover(&pts, &sources, &[5000], &[0, 1, 1], &lines, &src, 0.02, 0.35, 0.025, 1).is_err());
    }
}
