//! Where water at rest moves (issues 2 and 6): runs a scene to END on the
//! threads of `RAYON_NUM_THREADS` and prints the mean kinetic energy after
//! 1 s, the largest fluid speed of the run, and at END the rms and largest
//! speed of the top four rows ("top4": within 4 l0 of the highest particle)
//! and of the rest ("deep"), in bands of distance from the nearest side of
//! the fluid's initial extent (BAND m wide; 0 = one band for all).
//!
//! `rest_noise SCENE END [BAND]`, SCENE a built-in name or a TOML path, e.g.
//! `rest_noise hydrostatic 3` or, in the 1.44 m wide tank,
//! `rest_noise examples/scenes/hard/hydrostatic-wide.toml 3 0.06`. The table
//! of docs/BENCH.md's eleventh session comes from this driver.
use concrete_mps::{Scene, Simulation};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(name), Some(end)) = (args.get(1), args.get(2).and_then(|s| s.parse::<f64>().ok()))
    else {
        eprintln!("usage: rest_noise SCENE END [BAND]");
        std::process::exit(2);
    };
    let band = args
        .get(3)
        .and_then(|s| s.parse::<f64>().ok())
        .unwrap_or(0.0);
    if let Err(e) = run(name, end, band) {
        eprintln!("rest_noise: {e}");
        std::process::exit(1);
    }
}

fn run(name: &str, end: f64, band: f64) -> Result<(), String> {
    let mut scene = Scene::load(name).map_err(|e| e.to_string())?;
    scene.time.end_time = end;
    let l0 = scene.particle_spacing;
    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    let (x_lo, x_hi) = sim
        .fluid_particles()
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| {
            (a.min(p.position[0]), b.max(p.position[0]))
        });
    let (mut vmax, mut ke_sum, mut ke_n) = (0.0f64, 0.0, 0usize);
    while sim.time() < end - 1e-9 {
        sim.step().map_err(|e| e.to_string())?;
        let o = sim.observables();
        vmax = vmax.max(o.max_speed_m_s);
        if sim.time() >= 1.0 {
            ke_sum += o.kinetic_energy_j;
            ke_n += 1;
        }
    }
    let ps = sim.fluid_particles();
    let ytop = ps.iter().map(|p| p.position[1]).fold(f64::MIN, f64::max);
    // (band, deep) -> (count, sum of squares, max)
    let mut bins: std::collections::BTreeMap<(usize, bool), (usize, f64, f64)> = Default::default();
    for p in &ps {
        let s = p.velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
        let side = (p.position[0] - x_lo).min(x_hi - p.position[0]).max(0.0);
        let b = if band > 0.0 {
            (side / band) as usize
        } else {
            0
        };
        let deep = ytop - p.position[1] > 4.0 * l0;
        let e = bins.entry((b, deep)).or_insert((0, 0.0, 0.0));
        e.0 += 1;
        e.1 += s * s;
        e.2 = e.2.max(s);
    }
    println!(
        "{name} to {end} s, l0 {l0} m, {} fluid: mean kinetic energy after 1 s {:.4} J, \
         max speed of the run {vmax:.4} m/s",
        ps.len(),
        if ke_n > 0 {
            ke_sum / ke_n as f64
        } else {
            f64::NAN
        }
    );
    for ((b, deep), (n, ss, m)) in bins {
        let where_ = if band > 0.0 {
            format!(
                "{:.0}-{:.0} cm from the side",
                b as f64 * band * 100.0,
                (b + 1) as f64 * band * 100.0
            )
        } else {
            "all".into()
        };
        println!(
            "  {where_} {}: {n} particles, rms {:.4} m/s, max {m:.4} m/s",
            if deep { "deep" } else { "top4" },
            (ss / n as f64).sqrt()
        );
    }
    Ok(())
}
