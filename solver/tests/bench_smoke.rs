//! The `bench` code path in a tiny `--quick` form: the JSON has its keys and
//! positive numbers.
#![cfg(feature = "cli")]

use concrete_mps::cli::bench::{bench_report, BenchConfig};
use concrete_mps::validate::observed_order;

#[test]
fn quick_bench_report_has_keys_and_positive_numbers() {
    let c = BenchConfig {
        sizes: vec![300, 600],
        threads: vec![1, 2],
        warmup: 2,
        steps: 3,
        rounds: 3,
        realtime: vec![("channel-pour".into(), 0.02)],
        progress: false,
        paired_rounds: 2,
        paired_steps: 2,
    };
    let r = bench_report(&c).expect("bench runs");
    let cases = r["scaling"].as_array().expect("scaling array");
    assert_eq!(cases.len(), 4);
    for v in cases {
        for k in [
            "particles",
            "fluid_particles",
            "wall_particles",
            "time_per_step_s",
            "particle_steps_per_s",
            "ppe_iterations_per_step",
            "wall_s",
        ] {
            let x = v[k]
                .as_f64()
                .unwrap_or_else(|| panic!("{k} missing in {v}"));
            assert!(x > 0.0, "{k} = {x}");
        }
        // three interleaved rounds; the case reports its median one
        let rounds: Vec<f64> = v["round_time_per_step_s"]
            .as_array()
            .expect("rounds")
            .iter()
            .map(|x| x.as_f64().expect("a round's time"))
            .collect();
        assert_eq!((rounds.len(), v["rounds"].as_u64()), (3, Some(3)));
        let mut sorted = rounds.clone();
        sorted.sort_by(f64::total_cmp);
        assert_eq!(v["time_per_step_s"].as_f64(), Some(sorted[1]), "{rounds:?}");
        let share: f64 = ["neighbors", "viscosity", "ppe_assembly_and_solve", "rest"]
            .iter()
            .map(|k| v["phase_share"][k].as_f64().expect("phase share"))
            .sum();
        assert!((share - 1.0).abs() < 1e-9, "phase shares sum to {share}");
    }
    let psps = r["particle_steps_per_s"].as_object().expect("map");
    assert_eq!(psps.len(), 2);
    for (_, m) in psps {
        for t in ["1", "2"] {
            assert!(m[t].as_f64().expect("per thread") > 0.0);
        }
    }
    assert!(r["time_per_step_exponent"]["1"].as_f64().is_some());
    assert!(r["speedup_at_largest"].as_f64().expect("speed-up") > 0.0);
    // the paired measurement: two rounds, one ratio each, the median between
    // them, and both copies on the same trajectory (the parallel loops work in
    // fixed chunks, so one and two threads give the same bits)
    let p = &r["speedup_paired"];
    let rounds = p["rounds"].as_array().expect("paired rounds");
    assert_eq!(rounds.len(), 2);
    assert_eq!(rounds[0]["first"], 1);
    assert_eq!(rounds[1]["first"], 2);
    let ratios: Vec<f64> = rounds
        .iter()
        .map(|x| x["speedup"].as_f64().expect("ratio"))
        .collect();
    assert!(ratios.iter().all(|&x| x > 0.0), "{ratios:?}");
    let med = p["speedup_median"].as_f64().expect("median");
    assert!((med - 0.5 * (ratios[0] + ratios[1])).abs() < 1e-12);
    assert_eq!(p["same_trajectory"], true, "{p}");
    assert_eq!(p["particles"], cases.last().expect("cases")["particles"]);
    assert!(r["targets"]["speedup_2_threads_at_1e5_paired_median"].is_number());
    let rt = r["realtime"].as_array().expect("realtime");
    assert_eq!(rt.len(), 2);
    for v in rt {
        assert!(v["realtime_factor"].as_f64().expect("rtf") > 0.0);
        assert!(v["simulated_s"].as_f64().expect("sim") > 0.0);
    }
    assert!(r["memory_bytes_per_particle"].is_number() || r["memory_bytes_per_particle"].is_null());
    let md = concrete_mps::cli::bench::markdown(&r);
    assert!(md.contains("particle-steps/s"));
    assert!(md.contains("paired speed-up of 2 threads over 1"), "{md}");
    // timings are comparable only on the same CPU: the report names it
    // where /proc/cpuinfo tells it (Linux, as on this project's machines)
    if let Some(model) = concrete_mps::cli::validate::cpu_model() {
        assert_eq!(r["cpu_model"].as_str(), Some(model.as_str()));
        assert!(md.contains(&format!("Machine: {model}, ")), "{md}");
    } else {
        assert!(r["cpu_model"].is_null());
    }
}

/// On the parallel paths (8000 particles: the PPE rows, the fluid range and
/// the main-body search all above the serial threshold) the two copies of the
/// paired measurement, one on one thread and one on two, still compute the
/// same states, which is what makes each round's ratio one of equal work.
/// Fails if any loop or sum of the step takes its order from the scheduling.
#[test]
fn paired_copies_on_one_and_two_threads_stay_on_one_trajectory() {
    let c = BenchConfig {
        sizes: vec![8000],
        threads: vec![1, 2],
        warmup: 2,
        steps: 0,
        rounds: 1,
        realtime: Vec::new(),
        progress: false,
        paired_rounds: 2,
        paired_steps: 2,
    };
    let hidden = indicatif::ProgressBar::hidden();
    let p = concrete_mps::cli::bench::paired_speedup(8000, 2, &c, &hidden);
    assert!(p.get("error").is_none(), "{p}");
    assert!(p["particles"].as_u64().expect("particles") > 7000, "{p}");
    assert_eq!(p["same_trajectory"], true, "{p}");
    // 2 warm-up steps and two rounds of 2 steps from rest: 2.4 ms of
    // simulated time when written; far more would mean extra steps
    let t = p["simulated_s"].as_f64().expect("time");
    assert!(t > 0.0 && t < 0.0075, "simulated {t} s");
}

#[test]
fn growth_exponent_of_a_power_law() {
    let xy: Vec<(f64, f64)> = [1e3, 1e4, 1e5]
        .iter()
        .map(|&x: &f64| (x, 2.0 * x.powf(1.2)))
        .collect();
    // the bench's exponent of time per step against N
    let s = observed_order(&xy).expect("slope");
    assert!((s - 1.2).abs() < 1e-12);
}

/// Heap per particle of every solver buffer (by capacity, the breakdown of
/// `examples/memory.rs`) on the 1e4 dam break after a few steps: 874 B on 1
/// and 2 threads when written (1010 B at 1e5; issue 7's target is 1 KiB). The
/// bound leaves 5 %: a column array of the IC(0) factor's own again (about
/// 56 B) or a second neighbour list (140 B) fails it.
#[test]
fn heap_per_particle_of_the_1e4_dam_break() {
    let (_, mut sim) = concrete_mps::cli::bench::sized_dam_break(10_000).expect("scene");
    for _ in 0..3 {
        sim.step().expect("step");
    }
    let total = sim.observables().particle_count + sim.wall_particle_count();
    let rows = sim.memory_breakdown();
    let sum: usize = rows
        .iter()
        .filter(|(name, _)| !name.contains("(of the above)"))
        .map(|(_, b)| b)
        .sum();
    let per = sum as f64 / total as f64;
    println!("{per:.1} B per particle ({total} particles)");
    assert!(per > 300.0 && per < 920.0, "{per:.1} B per particle");
}
