//! `concrete-mps bench`: time per step and particle-steps per second from about 1e3
//! to 1e5 particles (2D dam break, threads 1 and 2), the share of each phase, PPE
//! iterations, memory per particle, and the real-time factor of `lflow` and
//! `channel-pour` (issue 7, measurement half).
//!
//! Counting: a "particle" here is every particle the solver carries, fluid plus
//! wall plus dummy (`observables().particle_count + wall_particle_count()`), both
//! for the size of a case and for particle-steps per second.
//!
//! Memory: the resident set (VmRSS of /proc/self/status) is read just before a
//! simulation is built and again after its warm-up steps (so the matrices and
//! neighbour lists are allocated); the difference divided by the particle count is
//! the figure. Sizes are built from the largest down, so the largest case is
//! measured on a heap that has not yet been grown by another case.
//!
//! Timing: every case is built and warmed up first; then `--rounds` rounds
//! each time `--steps` steps of every case in turn, and a case reports its
//! median round. This host's speed drifts by 20-30 % within minutes; timed
//! once each in size order, the sizes timed last took the drift, and the same
//! binary read the time-per-step exponent anywhere from 1.08 to 1.21 within
//! half an hour (docs/BENCH.md, twentieth session).

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{json, Map, Value};

use crate::{Scene, Simulation};

#[derive(Args, Debug, Clone)]
pub struct BenchArgs {
    /// Write every figure to this JSON file
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// Write the tables as Markdown to this file (e.g. docs/BENCH.md)
    #[arg(long, value_name = "FILE")]
    pub markdown: Option<PathBuf>,
    /// Only the two smallest sizes and short real-time runs (a smoke test)
    #[arg(long)]
    pub quick: bool,
    /// Measured steps per case (after the warm-up)
    #[arg(long, default_value_t = 30)]
    pub steps: usize,
    /// Warm-up steps per case (not timed; the first PPE solves from zero pressure are slow)
    #[arg(long, default_value_t = 5)]
    pub warmup: usize,
    /// Comma-separated thread counts
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    pub threads: Vec<usize>,
    /// Comma-separated target particle counts (fluid + wall), overriding the default sizes
    #[arg(long, value_delimiter = ',')]
    pub sizes: Vec<usize>,
    /// Simulated seconds of `lflow` (it also ends at its stop rule)
    #[arg(long, default_value_t = 10.0)]
    pub lflow_time: f64,
    /// Simulated seconds of `channel-pour`
    #[arg(long, default_value_t = 5.0)]
    pub channel_time: f64,
    /// Skip the real-time-factor runs
    #[arg(long)]
    pub no_realtime: bool,
    /// No progress bar and no tables on stdout
    #[arg(long)]
    pub quiet: bool,
    /// Rounds of the scaling cases: each round times `--steps` steps of every
    /// case in turn, and each case reports its median round (this host's speed
    /// drifts by 20-30 % within minutes)
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Rounds of the paired speed-up measurement at the largest size (0: off):
    /// two copies of the case, one per thread count, stepped in lockstep
    #[arg(long, default_value_t = 6)]
    pub paired_rounds: usize,
    /// Steps per copy and round of the paired measurement
    #[arg(long, default_value_t = 5)]
    pub paired_steps: usize,
}

/// The default sizes (fluid + wall particles).
pub const SIZES: [usize; 5] = [1_000, 3_000, 10_000, 30_000, 100_000];

/// Everything one bench run needs, independent of the command line (used by tests).
#[derive(Debug, Clone)]
pub struct BenchConfig {
    pub sizes: Vec<usize>,
    pub threads: Vec<usize>,
    pub warmup: usize,
    pub steps: usize,
    /// Rounds of the scaling cases (at least 1 is run,
    /// `BenchConfig::scaling_rounds`; each case reports its median round).
    pub rounds: usize,
    /// (scene, simulated seconds) for the real-time factor
    pub realtime: Vec<(String, f64)>,
    pub progress: bool,
    /// Rounds and steps per round of [`paired_speedup`] (0 rounds: not run).
    pub paired_rounds: usize,
    pub paired_steps: usize,
}

impl BenchConfig {
    /// The rounds of the scaling cases that are run: `rounds`, at least 1.
    fn scaling_rounds(&self) -> usize {
        self.rounds.max(1)
    }

    pub fn from_args(a: &BenchArgs) -> BenchConfig {
        let sizes = if !a.sizes.is_empty() {
            a.sizes.clone()
        } else if a.quick {
            SIZES[..2].to_vec()
        } else {
            SIZES.to_vec()
        };
        let (lt, ct) = if a.quick {
            (a.lflow_time.min(0.2), a.channel_time.min(0.2))
        } else {
            (a.lflow_time, a.channel_time)
        };
        let realtime = if a.no_realtime {
            Vec::new()
        } else {
            vec![("lflow".to_string(), lt), ("channel-pour".to_string(), ct)]
        };
        BenchConfig {
            sizes,
            threads: a.threads.clone(),
            warmup: a.warmup,
            steps: if a.quick { a.steps.min(10) } else { a.steps },
            rounds: if a.quick { a.rounds.min(1) } else { a.rounds },
            realtime,
            progress: !a.quiet,
            paired_rounds: if a.quick {
                a.paired_rounds.min(2)
            } else {
                a.paired_rounds
            },
            paired_steps: if a.quick {
                a.paired_steps.min(2)
            } else {
                a.paired_steps
            },
        }
    }
}

/// 1-, 5- and 15-minute load averages (from /proc/loadavg; zeros where unreadable).
pub fn loadavg() -> [f64; 3] {
    let s = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let mut v = s.split_whitespace().map(|x| x.parse().unwrap_or(0.0));
    [
        v.next().unwrap_or(0.0),
        v.next().unwrap_or(0.0),
        v.next().unwrap_or(0.0),
    ]
}

/// A field of /proc/self/status in bytes (VmRSS, VmHWM); None off Linux.
pub fn proc_status_bytes(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// CPU time (user + system, all threads) of this process in seconds, from
/// /proc/self/stat (clock ticks taken as 100 per second, as on Linux); None elsewhere.
pub fn process_cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    let rest = &s[s.rfind(')')? + 1..];
    let v: Vec<&str> = rest.split_whitespace().collect();
    let ut: f64 = v.get(11)?.parse().ok()?;
    let st: f64 = v.get(12)?.parse().ok()?;
    Some((ut + st) / 100.0)
}

fn total_particles(sim: &Simulation) -> usize {
    sim.observables().particle_count + sim.wall_particle_count()
}

/// The dam-break scene with its spacing scaled so that fluid + wall particles come
/// near `target` (the wall count grows like 1/l, the fluid like 1/l^2: a few tries).
pub fn sized_dam_break(target: usize) -> Result<(Scene, Simulation), String> {
    let base = Scene::builtin("dam-break").ok_or("no built-in scene `dam-break`")?;
    let area: f64 = base
        .fluid
        .iter()
        .map(|b| (b.max[0] - b.min[0]) * (b.max[1] - b.min[1]))
        .sum();
    let mut l = (area / target as f64).sqrt();
    let mut best: Option<(Scene, Simulation, f64)> = None;
    for _ in 0..4 {
        let mut scene = base.clone();
        scene.particle_spacing = l;
        scene.validate().map_err(|e| e.to_string())?;
        let sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
        let n = total_particles(&sim) as f64;
        let miss = (n / target as f64).ln().abs();
        let done = miss < 0.03;
        l *= (n / target as f64).sqrt();
        if best.as_ref().is_none_or(|b| miss < b.2) {
            best = Some((scene, sim, miss));
        }
        if done {
            break;
        }
    }
    let (scene, sim, _) = best.ok_or("no dam-break case built")?;
    Ok((scene, sim))
}

fn bar(progress: bool, len: u64) -> ProgressBar {
    if !progress {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(len);
    b.set_style(
        ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    b
}

/// One scaling case (a sized dam break on its own thread pool), built and
/// warmed up, then timed in rounds ([`ScalingCase::time_round`]) that
/// [`bench_report`] interleaves with the other cases'.
struct ScalingCase {
    target: usize,
    threads: usize,
    pool: rayon::ThreadPool,
    scene: Scene,
    sim: Simulation,
    fluid: usize,
    wall: usize,
    build_s: f64,
    /// VmRSS growth over building and warming up / particles.
    mem: Value,
    /// The state after the warm-up: every round starts from it, so the
    /// rounds time the same steps (a dam break's steps grow dearer as it
    /// speeds up).
    start: crate::Snapshot,
    rounds: Vec<Round>,
}

/// One round of `steps` timed steps of a case.
struct Round {
    wall_s: f64,
    cpu_s: Option<f64>,
    /// neighbours, viscosity, PPE assembly and solve, rest (s)
    phases: [f64; 4],
    ppe: usize,
    visc: usize,
    particle_steps: f64,
    simulated_s: f64,
    loadavg_before: [f64; 3],
    loadavg_after: [f64; 3],
}

impl ScalingCase {
    /// Build the case and take its warm-up steps.
    fn start(
        target: usize,
        threads: usize,
        c: &BenchConfig,
        pb: &ProgressBar,
    ) -> Result<Self, String> {
        let pool = crate::par::pool(threads)?;
        // built on the pool's thread, as it is stepped: one malloc arena
        // holds the case, so the memory figure is the case's alone
        let (scene, sim, build_s, mem) = pool.install(|| -> Result<_, String> {
            let rss0 = proc_status_bytes("VmRSS");
            let t_build = Instant::now();
            let (scene, mut sim) = sized_dam_break(target)?;
            let build_s = t_build.elapsed().as_secs_f64();
            let n = total_particles(&sim);
            pb.set_message(format!("dam break N = {n}, {threads} thread(s): warm-up"));
            for _ in 0..c.warmup {
                sim.step().map_err(|e| e.to_string())?;
            }
            let mem = match (rss0, proc_status_bytes("VmRSS")) {
                (Some(a), Some(b)) => json!(b.saturating_sub(a) as f64 / n as f64),
                _ => Value::Null,
            };
            Ok((scene, sim, build_s, mem))
        })?;
        let start = sim.snapshot();
        let fluid = sim.observables().particle_count;
        let wall = sim.wall_particle_count();
        Ok(ScalingCase {
            target,
            threads,
            pool,
            scene,
            sim,
            fluid,
            wall,
            build_s,
            mem,
            start,
            rounds: Vec::new(),
        })
    }

    /// Time `steps` steps from the state after the warm-up as one more round.
    fn time_round(&mut self, steps: usize, pb: &ProgressBar) -> Result<(), String> {
        let n = self.fluid + self.wall;
        pb.set_message(format!(
            "dam break N = {n}, {} thread(s), round {}",
            self.threads,
            self.rounds.len() + 1
        ));
        let sim = &mut self.sim;
        let start = &self.start;
        self.pool
            .install(|| sim.restore(start))
            .map_err(|e| e.to_string())?;
        let loadavg_before = loadavg();
        let t_sim0 = sim.time();
        let (mut phases, mut ppe, mut visc, mut particle_steps) = ([0.0f64; 4], 0, 0, 0.0);
        let cpu0 = process_cpu_s();
        let t0 = Instant::now();
        self.pool.install(|| -> Result<(), String> {
            for _ in 0..steps {
                let n_now = total_particles(sim) as f64;
                sim.step().map_err(|e| e.to_string())?;
                particle_steps += n_now;
                let p = sim.phase_times();
                phases[0] += p.neighbors;
                phases[1] += p.viscosity;
                phases[2] += p.ppe_assembly_and_solve;
                phases[3] += p.rest;
                let o = sim.observables();
                ppe += o.ppe_iterations;
                visc += o.viscosity_iterations;
                pb.inc(1);
            }
            Ok(())
        })?;
        let wall_s = t0.elapsed().as_secs_f64();
        let cpu_s = match (cpu0, process_cpu_s()) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        };
        self.rounds.push(Round {
            wall_s,
            cpu_s,
            phases,
            ppe,
            visc,
            particle_steps,
            simulated_s: sim.time() - t_sim0,
            loadavg_before,
            loadavg_after: loadavg(),
        });
        Ok(())
    }

    /// The case's figures: those of its median round (by wall time; the
    /// upper middle one for an even count), with every round's time per step.
    fn report(&self, c: &BenchConfig) -> Value {
        let steps = c.steps.max(1) as f64;
        let mut order: Vec<usize> = (0..self.rounds.len()).collect();
        order.sort_by(|&a, &b| self.rounds[a].wall_s.total_cmp(&self.rounds[b].wall_s));
        let Some(r) = order.get(order.len() / 2).map(|&k| &self.rounds[k]) else {
            return json!({"target_particles": self.target, "threads": self.threads, "error": "no round timed"});
        };
        let n = self.fluid + self.wall;
        let ph = r.phases;
        let phase_sum: f64 = ph.iter().sum();
        let share = |x: f64| if phase_sum > 0.0 { x / phase_sum } else { 0.0 };
        let per_round: Vec<f64> = self.rounds.iter().map(|r| r.wall_s / steps).collect();
        json!({
            "target_particles": self.target,
            "spacing_m": self.scene.particle_spacing,
            "fluid_particles": self.fluid,
            "wall_particles": self.wall,
            "particles": n,
            "threads": self.threads,
            "warmup_steps": c.warmup,
            "steps": c.steps,
            "rounds": self.rounds.len(),
            "round_time_per_step_s": per_round,
            "build_s": self.build_s,
            "wall_s": r.wall_s,
            "time_per_step_s": r.wall_s / steps,
            "cpu_s": r.cpu_s,
            "cpu_per_step_s": r.cpu_s.map(|x| x / steps),
            "particle_steps_per_s": r.particle_steps / r.wall_s,
            "particle_steps_per_s_per_thread": r.particle_steps / r.wall_s / self.threads as f64,
            "simulated_s": r.simulated_s,
            "dt_s": self.sim.observables().dt_s,
            "ppe_iterations_per_step": r.ppe as f64 / steps,
            "viscosity_iterations_per_step": r.visc as f64 / steps,
            "phase_s": {
                "neighbors": ph[0],
                "viscosity": ph[1],
                "ppe_assembly_and_solve": ph[2],
                "rest": ph[3],
            },
            "phase_share": {
                "neighbors": share(ph[0]),
                "viscosity": share(ph[1]),
                "ppe_assembly_and_solve": share(ph[2]),
                "rest": share(ph[3]),
            },
            "phase_sum_over_wall": phase_sum / r.wall_s,
            "rss_growth_bytes_per_particle": self.mem,
            "vm_hwm_bytes": proc_status_bytes("VmHWM"),
            "loadavg_before": r.loadavg_before,
            "loadavg_after": r.loadavg_after,
        })
    }
}

/// Every scaling case: built largest first (so the largest is measured on a
/// heap no other case grew), then `c.rounds` rounds in which each case in
/// turn times `c.steps` steps, so a drift of the host over the run falls on
/// every size alike instead of on the sizes timed last; each case reports
/// its median round.
fn scaling_cases(sizes: &[usize], c: &BenchConfig, pb: &ProgressBar) -> Vec<Value> {
    let mut live: Vec<Result<ScalingCase, Value>> = Vec::new();
    for &s in sizes {
        for &t in &c.threads {
            live.push(
                ScalingCase::start(s, t, c, pb)
                    .map_err(|e| json!({"target_particles": s, "threads": t, "error": e})),
            );
        }
    }
    for _ in 0..c.scaling_rounds() {
        for case in &mut live {
            if let Ok(k) = case {
                if let Err(e) = k.time_round(c.steps, pb) {
                    *case = Err(
                        json!({"target_particles": k.target, "threads": k.threads, "error": e}),
                    );
                }
            }
        }
    }
    live.into_iter()
        .map(|case| match case {
            Ok(k) => k.report(c),
            Err(v) => v,
        })
        .collect()
}

/// Block of `steps` steps of `sim` on `pool`: (wall s, process CPU s).
fn timed_block(
    pool: &rayon::ThreadPool,
    sim: &mut Simulation,
    steps: usize,
) -> Result<(f64, Option<f64>), String> {
    let cpu0 = process_cpu_s();
    let t0 = Instant::now();
    pool.install(|| -> Result<(), String> {
        for _ in 0..steps {
            sim.step().map_err(|e| e.to_string())?;
        }
        Ok(())
    })?;
    let wall = t0.elapsed().as_secs_f64();
    let cpu = match (cpu0, process_cpu_s()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    Ok((wall, cpu))
}

/// Median of a non-empty list (the mean of the middle two for an even length).
fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        f64::NAN
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// The speed-up of `threads` threads over one at `target` particles, measured
/// so that this host's drift (20-30 % within minutes) cancels: two copies of
/// the case, A on one thread and B on `threads`, are built and warmed up
/// alike and then stepped in lockstep, `c.paired_steps` steps each per round,
/// A first in even rounds and B first in odd ones (ABBA), so each round's
/// ratio compares the same steps moments apart. The solver's parallel loops
/// and sums work in fixed chunks, so both copies compute the same states
/// (`same_trajectory` checks it at the end: time, kinetic energy and flow
/// distance bit for bit); the ratio is one of equal work. CPU over wall of the
/// B blocks shows whether both cores were there.
pub fn paired_speedup(target: usize, threads: usize, c: &BenchConfig, pb: &ProgressBar) -> Value {
    let run = || -> Result<Value, String> {
        let one = crate::par::pool(1)?;
        let many = crate::par::pool(threads)?;
        let mut a = one.install(|| sized_dam_break(target))?.1;
        let mut b = many.install(|| sized_dam_break(target))?.1;
        let n = total_particles(&a);
        pb.set_message(format!("paired speed-up at N = {n}: warm-up"));
        timed_block(&one, &mut a, c.warmup)?;
        timed_block(&many, &mut b, c.warmup)?;
        pb.set_message(format!(
            "paired speed-up at N = {n}, 1 / {threads} thread(s)"
        ));
        let mut rounds = Vec::new();
        let mut ratios = Vec::new();
        for r in 0..c.paired_rounds {
            let (wa, ca, wb, cb) = if r % 2 == 0 {
                let (wa, ca) = timed_block(&one, &mut a, c.paired_steps)?;
                let (wb, cb) = timed_block(&many, &mut b, c.paired_steps)?;
                (wa, ca, wb, cb)
            } else {
                let (wb, cb) = timed_block(&many, &mut b, c.paired_steps)?;
                let (wa, ca) = timed_block(&one, &mut a, c.paired_steps)?;
                (wa, ca, wb, cb)
            };
            ratios.push(wa / wb);
            rounds.push(json!({
                "first": if r % 2 == 0 { 1 } else { threads },
                "wall_1_s": wa,
                "wall_n_s": wb,
                "cpu_1_s": ca,
                "cpu_n_s": cb,
                "cpu_over_wall_n": cb.map(|x| x / wb),
                "speedup": wa / wb,
            }));
            pb.inc(1);
        }
        let (oa, ob) = (a.observables(), b.observables());
        let same = oa.time_s.to_bits() == ob.time_s.to_bits()
            && oa.kinetic_energy_j.to_bits() == ob.kinetic_energy_j.to_bits()
            && oa.flow_distance_m.to_bits() == ob.flow_distance_m.to_bits();
        let (lo, hi) = ratios
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &x| {
                (l.min(x), h.max(x))
            });
        Ok(json!({
            "particles": n,
            "threads": threads,
            "warmup_steps": c.warmup,
            "steps_per_round": c.paired_steps,
            "rounds": rounds,
            "speedup_median": median(&ratios),
            "speedup_min": lo,
            "speedup_max": hi,
            "same_trajectory": same,
            "simulated_s": oa.time_s,
        }))
    };
    match run() {
        Ok(v) => v,
        Err(e) => json!({"target_particles": target, "threads": threads, "error": e}),
    }
}

/// One real-time-factor run: a built-in scene to `sim_time` or its stop rule.
fn realtime_case(name: &str, sim_time: f64, threads: usize, pb: &ProgressBar) -> Value {
    let run = || -> Result<Value, String> {
        let mut scene = Scene::load(name).map_err(|e| e.to_string())?;
        let end = sim_time.min(scene.time.end_time);
        scene.time.end_time = end;
        let load_before = loadavg();
        let t_build = Instant::now();
        let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
        let build_s = t_build.elapsed().as_secs_f64();
        pb.set_message(format!("{name} to {end} s, {threads} thread(s)"));
        let cpu0 = process_cpu_s();
        let t0 = Instant::now();
        let mut particle_steps = 0.0;
        let mut steps = 0u64;
        let mut max_n = 0usize;
        while sim.time() < end - 1e-12 {
            let n = total_particles(&sim);
            max_n = max_n.max(n);
            sim.step().map_err(|e| e.to_string())?;
            particle_steps += n as f64;
            steps += 1;
            if scene.time.stop_rule && sim.observables().stopped {
                break;
            }
        }
        let wall_s = t0.elapsed().as_secs_f64();
        let cpu_s = match (cpu0, process_cpu_s()) {
            (Some(a), Some(b)) => Some(b - a),
            _ => None,
        };
        let o = sim.observables();
        pb.inc(1);
        Ok(json!({
            "scene": name,
            "threads": threads,
            "requested_s": end,
            "simulated_s": o.time_s,
            "stopped_by_rule": o.stopped,
            "stop_time_s": o.stop_time_s,
            "build_s": build_s,
            "wall_s": wall_s,
            "wall_with_build_s": wall_s + build_s,
            "cpu_s": cpu_s,
            "realtime_factor": o.time_s / wall_s,
            "steps": steps,
            "fluid_particles_end": o.particle_count,
            "wall_particles": sim.wall_particle_count(),
            "max_particles": max_n,
            "particle_steps_per_s": particle_steps / wall_s,
            "flow_distance_m": o.flow_distance_m,
            "loadavg_before": load_before,
            "loadavg_after": loadavg(),
        }))
    };
    match crate::par::pool(threads).and_then(|p| p.install(run)) {
        Ok(v) => v,
        Err(e) => json!({"scene": name, "threads": threads, "error": e}),
    }
}

fn f(v: &Value, k: &str) -> f64 {
    v.get(k).and_then(Value::as_f64).unwrap_or(f64::NAN)
}

/// Run the whole benchmark; the JSON report.
pub fn bench_report(c: &BenchConfig) -> Result<Value, String> {
    if c.sizes.is_empty() || c.threads.is_empty() {
        return Err("bench needs at least one size and one thread count".into());
    }
    if c.threads.contains(&0) {
        return Err("--threads: a thread count must be >= 1".into());
    }
    let started = Instant::now();
    let load_start = loadavg();
    let mut sizes = c.sizes.clone();
    sizes.sort_unstable_by(|a, b| b.cmp(a));
    let tmax = *c.threads.iter().max().unwrap_or(&1);
    let paired = c.paired_rounds > 0 && c.paired_steps > 0 && tmax > 1 && c.threads.contains(&1);
    let work = (sizes.len() * c.threads.len() * c.steps * c.scaling_rounds()
        + c.realtime.len() * c.threads.len()
        + if paired { c.paired_rounds } else { 0 }) as u64;
    let pb = bar(c.progress, work);

    let mut cases = scaling_cases(&sizes, c, &pb);
    cases.sort_by_key(|v| {
        (
            v.get("particles").and_then(Value::as_u64).unwrap_or(0),
            v.get("threads").and_then(Value::as_u64).unwrap_or(0),
        )
    });
    let mut realtime = Vec::new();
    for (name, t) in &c.realtime {
        for &th in &c.threads {
            realtime.push(realtime_case(name, *t, th, &pb));
        }
    }
    // after the scaling cases, so the memory figure is taken on a fresh heap
    let pair = paired.then(|| paired_speedup(sizes[0], tmax, c, &pb));
    pb.finish_and_clear();

    for v in cases.iter().chain(realtime.iter()).chain(pair.iter()) {
        if let Some(e) = v.get("error") {
            return Err(format!("bench case {v}: {e}"));
        }
    }

    // particle_steps_per_s per particle count and thread count
    let mut psps = Map::new();
    for v in &cases {
        let n = v["particles"].to_string();
        let t = v["threads"].to_string();
        let e = psps.entry(n).or_insert_with(|| Value::Object(Map::new()));
        if let Value::Object(m) = e {
            m.insert(t, json!(f(v, "particle_steps_per_s")));
        }
    }
    // fitted exponent of time per step against N, per thread count
    let mut exponent = Map::new();
    for &t in &c.threads {
        let xy: Vec<(f64, f64)> = cases
            .iter()
            .filter(|v| v["threads"].as_u64() == Some(t as u64))
            .map(|v| (f(v, "particles"), f(v, "time_per_step_s")))
            .collect();
        exponent.insert(t.to_string(), json!(crate::validate::observed_order(&xy)));
    }
    // speed-up of the largest thread count over 1 at the largest N
    let largest = cases
        .iter()
        .filter_map(|v| v["particles"].as_u64())
        .max()
        .unwrap_or(0);
    let at = |t: usize| {
        cases
            .iter()
            .find(|v| {
                v["particles"].as_u64() == Some(largest) && v["threads"].as_u64() == Some(t as u64)
            })
            .map(|v| f(v, "time_per_step_s"))
    };
    let speedup = match (at(1), at(tmax)) {
        (Some(a), Some(b)) if tmax > 1 => Some(a / b),
        _ => None,
    };
    // memory: the largest case at the first thread count (measured on the fresh heap)
    let mem_case = cases.iter().find(|v| {
        v["particles"].as_u64() == Some(largest)
            && v["threads"].as_u64() == Some(c.threads[0] as u64)
    });
    let mem_per_particle = mem_case.and_then(|v| v["rss_growth_bytes_per_particle"].as_f64());
    // PPS per core at the size nearest 1e4
    let near_1e4 = cases
        .iter()
        .filter(|v| v["threads"].as_u64() == Some(1))
        .min_by(|a, b| {
            let da = (f(a, "particles") / 1e4).ln().abs();
            let db = (f(b, "particles") / 1e4).ln().abs();
            da.total_cmp(&db)
        })
        .map(|v| (f(v, "particles"), f(v, "particle_steps_per_s")));
    let lflow = realtime
        .iter()
        .filter(|v| v["scene"] == "lflow")
        .map(|v| f(v, "wall_s"))
        .fold(f64::NAN, f64::min);

    let cpus = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    Ok(json!({
        "tool": "concrete-mps bench",
        "version": env!("CARGO_PKG_VERSION"),
        "unix_time_s": std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
        "cpus": cpus,
        "cpu_model": super::validate::cpu_model(),
        "loadavg_start": load_start,
        "loadavg_end": loadavg(),
        "total_wall_s": started.elapsed().as_secs_f64(),
        "counting": "particles = fluid + wall + dummy particles; particle-steps per second = sum over the timed steps of that count / wall time of those steps",
        "cpu_note": "cpu_s = user + system time of the whole process (all threads) from /proc/self/stat, 10 ms ticks; with other jobs on the machine it shows the work, wall time shows what the user waits",
        "memory_method": "VmRSS from /proc/self/status before building the case and after its warm-up steps; growth / particles. Sizes run largest first so the largest case starts on a heap no other case grew",
        "phases_note": "phase_times() splits a step into neighbours, viscosity, PPE assembly + solve (one figure: the API does not split assembly from solve) and the rest",
        "scene": "dam-break (Martin & Moyce water column) with particle_spacing scaled",
        "warmup_steps": c.warmup,
        "steps": c.steps,
        "rounds": c.scaling_rounds(),
        "rounds_note": "each round times `steps` steps of every scaling case in turn (largest first); each case reports its median round by wall time, and round_time_per_step_s lists every round",
        "scaling": cases,
        "particle_steps_per_s": psps,
        "time_per_step_exponent": exponent,
        "largest_particles": largest,
        "speedup_at_largest": speedup,
        "speedup_threads": tmax,
        "speedup_paired": pair,
        "memory_bytes_per_particle": mem_per_particle,
        "realtime": realtime,
        "targets": {
            "lflow_wall_s_under_0_5": lflow,
            "particle_steps_per_s_per_core_near_1e4_at_least_1e6": near_1e4.map(|x| json!({"particles": x.0, "value": x.1})),
            "time_per_step_exponent_at_most_1_15": exponent.get("1").cloned(),
            "speedup_2_threads_at_1e5_at_least_1_7": speedup,
            "speedup_2_threads_at_1e5_paired_median": pair.as_ref().map(|p| p["speedup_median"].clone()),
            "memory_bytes_per_particle_under_1024": mem_per_particle,
        },
    }))
}

fn fmt_load(v: &Value) -> String {
    let a = v["loadavg_before"][0].as_f64().unwrap_or(f64::NAN);
    let b = v["loadavg_after"][0].as_f64().unwrap_or(f64::NAN);
    format!("{a:.2} → {b:.2}")
}

/// The tables of a report as Markdown.
pub fn markdown(r: &Value) -> String {
    let mut s = String::new();
    s.push_str("### Scaling: 2D dam break, spacing scaled\n\n");
    s.push_str(&format!(
        "Machine: {}, {} cores available. {} warm-up steps (untimed), then {} rounds of {} timed steps per case, the cases taking turns in each round; each row is the case's median round. Particles = fluid + wall + dummy.\n\n",
        r["cpu_model"].as_str().unwrap_or("unknown CPU"),
        r["cpus"],
        r["warmup_steps"],
        r["rounds"],
        r["steps"]
    ));
    s.push_str("| particles (fluid + wall) | threads | time/step (ms) | CPU/step (ms) | particle-steps/s | per thread | PPE it./step | visc. it./step | neighbours | viscosity | PPE asm+solve | rest | load 1 min |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    if let Some(cases) = r["scaling"].as_array() {
        for v in cases {
            let sh = &v["phase_share"];
            let pc = |k: &str| 100.0 * sh[k].as_f64().unwrap_or(f64::NAN);
            s.push_str(&format!(
                "| {} ({} + {}) | {} | {:.2} | {:.2} | {:.3e} | {:.3e} | {:.1} | {:.1} | {:.0} % | {:.0} % | {:.0} % | {:.0} % | {} |\n",
                v["particles"],
                v["fluid_particles"],
                v["wall_particles"],
                v["threads"],
                1e3 * f(v, "time_per_step_s"),
                1e3 * f(v, "cpu_per_step_s"),
                f(v, "particle_steps_per_s"),
                f(v, "particle_steps_per_s_per_thread"),
                f(v, "ppe_iterations_per_step"),
                f(v, "viscosity_iterations_per_step"),
                pc("neighbors"),
                pc("viscosity"),
                pc("ppe_assembly_and_solve"),
                pc("rest"),
                fmt_load(v),
            ));
        }
    }
    s.push('\n');
    if let Some(m) = r["time_per_step_exponent"].as_object() {
        for (t, e) in m {
            s.push_str(&format!(
                "- time per step ∝ N^{} ({} thread(s), log-log least squares over the sizes above)\n",
                e.as_f64().map(|x| format!("{x:.3}")).unwrap_or("?".into()),
                t
            ));
        }
    }
    s.push_str(&format!(
        "- speed-up of {} threads over 1 at N = {}: {}\n",
        r["speedup_threads"],
        r["largest_particles"],
        r["speedup_at_largest"]
            .as_f64()
            .map(|x| format!("{x:.2}"))
            .unwrap_or("?".into())
    ));
    if let Some(p) = r["speedup_paired"].as_object() {
        let ratios: Vec<String> = p["rounds"]
            .as_array()
            .map(|v| {
                v.iter()
                    .map(|x| format!("{:.2}", f(x, "speedup")))
                    .collect()
            })
            .unwrap_or_default();
        s.push_str(&format!(
            "- paired speed-up of {} threads over 1 at N = {} (two copies in lockstep, {} rounds of {} steps, ABBA): median {:.2}, range {:.2}-{:.2} (rounds: {}); same trajectory on both: {}\n",
            p["threads"],
            p["particles"],
            ratios.len(),
            p["steps_per_round"],
            p["speedup_median"].as_f64().unwrap_or(f64::NAN),
            p["speedup_min"].as_f64().unwrap_or(f64::NAN),
            p["speedup_max"].as_f64().unwrap_or(f64::NAN),
            ratios.join(", "),
            p["same_trajectory"],
        ));
    }
    s.push_str(&format!(
        "- memory: {} bytes per particle (VmRSS growth over building and warming up the largest case / particles)\n\n",
        r["memory_bytes_per_particle"]
            .as_f64()
            .map(|x| format!("{x:.0}"))
            .unwrap_or("?".into())
    ));
    if let Some(rt) = r["realtime"].as_array() {
        if !rt.is_empty() {
            s.push_str("### Real-time factor\n\n");
            s.push_str("| scene | threads | simulated (s) | stopped by rule | wall (s) | CPU (s) | build (s) | real-time factor | steps | particles (max) | load 1 min |\n");
            s.push_str("|---|---|---|---|---|---|---|---|---|---|---|\n");
            for v in rt {
                s.push_str(&format!(
                    "| {} | {} | {:.3} | {} | {:.3} | {:.2} | {:.3} | {:.2} | {} | {} | {} |\n",
                    v["scene"].as_str().unwrap_or("?"),
                    v["threads"],
                    f(v, "simulated_s"),
                    v["stopped_by_rule"],
                    f(v, "wall_s"),
                    f(v, "cpu_s"),
                    f(v, "build_s"),
                    f(v, "realtime_factor"),
                    v["steps"],
                    v["max_particles"],
                    fmt_load(v),
                ));
            }
            s.push('\n');
        }
    }
    s
}

/// The `bench` command.
pub fn bench(a: &BenchArgs) -> Result<(), String> {
    let c = BenchConfig::from_args(a);
    let r = bench_report(&c)?;
    let md = markdown(&r);
    if let Some(p) = &a.json {
        let text = serde_json::to_string_pretty(&r).map_err(|e| e.to_string())?;
        std::fs::write(p, text).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    }
    if let Some(p) = &a.markdown {
        std::fs::write(p, &md).map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    }
    if !a.quiet {
        print!("{md}");
    }
    Ok(())
}
