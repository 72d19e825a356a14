//! Mesh colliders that deform (a vertex animation over their mesh, as a character's body is
//! baked): the cloth rides on a surface that moves under it, a thin part sweeping at 5 m/s does
//! not pass through the cloth, and cloth bound to a surface follows it. Each check is against
//! the collider's own geometry (an analytic box here), not weft's contact code.

use weft_core::mesh::sheet;
use weft_core::{
    BendingModel, ClothModel, Collider, ColliderShape, Material, Method, SolverSettings, Vec3,
    VertexAnimation, World,
};

/// A box from `lo` to `hi` as 8 vertices and 12 outward (counter-clockwise) triangles.
fn box_mesh(lo: Vec3, hi: Vec3) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let v = (0..8)
        .map(|i| {
            Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    let t = vec![
        [0, 2, 3],
        [0, 3, 1], // -z
        [4, 5, 7],
        [4, 7, 6], // +z
        [0, 1, 5],
        [0, 5, 4], // -y
        [2, 6, 7],
        [2, 7, 3], // +y
        [0, 4, 6],
        [0, 6, 2], // -x
        [1, 3, 7],
        [1, 7, 5], // +x
    ];
    (v, t)
}

/// A collider from a box whose corners at each time come from `corners(t)`, sampled at 50 fps
/// (a baked cache) over `seconds`.
fn animated_box(name: &str, seconds: f64, corners: impl Fn(f64) -> (Vec3, Vec3)) -> Collider {
    let (lo, hi) = corners(0.0);
    let (vertices, triangles) = box_mesh(lo, hi);
    let times: Vec<f64> = (0..=(seconds * 50.0).round() as usize)
        .map(|k| k as f64 / 50.0)
        .collect();
    let frames = times
        .iter()
        .map(|&t| {
            let (lo, hi) = corners(t);
            box_mesh(lo, hi).0
        })
        .collect();
    Collider::new(
        name,
        ColliderShape::Mesh {
            vertices,
            triangles,
        },
        Vec3::zeros(),
        Vec3::zeros(),
    )
    .with_animation(VertexAnimation { times, frames }, 0.0)
    .unwrap()
}

fn inside(p: &Vec3, (lo, hi): (Vec3, Vec3)) -> bool {
    (0..3).all(|k| p[k] > lo[k] && p[k] < hi[k])
}

fn implicit(substeps: usize) -> SolverSettings {
    SolverSettings::of(Method::Implicit, substeps, 10)
}

/// z of the 1 cm plate's centre at `t`: still at −0.3 m until 0.1 s, then 5 m/s to +0.1 m.
fn z(t: f64) -> f64 {
    (-0.3 + 5.0 * (t - 0.1).max(0.0)).min(0.1)
}

/// The plate's corners at `t`.
fn plate(t: f64) -> (Vec3, Vec3) {
    let c = Vec3::new(0.0, 1.1, z(t));
    let e = Vec3::new(0.1, 0.1, 0.005);
    (c - e, c + e)
}

/// A 60 cm cotton sheet of `n` × `n` quads hung by its top edge in the plate's path.
fn hanging_sheet(n: usize) -> ClothModel {
    let mesh = sheet(n, n, |u, v| Vec3::new(-0.3 + 0.6 * v, 1.5 - 0.6 * u, 0.0));
    let top = mesh.groups["edge_u0"].clone();
    ClothModel::new(&mesh, &Material::cotton(), &top, BendingModel::default()).unwrap()
}

/// A 1 cm plate sweeps into a hanging cotton sheet at 5 m/s and on for 10 cm: 2.5 cm a
/// substep (8 a frame), two and a half times its thickness. (At 4 substeps implicit Euler
/// stretches the sheet past its limit on impact, as it does against the same plate keyframed
/// as a rigid box.) No particle is ever inside the plate, and none that starts in the plate's
/// path (within its outline) is ever behind it within its outline: the sheet is carried ahead
/// of it. One from outside the path may end there, by wrapping around the plate's rim (with
/// `linearise_at = "prediction"` a particle from the sheet's side comes in around the bottom
/// corner, 6 cm behind the face, never in contact).
#[test]
fn a_thin_plate_at_five_metres_a_second_does_not_pass_through_the_cloth() {
    let model = hanging_sheet(16);
    let mut w = World::new(
        Vec3::new(0.0, -9.81, 0.0),
        vec![animated_box("plate", 0.5, plate)],
        implicit(8),
    );
    w.add_cloth("sheet", model);
    let (lo, hi) = plate(0.0);
    let path: Vec<bool> = w.cloths[0]
        .state
        .positions
        .iter()
        .map(|p| p.x > lo.x && p.x < hi.x && p.y > lo.y && p.y < hi.y)
        .collect();
    assert!(
        path.iter().any(|&p| p),
        "particles start in the plate's path"
    );
    let mut carried = 0;
    for frame in 1..=12 {
        w.step_frame(0.04).unwrap();
        let t = frame as f64 * 0.04;
        let (lo, hi) = plate(t);
        for (i, p) in w.cloths[0].state.positions.iter().enumerate() {
            assert!(
                !inside(p, (lo, hi)),
                "frame {frame}: particle {i} inside the plate at {p:?}"
            );
            let within = p.x > lo.x && p.x < hi.x && p.y > lo.y && p.y < hi.y;
            assert!(
                !path[i] || !within || p.z >= hi.z - 1e-9 || z(t) < 0.0,
                "frame {frame}: particle {i} went through the plate (z {} behind its face {})",
                p.z,
                hi.z
            );
            if within && z(t) > 0.0 && p.z >= hi.z - 1e-9 {
                carried += 1;
            }
        }
    }
    assert!(carried > 0, "the plate met the sheet");
}

/// A cotton square lies on a box whose top rises 20 cm in 0.4 s (a vertex animation, as a
/// shoulder lifts): it rides up on it, never inside it, and rests on the top at the end.
#[test]
fn cloth_rides_on_a_surface_that_rises_under_it() {
    let top = |t: f64| 0.5 + 0.2 * (t / 0.4).min(1.0);
    let body = |t: f64| (Vec3::new(-0.4, 0.0, -0.4), Vec3::new(0.4, top(t), 0.4));
    let mesh = weft_core::mesh::grid(0.6, 12, 0.52);
    let model = ClothModel::new(&mesh, &Material::cotton(), &[], BendingModel::default()).unwrap();
    let thickness = Material::cotton().thickness;
    let mut w = World::new(
        Vec3::new(0.0, -9.81, 0.0),
        vec![animated_box("body", 1.0, body)],
        implicit(8),
    );
    w.add_cloth("square", model);
    for frame in 1..=25 {
        w.step_frame(0.04).unwrap();
        let b = body(frame as f64 * 0.04);
        for p in &w.cloths[0].state.positions {
            assert!(
                !inside(p, b),
                "frame {frame}: a particle inside the box at {p:?}"
            );
        }
    }
    let x = &w.cloths[0].state.positions;
    let centre = x
        .iter()
        .min_by(|a, b| (a.x.hypot(a.z)).total_cmp(&b.x.hypot(b.z)))
        .unwrap();
    assert!(
        (centre.y - (0.7 + thickness)).abs() < 0.005,
        "the centre rests at {} on a top at 0.7 (thickness {thickness})",
        centre.y
    );
}

/// A strip's top edge bound to a box's side follows the side exactly as it moves and deforms
/// (it slides 0.3 m along x while its top rises by 0.1 m); the rest hangs below it.
#[test]
fn cloth_bound_to_a_surface_follows_it() {
    let body = |t: f64| {
        let s = (t / 0.5).min(1.0);
        (
            Vec3::new(-0.2 + 0.3 * s, 0.6, -0.2),
            Vec3::new(0.2 + 0.3 * s, 1.0 + 0.1 * s, 0.0),
        )
    };
    // The strip hangs 1 mm in front of the box's +z face, its top row at y = 0.95.
    let mesh = sheet(10, 4, |u, v| {
        Vec3::new(-0.15 + 0.3 * v, 0.95 - 0.5 * u, 0.001)
    });
    let top = mesh.groups["edge_u0"].clone();
    let model = ClothModel::new(&mesh, &Material::cotton(), &top, BendingModel::default()).unwrap();
    let rest: Vec<Vec3> = top.iter().map(|&i| mesh.positions[i as usize]).collect();
    let mut w = World::new(
        Vec3::new(0.0, -9.81, 0.0),
        vec![animated_box("body", 1.0, body)],
        implicit(4),
    );
    w.add_cloth("strip", model);
    let particles: Vec<usize> = top.iter().map(|&i| i as usize).collect();
    w.bind(0, &particles, 0).unwrap();
    for _ in 0..20 {
        w.step_frame(0.04).unwrap();
    }
    // At 0.8 s the box has moved 0.3 m along x and its +z face is stretched along y: a point
    // at height y on it (from 0.6 to 1.0) is now at 0.6 + (y − 0.6) · 0.5 / 0.4.
    for (k, &i) in top.iter().enumerate() {
        let p = w.cloths[0].state.positions[i as usize];
        let want = Vec3::new(rest[k].x + 0.3, 0.6 + (rest[k].y - 0.6) * 0.5 / 0.4, 0.001);
        assert!(
            (p - want).norm() < 1e-9,
            "bound particle {i} at {p:?}, its surface point at {want:?}"
        );
    }
    let lowest = weft_core::metrics::lowest_height(&w.cloths[0].state.positions);
    assert!(
        lowest < 0.7,
        "the strip hangs below its bound edge (lowest {lowest})"
    );
}

/// An 8 mm rod, thinner than the gaps between a coarse sheet's vertices (7.5 cm), sweeps into
/// it at 5 m/s between two rows: no vertex lies in its path, only the edges between them. The
/// edge–edge pass carries the sheet ahead of it: where the rod's middle crosses each column of
/// the sheet, the sheet (interpolated between the rows above and below the rod) is never
/// behind the rod's front face.
#[test]
fn a_rod_between_a_coarse_sheets_vertices_does_not_pass_through_it() {
    let z = |t: f64| (-0.3 + 5.0 * (t - 0.1).max(0.0)).min(0.1);
    // Rows at y = 1.5, 1.425, …: the rod's centre at 1.2375 lies halfway between 1.275 and 1.2.
    let rod = |t: f64| {
        let c = Vec3::new(0.0, 1.2375, z(t));
        let e = Vec3::new(0.2, 0.004, 0.004);
        (c - e, c + e)
    };
    let mesh = sheet(8, 8, |u, v| Vec3::new(-0.3 + 0.6 * v, 1.5 - 0.6 * u, 0.0));
    let top = mesh.groups["edge_u0"].clone();
    let model = ClothModel::new(&mesh, &Material::cotton(), &top, BendingModel::default()).unwrap();
    let mut w = World::new(
        Vec3::new(0.0, -9.81, 0.0),
        vec![animated_box("rod", 0.5, rod)],
        implicit(8),
    );
    w.add_cloth("sheet", model);
    let (upper, lower) = (3, 4); // the rows at 1.275 and 1.2
    for frame in 1..=12 {
        w.step_frame(0.04).unwrap();
        let t = frame as f64 * 0.04;
        if z(t) <= 0.0 {
            continue;
        }
        let x = &w.cloths[0].state.positions;
        let front = rod(t).1.z;
        for col in 2..=6 {
            // The sheet's particles run down each column: column v, row u is v · 9 + u.
            let (a, b) = (x[col * 9 + upper], x[col * 9 + lower]);
            let s = ((a.y - 1.2375) / (a.y - b.y)).clamp(0.0, 1.0);
            let at_rod = a.lerp(&b, s);
            assert!(
                at_rod.z >= front - 1e-6,
                "frame {frame}, column {col}: the sheet at the rod is at z {:.4}, behind its front face {front:.4}",
                at_rod.z
            );
        }
    }
}

/// A halved substep where something moves (the world goes back: the cloth, and the colliders'
/// poses and shapes) is two substeps of half its length: the plate sweeping into the sheet at
/// 5 m/s, with XPBD (which carries nothing between substeps) at 8 substeps each halved once,
/// against 16 substeps. The same to 1e-12 m (the halves' times are 0.5 (t₀ + t₁), the fixed
/// substeps' t₀ + k h: they may differ in the last bit). Fails if the plate is not put back
/// before the halves (it would move twice as far in the first half), or the cloth is not.
#[test]
fn a_halved_substep_against_a_moving_collider_is_two_half_substeps() {
    let model = hanging_sheet(12);
    let run = |substeps: usize, halvings: usize| {
        let settings = SolverSettings {
            max_halvings: halvings,
            max_strain_change: f64::MIN_POSITIVE,
            ..SolverSettings::of(Method::Xpbd, substeps, 10)
        };
        let mut w = World::new(
            Vec3::new(0.0, -9.81, 0.0),
            vec![animated_box("plate", 0.5, plate)],
            settings,
        );
        w.add_cloth("sheet", model.clone());
        let mut halved = 0;
        for _ in 0..8 {
            halved += w.step_frame(0.04).unwrap().halvings;
        }
        (w.cloths[0].state.positions.clone(), halved)
    };
    let (halved, count) = run(8, 1);
    assert_eq!(count, 8 * 8, "every substep halves once");
    let (fixed, _) = run(16, 0);
    let worst = halved
        .iter()
        .zip(&fixed)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-12, "{worst} m apart");
    // The plate reached the sheet (frame 3 on), so the contacts were part of it.
    assert!(
        fixed.iter().any(|p| p.z > 0.01),
        "the plate never met the sheet"
    );
}
