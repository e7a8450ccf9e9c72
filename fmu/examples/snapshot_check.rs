//! Checks whether Simulation::snapshot/restore is bit-exact (diagnostic for the lead).
use concrete_mps::{Scene, Simulation};

fn main() {
    let mut scene = Scene::load("channel-pour").unwrap();
    scene.particle_spacing = 0.03;
    let mut a = Simulation::from_scene(&scene).unwrap();
    a.advance_to(1.0).unwrap();
    let snap = a.snapshot();
    // restore immediately into the same simulation, then continue
    let mut b = Simulation::from_scene(&scene).unwrap();
    b.advance_to(1.0).unwrap();
    b.restore(&snap).unwrap();
    a.advance_to(2.0).unwrap();
    b.advance_to(2.0).unwrap();
    let (oa, ob) = (a.observables(), b.observables());
    println!(
        "continue:         {:.17} steps {}",
        oa.flow_distance_m, oa.steps
    );
    println!(
        "restore-in-place: {:.17} steps {}",
        ob.flow_distance_m, ob.steps
    );
    let mut c = Simulation::from_scene(&scene).unwrap();
    c.restore(&snap).unwrap();
    c.advance_to(2.0).unwrap();
    println!(
        "restore-fresh:    {:.17} steps {}",
        c.observables().flow_distance_m,
        c.observables().steps
    );
    // snapshot of a restored sim equals the snapshot
    let mut d = Simulation::from_scene(&scene).unwrap();
    d.restore(&snap).unwrap();
    println!("snapshot after restore identical: {}", d.snapshot() == snap);
    // one step after
    let mut e = Simulation::from_scene(&scene).unwrap();
    e.advance_to(1.0).unwrap();
    let mut f = Simulation::from_scene(&scene).unwrap();
    f.restore(&snap).unwrap();
    e.step().unwrap();
    f.step().unwrap();
    println!(
        "one step after: same snapshot {}",
        e.snapshot() == f.snapshot()
    );
}
