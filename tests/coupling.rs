//! Contact with moving colliders and rigid bodies: momentum exchanged both ways, no tunnelling,
//! friction on a slope, and scenes without bodies or moving colliders not running that code.

use weft::scene::ShapeSpec;
use weft::{bake, demo};
use weft_core::{forces, Vec3};

/// In `hammock`, what the ball loses to the cloth is what the cloth gains: over the first impact,
/// the ball's momentum change less gravity's impulse equals minus (the cloth's momentum change
/// less gravity's and the pins' impulses), within 2 %. The ball stays above the cloth.
#[test]
fn hammock_exchanges_momentum_and_holds_the_ball() {
    let (mut scene, mesh) = demo::hammock(12).unwrap();
    scene.air = weft_core::Air::vacuum();
    scene.cloths[0].material.set("bending_hysteresis", 0.0);
    let loaded = scene.build(vec![mesh]).unwrap();
    let mut world = bake::world(&loaded);
    // One substep per call, so the pins' impulse can be summed substep by substep.
    let h = 1.0 / (25.0 * 16.0);
    world.settings.substeps = 1;
    let g = world.gravity;
    let model = world.cloths[0].model.clone();
    let free_mass: f64 = (0..model.particle_count())
        .filter(|&i| !model.pinned[i])
        .map(|i| model.lumped_mass[i])
        .sum();
    let momentum =
        |v: &[Vec3]| -> Vec3 { v.iter().zip(&model.lumped_mass).map(|(v, m)| v * *m).sum() };
    let ball_mass = world.bodies.as_ref().unwrap().mass(0);
    let (mut pins, mut t) = (Vec3::zeros(), 0.0);
    let p0 = momentum(&world.cloths[0].state.velocities);
    let b0 = world.bodies.as_ref().unwrap().velocity(0).0 * ball_mass;
    let mut f = vec![Vec3::zeros(); model.particle_count()];
    let mut lowest_gap = f64::INFINITY;
    // 0.6 s: the ball falls 0.3 s, then the cloth stops it and throws it back up.
    for _ in 0..240 {
        world.step_frame(h).unwrap();
        t += h;
        let s = &world.cloths[0].state;
        f.iter_mut().for_each(|f| *f = Vec3::zeros());
        forces::elastic(&model, &s.positions, &s.velocities, &mut f);
        for i in 0..model.particle_count() {
            if model.pinned[i] {
                // What the pinned particles pull on the free ones: minus the internal forces on them.
                pins -= f[i] * h;
            }
        }
        let (ball, _) = world.bodies.as_ref().unwrap().pose(0);
        for x in &s.positions {
            let r = ((x.x - ball.x).powi(2) + (x.z - ball.z).powi(2)).sqrt();
            if r < 0.05 {
                lowest_gap = lowest_gap.min(ball.y - x.y);
            }
        }
    }
    let cloth_gain = momentum(&world.cloths[0].state.velocities) - p0 - g * (free_mass * t) - pins;
    let ball_gain =
        world.bodies.as_ref().unwrap().velocity(0).0 * ball_mass - b0 - g * (ball_mass * t);
    let scale = ball_mass * 9.81 * 0.3;
    assert!(
        ball_gain.y > 0.5 * scale,
        "the cloth must have stopped the ball: {ball_gain:?}"
    );
    let error = (ball_gain + cloth_gain).norm() / ball_gain.norm();
    assert!(
        error < 0.02,
        "ball {ball_gain:?} vs cloth {cloth_gain:?}: {:.2} %",
        error * 100.0
    );
    // The ball's centre stayed above the cloth under it by about its radius.
    assert!(lowest_gap > 0.12, "{lowest_gap}");
}

/// A scene without bodies or moving colliders never steps rapier or moves a collider.
#[test]
fn still_scenes_do_not_run_the_coupling() {
    let loaded = demo::load("tablecloth", 6).unwrap();
    let mut world = bake::world(&loaded);
    let stats = world.step_frame(0.04).unwrap();
    assert_eq!((stats.rigid_body_steps, stats.collider_moves), (0, 0));
    assert!(world.bodies.is_none());
    let loaded = demo::load("drop-on-box", 6).unwrap();
    let mut world = bake::world(&loaded);
    let stats = world.step_frame(0.04).unwrap();
    // One rigid-body step per substep (none halved in the first frame's free fall).
    assert_eq!(stats.rigid_body_steps, loaded.scene.solver.substeps);
}

/// `paddle`: a thin keyframed paddle sweeps through a hanging sheet at 11.7 m/s (47 mm a
/// substep, more than twice its thickness). No particle is ever inside it, none crosses its face
/// from front to back (cloth may only go round its edges), and it carries the cloth.
#[test]
fn a_fast_paddle_does_not_tunnel_through_the_sheet() {
    let loaded = demo::load("paddle", 16).unwrap();
    let mut world = bake::world(&loaded);
    world.settings.substeps = 1;
    let n = world.cloths[0].state.positions.len();
    // Where each particle is in the paddle's frame: its height off the face plane, and whether
    // it is within the face's outline.
    let side = |world: &weft_core::World, i: usize| {
        let p = &world.colliders[0];
        let l = world.cloths[0].state.positions[i] - p.translation();
        (l.z, l.x.abs() < 0.15 && l.y.abs() < 0.15)
    };
    let mut before: Vec<(f64, bool)> = (0..n).map(|i| side(&world, i)).collect();
    let (mut moves, mut carried, mut halvings) = (0, 0, 0);
    // To 0.28 s (the sweep ends at 0.26 s), substep by substep.
    for _ in 0..7 * 16 {
        let stats = world.step_frame(0.04 / 16.0).unwrap();
        moves += stats.collider_moves;
        halvings += stats.halvings;
        for (i, was) in before.iter_mut().enumerate() {
            let now = side(&world, i);
            assert!(
                world.colliders[0]
                    .signed_distance(&world.cloths[0].state.positions[i])
                    .0
                    > -1e-6,
                "particle {i} inside the paddle"
            );
            assert!(
                !(was.0 > 0.0 && now.0 < 0.0 && was.1 && now.1),
                "particle {i} went through the paddle's face: {was:?} → {now:?}"
            );
            *was = now;
        }
    }
    for b in &before {
        if b.1 && b.0 > 0.0 && b.0 < 0.05 {
            carried += 1;
        }
    }
    // A halved substep moves the paddle three times: its first try and its two halves.
    assert_eq!(moves, 7 * 16 + 2 * halvings);
    assert!((world.colliders[0].translation().z - 0.3).abs() < 1e-9);
    assert!(
        carried > 4,
        "the paddle carried the cloth ({carried} particles on its face)"
    );
}

/// A sheet dropped at 20 m/s onto a 5 mm plate (50 mm a substep, ten times the plate) ends on it.
#[test]
fn a_fast_drop_onto_a_thin_plate_ends_on_top() {
    let mesh = weft_core::mesh::grid(0.3, 8, 0.05);
    let model = weft_core::ClothModel::new(
        &mesh,
        &weft_core::Material::cotton(),
        &[],
        Default::default(),
    )
    .unwrap();
    let plate = weft_core::Collider::new(
        "plate",
        weft_core::ColliderShape::Box {
            half_extents: Vec3::new(0.5, 0.0025, 0.5),
        },
        Vec3::zeros(),
        Vec3::zeros(),
    );
    let mut world =
        weft_core::World::new(Vec3::new(0.0, -9.81, 0.0), vec![plate], Default::default());
    world.add_cloth("sheet", model);
    for v in &mut world.cloths[0].state.velocities {
        *v = Vec3::new(0.0, -20.0, 0.0);
    }
    for _ in 0..10 {
        world.step_frame(0.04).unwrap();
    }
    for x in &world.cloths[0].state.positions {
        assert!(
            x.y > 0.0025 - 1e-6,
            "a particle went through the plate: {x:?}"
        );
    }
}

/// A cloth patch on a plane tilted by θ: with friction above tan θ it stays, within 0.1 mm over
/// a second (`STICK_SPEED` for a second); below, it slides with a = g (sin θ − μ cos θ), within
/// 5 %. With friction only as the damper lagged at the substep's start, the patch crept 0.70 mm
/// at 12 substeps a frame and 5.3 mm at 4; solved again as stuck (`ImplicitEuler::stick`),
/// 0.073 mm at 2, 4 and 12 substeps, 0.58 mm at 8 (its first substep, a first touch, slides).
#[test]
fn friction_on_a_tilted_plane() {
    let slide = |theta_deg: f64, mu: f64| -> (f64, f64) {
        let theta = theta_deg.to_radians();
        let (s, c) = theta.sin_cos();
        let normal = Vec3::new(-s, c, 0.0);
        let downhill = -Vec3::new(c, s, 0.0);
        let material = weft_core::Material::cotton();
        let gap = material.thickness;
        let mesh = weft_core::mesh::sheet(6, 6, |u, v| {
            let (a, b) = (u * 0.2 - 0.1, v * 0.2 - 0.1);
            Vec3::new(c, s, 0.0) * a + Vec3::z() * b + normal * gap
        });
        let model = weft_core::ClothModel::new(&mesh, &material, &[], Default::default()).unwrap();
        let plane = weft_core::Collider::new(
            "slope",
            weft_core::ColliderShape::Plane { normal },
            Vec3::zeros(),
            Vec3::zeros(),
        )
        .with_friction(mu);
        let mut world =
            weft_core::World::new(Vec3::new(0.0, -9.81, 0.0), vec![plane], Default::default());
        world.air = weft_core::Air::vacuum();
        world.add_cloth("patch", model);
        let centre = |w: &weft_core::World| {
            let c = &w.cloths[0];
            c.state.centre_of_mass(&c.model).dot(&downhill)
        };
        let start = centre(&world);
        let mut at = Vec::new();
        for frame in 1..=25 {
            world.step_frame(0.04).unwrap();
            if frame == 12 || frame == 25 {
                at.push((frame as f64 * 0.04, centre(&world) - start));
            }
        }
        // s = ½ a t² from rest: the acceleration from the motion between 0.48 s and 1 s.
        let a = 2.0 * (at[1].1 - at[0].1) / (at[1].0.powi(2) - at[0].0.powi(2));
        (at[1].1, a)
    };
    let (moved, _) = slide(20.0, 0.5);
    assert!(moved.abs() < 1e-4, "μ = 0.5 > tan 20°: moved {moved} m");
    let (_, a) = slide(30.0, 0.3);
    let expected = 9.81 * (30f64.to_radians().sin() - 0.3 * 30f64.to_radians().cos());
    assert!(
        (a - expected).abs() < 0.05 * expected,
        "a = {a:.4} m/s², expected {expected:.4}"
    );
}

/// A sheet folded onto itself (its upper half 6 cm above the lower, joined by the fold) falls onto
/// the floor: with self-collision the upper half comes to rest on the lower, a thickness above
/// it, and the lower half stays on the floor's gap (a thickness) instead of being pressed into
/// it (without the pass's support by the floor: 1.1 mm of the 2 mm gap at four substeps a
/// frame); without self-collision the upper half falls through the lower to the floor.
#[test]
fn self_collision_keeps_a_folded_sheet_from_passing_through_itself() {
    let run = |self_collision: bool| -> (f64, usize, f64) {
        let material = weft_core::Material::cotton();
        let (l, r, y0) = (0.3, 0.03, material.thickness * 1.5);
        let total = 2.0 * l + std::f64::consts::PI * r;
        let mesh = weft_core::mesh::sheet(48, 8, |u, v| {
            let s = u * total;
            let z = 0.3 * v;
            if s <= l {
                Vec3::new(s, y0, z)
            } else if s <= l + std::f64::consts::PI * r {
                let a = (s - l) / r;
                Vec3::new(l + r * a.sin(), y0 + r - r * a.cos(), z)
            } else {
                Vec3::new(l - (s - l - std::f64::consts::PI * r), y0 + 2.0 * r, z)
            }
        });
        let model = weft_core::ClothModel::new(&mesh, &material, &[], Default::default()).unwrap();
        let floor = weft_core::Collider::new(
            "floor",
            weft_core::ColliderShape::Plane { normal: Vec3::y() },
            Vec3::zeros(),
            Vec3::zeros(),
        );
        let mut world =
            weft_core::World::new(Vec3::new(0.0, -9.81, 0.0), vec![floor], Default::default());
        world.add_cloth("folded", model);
        if self_collision {
            world.cloths[0].self_collision = Some(Default::default());
        }
        let mut pairs = 0;
        for _ in 0..25 {
            pairs += world.step_frame(0.04).unwrap().self_collision_pairs;
        }
        // The upper half's lowest particle away from the fold and the edges (its edges may
        // drape over the lower half's, down to the floor beside it).
        let c = &world.cloths[0];
        let lowest = c
            .state
            .positions
            .iter()
            .zip(&mesh.uvs.as_ref().unwrap()[..])
            .filter(|(x, uv)| {
                uv[0] * total > l + std::f64::consts::PI * r + 0.05
                    && x.x > 0.05
                    && (0.05..0.25).contains(&x.z)
            })
            .map(|(x, _)| x.y)
            .fold(f64::INFINITY, f64::min);
        // The lowest particle of all: the lower half, on the floor.
        let floor = c
            .state
            .positions
            .iter()
            .map(|x| x.y)
            .fold(f64::INFINITY, f64::min);
        (lowest, pairs, floor)
    };
    let thickness = weft_core::Material::cotton().thickness;
    let (through, none, _) = run(false);
    assert_eq!(none, 0, "off, the pass never runs");
    assert!(
        through < 1.5 * thickness,
        "without self-collision the halves pass: {through}"
    );
    let (held, pairs, floor) = run(true);
    assert!(pairs > 0);
    assert!(
        held > 1.7 * thickness,
        "the upper half must lie on the lower: {held}"
    );
    assert!(
        floor > 0.9 * thickness,
        "the lower half must rest on the floor's gap of {thickness} m, not in it: {floor}"
    );
}

/// A collider made from the user's own mesh (the `Table` node of a glTF: a box of 12
/// triangles) holds the cloth as the box primitive of the same size does.
#[test]
fn a_mesh_collider_holds_cloth_like_its_primitive() {
    let scene =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/gltf-table/scene.toml");
    let run = |mesh: bool| {
        let text = std::fs::read_to_string(&scene).unwrap();
        let mut s = weft::scene::Scene::parse(&scene, &text).unwrap();
        s.frames = 10;
        let c = &mut s.colliders[0];
        if mesh {
            c.shape = ShapeSpec::Mesh {
                mesh: scene.parent().unwrap().join("table.gltf"),
                nodes: vec!["Table".into()],
                animation: None,
            };
            c.translation = [0.0; 3];
        } else {
            c.shape = ShapeSpec::Box {
                half_extents: [0.3, 0.025, 0.3],
            };
            c.translation = [0.0, 0.75, 0.0];
        }
        let cloth = weft_importers::load_nodes(
            &scene.parent().unwrap().join("table.gltf"),
            &["Cloth".into()],
        )
        .unwrap();
        let loaded = s.build(vec![cloth]).unwrap();
        let mut world = bake::world(&loaded);
        let mut out = Vec::new();
        for _ in 0..10 {
            world.step_frame(0.04).unwrap();
            out.push(world.cloths[0].state.positions.clone());
        }
        out
    };
    let (fa, fb) = (run(true), run(false));
    // The cloth lands in frame 6 (index 5): then the two agree to a millimetre or two. What
    // follows is a chain of buckling choices that amplifies any difference (0.9, 5.1, 5.7, 8.7,
    // 11.2 mm RMS at frames 6 to 10; 1.4, 2.7, 4.3, 5.0, 5.8 before the contacts' step
    // damping), so a frame later they agree to millimetres and after that only in where the
    // cloth ends up. A cloth that fell through the mesh would be 10 cm off by then.
    let rms = |k: usize| {
        let s: f64 = fa[k]
            .iter()
            .zip(&fb[k])
            .map(|(p, q)| (p - q).norm_squared())
            .sum();
        (s / fa[k].len() as f64).sqrt()
    };
    assert!(
        rms(4) == 0.0,
        "identical until the cloth touches: {}",
        rms(4)
    );
    assert!(
        rms(5) < 2e-3,
        "mesh and primitive differ by {} m RMS",
        rms(5)
    );
    assert!(
        rms(6) < 8e-3,
        "mesh and primitive differ by {} m RMS",
        rms(6)
    );
    let lowest = fa[9].iter().map(|p| p.y).fold(f64::INFINITY, f64::min);
    assert!(
        lowest < 0.7,
        "the cloth drapes over the table's rim: {lowest}"
    );
    let table = 0.775 + weft_core::Material::cotton().thickness - 1e-4;
    for p in &fa[9] {
        assert!(
            !(p.x.abs() < 0.29 && p.z.abs() < 0.29 && p.y < table),
            "a particle inside the table mesh: {p:?}"
        );
    }
}

/// `flag`: in its rising, gusty wind the flag flies (its free edge stays up and downwind) and
/// flutters out of its plane; in still air nothing moves it out of its plane (it only shears under
/// its weight). The gusts come from a seed: two bakes are identical.
#[test]
fn the_flag_flies_and_flutters_in_gusty_wind() {
    let run = |wind: bool| {
        let (mut scene, mesh) = demo::flag(12).unwrap();
        if !wind {
            scene.wind_keys.clear();
            scene.air.gust.speed = 0.0;
        }
        let loaded = scene.build(vec![mesh]).unwrap();
        let mut world = bake::world(&loaded);
        let free: Vec<usize> = (0..world.cloths[0].model.particle_count())
            .filter(|&i| (world.cloths[0].model.rest_positions[i].x - 1.23).abs() < 1e-6)
            .collect();
        let mut side = Vec::new();
        let mut last = Vec::new();
        for frame in 0..75 {
            world.step_frame(0.04).unwrap();
            let x = &world.cloths[0].state.positions;
            let mean = free.iter().map(|&i| x[i]).sum::<Vec3>() / free.len() as f64;
            if frame >= 50 {
                side.push(mean.z);
            }
            last = x.clone();
        }
        let x = &world.cloths[0].state.positions;
        let mean = free.iter().map(|&i| x[i]).sum::<Vec3>() / free.len() as f64;
        let spread = {
            let m = side.iter().sum::<f64>() / side.len() as f64;
            (side.iter().map(|z| (z - m).powi(2)).sum::<f64>() / side.len() as f64).sqrt()
        };
        (mean, spread, last)
    };
    let (flying, flutter, a) = run(true);
    let (still, calm, _) = run(false);
    assert!(
        flying.x > 0.9 && flying.y > 1.2,
        "flying: free edge at {flying:?}"
    );
    assert!(
        still.z == 0.0 && calm == 0.0,
        "still air: free edge at {still:?}"
    );
    assert!(
        flutter > 0.005,
        "the free edge flutters: {flutter} m RMS sideways"
    );
    let (_, _, b) = run(true);
    assert_eq!(a, b, "the same gusts every bake");
}

/// The momentum of the first cloth and of the first body (of mass `body_mass`), N·s.
fn cloth_and_body_momentum(w: &weft_core::World, body_mass: f64) -> (Vec3, Vec3) {
    let c = &w.cloths[0];
    let cloth = c
        .state
        .velocities
        .iter()
        .zip(&c.model.lumped_mass)
        .map(|(v, m)| v * *m)
        .sum();
    (cloth, w.bodies.as_ref().unwrap().velocity(0).0 * body_mass)
}

/// A sheet carried by a box (one edge attached) as both fall and the box spins: the carried
/// particles stay where they were on the box, and the pair's momentum changes by gravity alone
/// (what the sheet pulls, the box feels), within 1 %.
#[test]
fn cloth_attached_to_a_body_moves_with_it_both_ways() {
    let mesh = weft_core::mesh::sheet(8, 8, |u, v| Vec3::new(0.1 + 0.5 * u, 1.0, -0.25 + 0.5 * v));
    let edge: Vec<u32> = mesh.groups["edge_u0"].clone();
    let model = weft_core::ClothModel::new(
        &mesh,
        &weft_core::Material::cotton(),
        &edge,
        Default::default(),
    )
    .unwrap();
    let mut world = weft_core::World::new(Vec3::new(0.0, -9.81, 0.0), vec![], Default::default());
    world.air = weft_core::Air::vacuum();
    world.add_cloth("cape", model);
    world
        .add_bodies(&[weft_core::BodyDesc {
            name: "box".into(),
            shape: weft_core::ColliderShape::Box {
                half_extents: Vec3::new(0.1, 0.1, 0.3),
            },
            translation: Vec3::new(0.0, 1.0, 0.0),
            rotation: Vec3::zeros(),
            linear_velocity: Vec3::new(1.0, 2.0, 0.0),
            angular_velocity: Vec3::new(0.0, 0.0, 3.0),
            density: 100.0,
            friction: 0.5,
            restitution: 0.0,
            dynamic: true,
        }])
        .unwrap();
    let particles: Vec<usize> = edge.iter().map(|&p| p as usize).collect();
    world.attach(0, &particles, 0).unwrap();
    let b = world.bodies.as_ref().unwrap();
    let (mb, mc) = (b.mass(0), world.cloths[0].model.total_mass());
    let momentum = |w: &weft_core::World| {
        let (cloth, body) = cloth_and_body_momentum(w, mb);
        cloth + body
    };
    // The carried particles move with the box from the first substep on.
    world.step_frame(0.04).unwrap();
    let p0 = momentum(&world);
    for _ in 0..15 {
        world.step_frame(0.04).unwrap();
    }
    let gained = momentum(&world) - p0;
    let expected = Vec3::new(0.0, -9.81, 0.0) * ((mb + mc) * 0.6);
    assert!(
        (gained - expected).norm() < 0.01 * expected.norm(),
        "momentum gained {gained:?}, gravity gave {expected:?}"
    );
    let (x, r) = world.bodies.as_ref().unwrap().pose(0);
    let q = nalgebra::UnitQuaternion::from_scaled_axis(r);
    assert!(r.norm() > 0.5, "the box turned: {r:?}");
    let c = &world.cloths[0];
    for &i in &particles {
        let local = q.inverse() * (c.state.positions[i] - x);
        assert!(
            (local.x - 0.1).abs() < 2e-3,
            "carried particle {i} drifted: {local:?}"
        );
    }
}

/// A thin bar (a rigid body with a 1 × 1 × 60 cm box *mesh*, 0.12 kg) thrown at 5 m/s through
/// a free sheet in zero gravity: its edges pass between the cloth's vertices, where the
/// edge–edge impact pass catches them, and the pair's momentum is conserved within 3 % of
/// what they exchange. Before that pass gave the body its reaction, the cloth gained what the
/// bar never lost, and the bar, pushed by the rest alone, sped up to 12.5 m/s (error 130 %).
#[test]
fn a_thin_mesh_body_through_a_sheet_conserves_momentum() {
    let (hx, hz) = (0.005, 0.3);
    let vertices: Vec<Vec3> = (0..8)
        .map(|i| {
            let pick = |bit: usize, half: f64| if i & bit == 0 { -half } else { half };
            Vec3::new(pick(1, hx), pick(2, hx), pick(4, hz))
        })
        .collect();
    // The six faces, counter-clockwise seen from outside.
    let triangles: Vec<[u32; 3]> = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ]
    .iter()
    .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
    .collect();
    let mesh = weft_core::mesh::sheet(8, 8, |u, v| Vec3::new(0.4 * u - 0.2, 0.0, 0.4 * v - 0.2));
    let cotton = weft_core::Material::cotton();
    let model = weft_core::ClothModel::new(&mesh, &cotton, &[], Default::default()).unwrap();
    let mut world = weft_core::World::new(Vec3::zeros(), vec![], Default::default());
    world.air = weft_core::Air::vacuum();
    world.add_cloth("sheet", model);
    world
        .add_bodies(&[weft_core::BodyDesc {
            name: "bar".into(),
            shape: weft_core::ColliderShape::Mesh {
                vertices,
                triangles,
            },
            translation: Vec3::new(0.026, 0.05, 0.0),
            rotation: Vec3::zeros(),
            linear_velocity: Vec3::new(0.0, -5.0, 0.0),
            angular_velocity: Vec3::zeros(),
            density: 2000.0,
            friction: 0.5,
            restitution: 0.0,
            dynamic: true,
        }])
        .unwrap();
    let mb = world.bodies.as_ref().unwrap().mass(0);
    let (c0, b0) = cloth_and_body_momentum(&world, mb);
    for _ in 0..10 {
        world.step_frame(0.04).unwrap();
    }
    let (c1, b1) = cloth_and_body_momentum(&world, mb);
    let (cloth, bar) = (c1 - c0, b1 - b0);
    assert!(bar.y > 0.05, "the sheet must have slowed the bar: {bar:?}");
    assert!(
        (cloth + bar).norm() < 0.03 * bar.norm(),
        "cloth gained {cloth:?}, bar {bar:?}"
    );
}
