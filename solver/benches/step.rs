//! Criterion benches of one solver step (issue 7): `cargo bench -p concrete-mps --bench step`.
//!
//! Cases (scenes built by the library, as `concrete-mps bench` and
//! `examples/profile_step.rs` build them):
//! - `step/lflow`: the built-in `lflow` scene advanced to t = 0.5 s (the gate opens at
//!   t = 0, so the column is collapsing into the trough);
//! - `step/dam_break/N`: `cli::bench::sized_dam_break(N)` (fluid + wall + dummy near
//!   N) after the bench command's 5 warm-up steps (the first PPE solves from zero
//!   pressure are slow).
//!
//! Every iteration measures the same step: the state is saved once
//! (`Simulation::snapshot`) and restored before each timed `Simulation::step`
//! (`Simulation` is not `Clone`). The restore, which also rebuilds the neighbour
//! lists and shear rates, runs outside the timed region. The timed step builds
//! its own neighbour list, as every step did before lists were kept over steps
//! (`Solver::prepare_neighbors`; `Simulation::rebuild_neighbors_next_step`), so
//! the figure is the cost of a step that cannot keep its list; a slow flow that
//! keeps it costs less per step (`concrete-mps bench` runs consecutive steps). The throughput is
//! particles (fluid + wall + dummy) per step, so criterion's "elem/s" is the
//! particle-steps per second of `concrete-mps bench`.
//!
//! `phase/...`: the neighbour search and the PPE (assembly + solve) of the same
//! steps, timed by the solver's own clock (`Simulation::phase_times`); the
//! library has no public entry point that runs one phase alone. Criterion sizes
//! its runs from the reported (phase) times, so a phase bench takes about
//! step time / phase time longer than its measurement time.
//!
//! Threads: `CONCRETE_MPS_BENCH_THREADS` (default 1), one rayon pool
//! (`concrete_mps::thread_pool`) around every timed loop.

use std::hint::black_box;
use std::time::{Duration, Instant};

use concrete_mps::cli::bench::sized_dam_break;
use concrete_mps::solver::PhaseTimes;
use concrete_mps::{Scene, Simulation, Snapshot};
use criterion::{Criterion, SamplingMode, Throughput};

/// Simulated time of the `lflow` state that is benched (s).
const LFLOW_TIME_S: f64 = 0.5;
/// Untimed steps of a sized dam break before its state is saved (as `concrete-mps bench`).
const DAM_BREAK_WARMUP: usize = 5;

struct Case {
    name: String,
    sim: Simulation,
    snap: Snapshot,
    particles: usize,
}

impl Case {
    fn new(name: String, sim: Simulation) -> Case {
        let snap = sim.snapshot();
        let particles = sim.observables().particle_count + sim.wall_particle_count();
        Case {
            name,
            sim,
            snap,
            particles,
        }
    }

    /// Run `iters` steps, each from the saved state; return the sum of `timed` over them.
    fn run(&mut self, iters: u64, timed: impl Fn(Duration, &PhaseTimes) -> Duration) -> Duration {
        let mut total = Duration::ZERO;
        for _ in 0..iters {
            self.sim
                .restore(&self.snap)
                .expect("restore the saved state");
            // the timed step builds its neighbour list (module doc)
            self.sim.rebuild_neighbors_next_step();
            let t0 = Instant::now();
            self.sim.step().expect("step");
            let wall = t0.elapsed();
            total += timed(wall, &self.sim.phase_times());
            black_box(self.sim.time());
        }
        total
    }

    /// One step from the saved state, described on stderr (what the figures refer to).
    fn describe(&mut self) {
        self.sim
            .restore(&self.snap)
            .expect("restore the saved state");
        self.sim.rebuild_neighbors_next_step();
        let t = self.sim.time();
        self.sim.step().expect("step");
        let o = self.sim.observables();
        let p = self.sim.phase_times();
        eprintln!(
            "{}: {} particles ({} fluid), t = {:.4} s, dt = {:.3e} s, PPE it. {}, visc. it. {}; \
             phases ms: neighbours {:.3} viscosity {:.3} PPE {:.3} rest {:.3}",
            self.name,
            self.particles,
            o.particle_count,
            t,
            o.dt_s,
            o.ppe_iterations,
            o.viscosity_iterations,
            p.neighbors * 1e3,
            p.viscosity * 1e3,
            p.ppe_assembly_and_solve * 1e3,
            p.rest * 1e3,
        );
    }
}

fn lflow() -> Case {
    let scene = Scene::builtin("lflow").expect("built-in scene lflow");
    let mut sim = Simulation::from_scene(&scene).expect("lflow builds");
    sim.advance_to(LFLOW_TIME_S).expect("lflow advances");
    Case::new("lflow".into(), sim)
}

fn dam_break(target: usize) -> Case {
    let (_, mut sim) = sized_dam_break(target).expect("sized dam break");
    for _ in 0..DAM_BREAK_WARMUP {
        sim.step().expect("warm-up step");
    }
    Case::new(format!("dam_break/{target}"), sim)
}

fn threads() -> usize {
    std::env::var("CONCRETE_MPS_BENCH_THREADS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
}

fn step_benches(c: &mut Criterion) {
    let pool = concrete_mps::thread_pool(threads()).expect("thread pool");
    let mut cases = pool.install(|| vec![lflow(), dam_break(1_000), dam_break(10_000)]);
    eprintln!("threads: {}", pool.current_num_threads());
    for case in &mut cases {
        pool.install(|| case.describe());
    }

    let mut g = c.benchmark_group("step");
    g.sampling_mode(SamplingMode::Flat).sample_size(20);
    for case in &mut cases {
        let big = case.particles > 5_000;
        g.warm_up_time(Duration::from_secs(2))
            .measurement_time(Duration::from_secs(if big { 10 } else { 5 }))
            .throughput(Throughput::Elements(case.particles as u64));
        let name = case.name.clone();
        g.bench_function(name, |b| {
            b.iter_custom(|iters| pool.install(|| case.run(iters, |wall, _| wall)))
        });
    }
    g.finish();

    // Phases: lflow and the 1e4 dam break only (the neighbour phase is a small
    // share of the step, so its runs are long; see the module note).
    let mut g = c.benchmark_group("phase");
    g.sampling_mode(SamplingMode::Flat)
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500));
    for case in cases.iter_mut().filter(|c| c.name != "dam_break/1000") {
        g.throughput(Throughput::Elements(case.particles as u64));
        g.measurement_time(Duration::from_secs(2));
        g.bench_function(format!("neighbours/{}", case.name), |b| {
            b.iter_custom(|iters| {
                pool.install(|| case.run(iters, |_, p| Duration::from_secs_f64(p.neighbors)))
            })
        });
        g.measurement_time(Duration::from_secs(3));
        g.bench_function(format!("ppe/{}", case.name), |b| {
            b.iter_custom(|iters| {
                pool.install(|| {
                    case.run(iters, |_, p| {
                        Duration::from_secs_f64(p.ppe_assembly_and_solve)
                    })
                })
            })
        });
    }
    g.finish();
}

criterion::criterion_group!(benches, step_benches);
criterion::criterion_main!(benches);
