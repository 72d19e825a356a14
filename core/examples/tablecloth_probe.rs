// Quick probe of the reference scene: `cargo run --release -p weft-core --example tablecloth_probe N SUBSTEPS`.
use std::time::Instant;
use weft_core::*;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(40);
    let substeps: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(4);
    let tol: f64 = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(1e-3);
    let mesh = mesh::grid(2.4, n, 1.1);
    let model = ClothModel::new(&mesh, &Material::cotton(), &[], BendingModel::Hinges).unwrap();
    let top = Collider::new(
        "tabletop",
        ColliderShape::Cylinder {
            radius: 0.9,
            half_height: 0.05,
        },
        Vec3::new(0.0, 0.85, 0.0),
        Vec3::zeros(),
    )
    .with_friction(
        std::env::var("MU")
            .map(|s| s.parse().unwrap())
            .unwrap_or(0.8),
    );
    let settings = SolverSettings {
        substeps,
        tolerance: tol,
        max_iterations: std::env::var("MAXIT")
            .map(|s| s.parse().unwrap())
            .unwrap_or(200),
        ..Default::default()
    };
    let mut world = World::new(Vec3::new(0.0, -9.81, 0.0), vec![top], settings);
    world.add_cloth("cloth", model);
    let t = Instant::now();
    let mut max_strain: f64 = 0.0;
    let mut iters = 0;
    for f in 0..100 {
        let s = match world.step_frame(0.04) {
            Ok(s) => s,
            Err(e) => {
                println!("{e}");
                break;
            }
        };
        if false {
            let c = &world.cloths[0];
            let (st, i) = metrics::max_edge_strain(&c.model, &c.state.positions);
            let (a, b) = (c.model.stretch.a[i] as usize, c.model.stretch.b[i] as usize);
            println!(
                "   worst {st:.3} {a} {:.3?} v {:.3?} | {b} {:.3?} v {:.3?}",
                c.state.positions[a].as_slice(),
                c.state.velocities[a].as_slice(),
                c.state.positions[b].as_slice(),
                c.state.velocities[b].as_slice()
            );
        }
        max_strain = max_strain.max(s.max_strain);
        iters += s.work.linear_iterations;
        if f % 10 == 9 || f < 30 {
            let c = &world.cloths[0];
            let sh = metrics::shadow_area(&c.model.triangles, &c.state.positions, 0.002);
            println!(
                "frame {:3} speed {:.3} strain {:.4} drape {:.1} low {:.3} it/sub {:.0}",
                f + 1,
                s.max_speed,
                s.max_strain,
                metrics::drape_coefficient(sh, 0.9, 2.4 * 2.4),
                metrics::lowest_height(&c.state.positions),
                s.work.linear_iterations as f64 / substeps as f64
            );
        }
    }
    {
        let c = &world.cloths[0];
        let s = &c.model.stretch;
        let x = &c.state.positions;
        let mut over = 0;
        for i in 0..s.len() {
            let st = (x[s.b[i] as usize] - x[s.a[i] as usize]).norm() / s.rest_length[i] - 1.0;
            if st > 0.02 {
                over += 1;
                if over < 6 {
                    println!(
                        "spring {}-{} strain {:.3} at {:?} / {:?}",
                        s.a[i], s.b[i], st, x[s.a[i] as usize], x[s.b[i] as usize]
                    );
                }
            }
        }
        println!("springs over 2%: {over} of {}", s.len());
    }
    println!(
        "wall {:.3} s, max strain {:.4}, iterations {}, pen {:.5}",
        t.elapsed().as_secs_f64(),
        max_strain,
        iters,
        metrics::penetration(&world.colliders[0], &world.cloths[0].state.positions)
    );
}
#[allow(dead_code)]
fn dummy() {}
