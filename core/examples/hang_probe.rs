use weft_core::*;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(20);
    let substeps: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(4);
    let mesh = mesh::grid(1.0, n, 1.0);
    let pins = vec![0u32, n as u32];
    let model = ClothModel::new(&mesh, &Material::cotton(), &pins, BendingModel::Hinges).unwrap();
    let settings = SolverSettings {
        substeps,
        ..Default::default()
    };
    let mut world = World::new(Vec3::new(0.0, -9.81, 0.0), vec![], settings);
    world.add_cloth("cloth", model);
    for f in 0..100 {
        let s = world.step_frame(0.04).unwrap();
        if f % 10 == 9 {
            println!(
                "frame {} speed {:.3} strain {:.4} it/sub {}",
                f + 1,
                s.max_speed,
                s.max_strain,
                s.work.linear_iterations / substeps
            );
        }
    }
}
