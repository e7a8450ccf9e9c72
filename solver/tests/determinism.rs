//! Snapshots restore bit for bit; results do not depend on the thread count.

use concrete_mps::{Scene, Simulation};

fn channel() -> Scene {
    let mut s = Scene::builtin("channel-pour").unwrap();
    s.particle_spacing = 0.02;
    s
}

#[test]
fn snapshot_restore_is_bit_exact() {
    let mut sim = Simulation::from_scene(&channel()).unwrap();
    sim.advance_to(0.5).unwrap();
    let snap = sim.snapshot();
    sim.advance_to(1.0).unwrap();
    let a = sim.fluid_particles();
    let oa = sim.observables();
    sim.restore(&snap).unwrap();
    assert_eq!(sim.time(), 0.5);
    sim.advance_to(1.0).unwrap();
    assert_eq!(sim.fluid_particles(), a);
    assert_eq!(sim.observables(), oa);
    // through bytes into a fresh simulation
    let bytes = snap.to_bytes();
    let mut fresh = Simulation::from_scene(&channel()).unwrap();
    fresh
        .restore(&concrete_mps::Snapshot::from_bytes(&bytes).unwrap())
        .unwrap();
    fresh.advance_to(1.0).unwrap();
    assert_eq!(fresh.fluid_particles(), a);
}

#[test]
fn snapshot_of_another_scene_is_refused() {
    let mut sim = Simulation::from_scene(&channel()).unwrap();
    let other = Simulation::from_scene(&Scene::builtin("lflow").unwrap()).unwrap();
    assert!(sim.restore(&other.snapshot()).is_err());
    assert!(concrete_mps::Snapshot::from_bytes(b"garbage").is_err());
    // snapshots of the formats before the energy budget (1) and before the
    // inlet's first block time (2): refused at their header
    for version in [b"CMPSNAP1", b"CMPSNAP2"] {
        let mut old = sim.snapshot().to_bytes();
        old[..8].copy_from_slice(version);
        let e = concrete_mps::Snapshot::from_bytes(&old).unwrap_err();
        assert!(e.to_string().contains("this version"), "{e}");
    }
    let mut junk = sim.snapshot().to_bytes();
    junk.truncate(40);
    assert!(sim
        .restore(&concrete_mps::Snapshot::from_bytes(&junk).unwrap())
        .is_err());
}

#[test]
fn one_and_two_threads_agree_bit_for_bit() {
    let run = |threads: usize| {
        let pool = concrete_mps::thread_pool(threads).unwrap();
        pool.install(|| {
            let mut s = Scene::builtin("dam-break").unwrap();
            s.particle_spacing = 0.0036; // ~3300 fluid + walls: parallel paths engage
            let mut sim = Simulation::from_scene(&s).unwrap();
            sim.advance_to(0.05).unwrap();
            sim.fluid_particles()
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn pour_volume_follows_the_rate() {
    let mut sim = Simulation::from_scene(&channel()).unwrap();
    sim.set_pour_rate(2e-3).unwrap();
    sim.advance_to(2.0).unwrap();
    let v = sim.observables().poured_volume_m3;
    assert!(
        (v - 4e-3).abs() < 0.01 * 4e-3,
        "poured {v} m3 for 2 s at 2e-3 m3/s"
    );
    let emitted = sim.observables().fluid_volume_m3;
    assert!(
        emitted <= v + 1e-12 && emitted > 0.9 * v,
        "particles {emitted} vs poured {v}"
    );
    sim.set_pour_rate(0.0).unwrap();
    let n = sim.observables().particle_count;
    sim.advance_to(2.5).unwrap();
    assert_eq!(
        sim.observables().particle_count,
        n,
        "no inflow after the rate is 0"
    );
}
