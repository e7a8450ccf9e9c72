//! Overhead of the FMI layer over the solver: the same tiny steps through
//! `fmi2DoStep` (C ABI, state checks, registry) and straight through
//! `Simulation::advance_to`.
//!
//! `cargo run --release -p concrete-mps-fmu --example dostep_overhead [spacing] [calls]`

use std::ffi::CString;
use std::time::Instant;

use concrete_mps::{Scene, Simulation};
use concrete_mps_fmu::fmi2::exports::*;
use concrete_mps_fmu::fmi2::types::*;
use concrete_mps_fmu::model::{VR_FLOW_DISTANCE, VR_PARTICLE_SPACING};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let spacing: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0.03);
    let calls: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2000);
    let h = 1e-4;
    let warm = 0.5;

    // Direct.
    let mut scene = Scene::load("channel-pour").expect("built-in scene");
    scene.particle_spacing = spacing;
    let mut sim = Simulation::from_scene(&scene).expect("scene");
    sim.set_pour_rate(2e-3).expect("rate");
    sim.advance_to(warm).expect("advance");
    let t0 = Instant::now();
    let mut t = warm;
    for _ in 0..calls {
        t += h;
        sim.advance_to(t).expect("advance");
    }
    let direct = t0.elapsed().as_secs_f64() / calls as f64;

    // Through the C ABI.
    let cb = Fmi2CallbackFunctions {
        logger: None,
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    };
    let name = CString::new("bench").expect("name");
    let guid = CString::new(concrete_mps_fmu::guid()).expect("guid");
    // SAFETY: valid C strings and callbacks for the call; the instance is used
    // only on this thread and freed at the end; value pointers are to locals.
    let (via_fmi, get) = unsafe {
        let c = fmi2Instantiate(
            name.as_ptr(),
            FMI2_CO_SIMULATION,
            guid.as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0,
        );
        assert!(!c.is_null());
        fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0);
        fmi2EnterInitializationMode(c);
        fmi2SetReal(c, &VR_PARTICLE_SPACING, 1, &spacing);
        assert_eq!(fmi2ExitInitializationMode(c), Fmi2Status::Ok);
        let mut t = 0.0;
        while t < warm - 1e-9 {
            fmi2DoStep(c, t, 0.05, 1);
            t += 0.05;
        }
        let t0 = Instant::now();
        for _ in 0..calls {
            assert_eq!(fmi2DoStep(c, t, h, 1), Fmi2Status::Ok);
            t += h;
        }
        let via = t0.elapsed().as_secs_f64() / calls as f64;
        let mut v = 0.0;
        let t0 = Instant::now();
        for _ in 0..calls * 100 {
            fmi2GetReal(c, &VR_FLOW_DISTANCE, 1, &mut v);
        }
        let get = t0.elapsed().as_secs_f64() / (calls * 100) as f64;
        fmi2FreeInstance(c);
        (via, get)
    };
    println!(
        "spacing {spacing} m, {} particles, {calls} steps of {h} s: advance_to {:.1} us/step, fmi2DoStep {:.1} us/call (layer overhead {:.2} us), fmi2GetReal {:.3} us/call",
        sim.observables().particle_count,
        direct * 1e6,
        via_fmi * 1e6,
        (via_fmi - direct) * 1e6,
        get * 1e6
    );
}
