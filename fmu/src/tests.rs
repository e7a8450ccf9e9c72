//! Unit tests: the variable table, the generated XML, value checks, URI
//! decoding, and the state machine driven through the exported C functions.

use std::ffi::CString;

use crate::fmi2::exports::*;
use crate::fmi2::instance::decode_file_uri;
use crate::fmi2::types::*;
use crate::fmi2::{Causality, Start, VarType, Variability};
use crate::model::*;

#[test]
fn variable_table_is_consistent() {
    let mut vrs: Vec<u32> = VARIABLES.iter().map(|v| v.vr).collect();
    vrs.sort();
    vrs.dedup();
    assert_eq!(
        vrs.len(),
        VARIABLES.len(),
        "value references must be unique"
    );
    let mut names: Vec<&str> = VARIABLES.iter().map(|v| v.name).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), VARIABLES.len(), "names must be unique");
    for v in VARIABLES {
        match v.causality {
            Causality::Input | Causality::Parameter => {
                assert!(v.start.is_some(), "{} needs a start", v.name)
            }
            Causality::Output => assert!(v.start.is_none(), "{} is calculated", v.name),
        }
        if let Some(s) = v.start {
            let ok = matches!(
                (s, v.ty),
                (Start::Real(_), VarType::Real)
                    | (Start::Integer(_), VarType::Integer)
                    | (Start::Boolean(_), VarType::Boolean)
                    | (Start::String(_), VarType::String)
            );
            assert!(ok, "{}: start of the wrong type", v.name);
        }
        if v.ty != VarType::Real {
            assert!(v.unit.is_none(), "{}: only Reals have units", v.name);
            assert_ne!(
                v.variability,
                Variability::Continuous,
                "{}: only Reals are continuous",
                v.name
            );
        }
        if let Some(u) = v.unit {
            assert!(
                INFO.units.iter().any(|d| d.name == u),
                "{}: unit {u} not defined",
                v.name
            );
        }
        if v.causality == Causality::Input {
            assert!(v.settable_while_stepping() && v.settable_before_init());
        }
    }
    for (name, causality) in [
        ("pour_rate", Causality::Input),
        ("yield_stress", Causality::Input),
        ("plastic_viscosity", Causality::Input),
        ("density", Causality::Parameter),
        ("scene", Causality::Parameter),
        ("particle_spacing", Causality::Parameter),
        ("beta", Causality::Parameter),
        ("mcap_path", Causality::Parameter),
        ("flow_distance", Causality::Output),
        ("poured_volume", Causality::Output),
        ("unyielded_fraction", Causality::Output),
        ("front_velocity", Causality::Output),
        ("particle_count", Causality::Output),
        ("stopped", Causality::Output),
        ("escaped_particles", Causality::Output),
        ("blocked_at_walls", Causality::Output),
        ("kinetic_energy", Causality::Output),
        ("max_speed", Causality::Output),
        ("inlet_blocked", Causality::Output),
    ] {
        let v = VARIABLES.iter().find(|v| v.name == name).expect(name);
        assert_eq!(v.causality, causality, "{name}");
    }
}

#[test]
fn model_description_is_derived_from_the_table() {
    let xml = crate::model_description();
    assert!(xml.starts_with("<?xml"));
    assert!(xml.contains(r#"modelIdentifier="ConcreteMPS""#));
    for flag in [
        "canHandleVariableCommunicationStepSize",
        "canGetAndSetFMUstate",
        "canSerializeFMUstate",
    ] {
        assert!(xml.contains(&format!(r#"{flag}="true""#)), "{flag}");
    }
    for v in VARIABLES {
        assert!(
            xml.contains(&format!(r#"name="{}" valueReference="{}""#, v.name, v.vr)),
            "{} missing",
            v.name
        );
    }
    // Outputs and InitialUnknowns list exactly the outputs, by 1-based index.
    let outputs: Vec<usize> = VARIABLES
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(k, _)| k + 1)
        .collect();
    let structure = &xml[xml.find("<ModelStructure>").unwrap()..];
    let unknowns = structure.matches("<Unknown ").count();
    assert_eq!(unknowns, 2 * outputs.len());
    for k in outputs {
        assert_eq!(
            structure
                .matches(&format!(r#"<Unknown index="{k}"/>"#))
                .count(),
            2
        );
    }
    assert!(xml.contains(r#"<Unit name="Pa.s"><BaseUnit kg="1" m="-1" s="-1"/></Unit>"#));
    assert!(xml.contains(r#"<Real unit="m3/s" start="0.002"/>"#));
    assert!(xml.contains(r#"<String start="channel-pour"/>"#));
    // balanced elements (a cheap well-formedness check)
    assert_eq!(
        xml.matches("<ScalarVariable ").count(),
        xml.matches("</ScalarVariable>").count()
    );
}

#[test]
fn guid_is_stable_and_well_formed() {
    let g = crate::guid();
    assert_eq!(g, crate::guid());
    assert_eq!(g.len(), 38);
    assert!(g.starts_with('{') && g.ends_with('}'));
    assert!(crate::model_description().contains(&format!(r#"guid="{g}""#)));
}

#[test]
fn xml_escape() {
    use crate::fmi2::xml::escape;
    assert_eq!(escape(r#"a<b>&"c'"#), "a&lt;b&gt;&amp;&quot;c&apos;");
}

#[test]
fn bad_values_name_the_variable() {
    for (name, v) in [
        ("pour_rate", -1.0),
        ("pour_rate", f64::NAN),
        ("yield_stress", -1.0),
        ("plastic_viscosity", 0.0),
        ("plastic_viscosity", f64::INFINITY),
        ("density", -2300.0),
        ("density", 1e300),
        ("plastic_viscosity", 1e300),
        ("yield_stress", 1e300),
        ("beta", 0.0),
        ("beta", 1e-300),
        ("beta", 1.5),
        ("particle_spacing", -0.01),
    ] {
        let e = check_real(name, v).unwrap_err();
        assert!(e.contains(name), "{e}");
    }
    for (name, v) in [
        ("pour_rate", 0.0),
        ("yield_stress", 0.0),
        ("beta", 1.0),
        ("particle_spacing", 0.0),
        ("density", 1e5),
        ("plastic_viscosity", 1e-3),
    ] {
        assert!(check_real(name, v).is_ok(), "{name} = {v}");
    }
    assert_eq!(
        check_real("density", 1e300).unwrap_err(),
        "`density`: must lie in [0.01, 1e5] kg/m3, got 1e300"
    );
}

/// modelDescription.xml gives the material inputs the solver's ranges, so an
/// importer can show and enforce them before the FMU refuses a value.
#[test]
fn material_variables_carry_the_solver_ranges() {
    let xml = crate::model_description();
    for (name, range) in [
        ("yield_stress", concrete_mps::limits::YIELD_STRESS),
        ("plastic_viscosity", concrete_mps::limits::PLASTIC_VISCOSITY),
        ("density", concrete_mps::limits::DENSITY),
        ("beta", concrete_mps::limits::BETA),
    ] {
        let at = xml
            .find(&format!(r#"name="{name}""#))
            .unwrap_or_else(|| panic!("{name} missing"));
        let real = &xml[at..at + xml[at..].find("</ScalarVariable>").unwrap()];
        let want = format!(r#"min="{:?}" max="{:?}""#, range.min, range.max);
        assert!(real.contains(&want), "{name}: {real}");
    }
}

#[test]
fn file_uris_decode() {
    assert_eq!(
        decode_file_uri("file:///tmp/a%20b/res").unwrap().to_str(),
        Some("/tmp/a b/res")
    );
    assert_eq!(
        decode_file_uri("file://localhost/x/%25y").unwrap().to_str(),
        Some("/x/%y")
    );
    assert_eq!(
        decode_file_uri("file:/x/y/").unwrap().to_str(),
        Some("/x/y/")
    );
    assert_eq!(
        decode_file_uri("file:///t/%C3%BC").unwrap().to_str(),
        Some("/t/ü")
    );
    assert!(decode_file_uri("http://x/y").is_err());
    assert!(decode_file_uri("file://remote/x").is_err());
    assert!(decode_file_uri("file:///x/%zz").is_err());
    assert!(decode_file_uri("file:///x/%2").is_err());
    assert!(decode_file_uri("file:///x/%00").is_err());
}

/// An instance through the C entry points (no logger: messages are only kept in history).
struct Inst(Fmi2Component);

impl Inst {
    fn new() -> Inst {
        let cb = Fmi2CallbackFunctions {
            logger: None,
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: std::ptr::null_mut(),
        };
        let name = CString::new("unit").unwrap();
        let guid = CString::new(crate::guid()).unwrap();
        // SAFETY: valid C strings and callback struct that outlive the call.
        let c = unsafe {
            fmi2Instantiate(
                name.as_ptr(),
                FMI2_CO_SIMULATION,
                guid.as_ptr(),
                std::ptr::null(),
                &cb,
                0,
                0,
            )
        };
        assert!(!c.is_null());
        Inst(c)
    }

    fn set_real(&self, vr: u32, v: f64) -> Fmi2Status {
        // SAFETY: one value reference and one value, both live for the call.
        unsafe { fmi2SetReal(self.0, &vr, 1, &v) }
    }

    fn get_real(&self, vr: u32) -> (Fmi2Status, f64) {
        let mut v = 0.0;
        // SAFETY: one value reference and room for one value.
        let s = unsafe { fmi2GetReal(self.0, &vr, 1, &mut v) };
        (s, v)
    }

    fn get_boolean(&self, vr: u32) -> (Fmi2Status, bool) {
        let mut v: Fmi2Boolean = 0;
        // SAFETY: one value reference and room for one value.
        let s = unsafe { fmi2GetBoolean(self.0, &vr, 1, &mut v) };
        (s, v != 0)
    }

    fn init(&self) -> Fmi2Status {
        // SAFETY: `self.0` is a live instance.
        unsafe {
            assert_eq!(
                fmi2SetupExperiment(self.0, 0, 0.0, 0.0, 0, 0.0),
                Fmi2Status::Ok
            );
            assert_eq!(fmi2EnterInitializationMode(self.0), Fmi2Status::Ok);
        }
        assert_eq!(self.set_real(VR_PARTICLE_SPACING, 0.03), Fmi2Status::Ok);
        // SAFETY: as above.
        unsafe { fmi2ExitInitializationMode(self.0) }
    }

    fn step(&self, t: f64, h: f64) -> Fmi2Status {
        // SAFETY: `self.0` is a live instance.
        unsafe { fmi2DoStep(self.0, t, h, 1) }
    }
}

impl Drop for Inst {
    fn drop(&mut self) {
        // SAFETY: `self.0` came from fmi2Instantiate; freeing twice is refused by the registry.
        unsafe { fmi2FreeInstance(self.0) }
    }
}

#[test]
fn state_machine_through_the_c_api() {
    let i = Inst::new();
    // not yet initialized
    assert_eq!(i.step(0.0, 0.1), Fmi2Status::Error);
    assert_eq!(i.get_real(VR_FLOW_DISTANCE).0, Fmi2Status::Error);
    // SAFETY: live instance.
    assert_eq!(
        unsafe { fmi2ExitInitializationMode(i.0) },
        Fmi2Status::Error
    );
    // bad value refused, old value kept
    assert_eq!(i.set_real(VR_PLASTIC_VISCOSITY, -1.0), Fmi2Status::Error);
    assert_eq!(i.init(), Fmi2Status::Ok);
    assert_eq!(i.get_real(VR_PLASTIC_VISCOSITY), (Fmi2Status::Ok, 50.0));
    // fixed parameter after init, output, unknown vr, wrong type
    assert_eq!(i.set_real(VR_PARTICLE_SPACING, 0.02), Fmi2Status::Error);
    assert_eq!(i.set_real(VR_FLOW_DISTANCE, 1.0), Fmi2Status::Error);
    assert_eq!(i.set_real(9999, 1.0), Fmi2Status::Error);
    assert_eq!(i.set_real(VR_PARTICLE_COUNT, 1.0), Fmi2Status::Error);
    // inputs and tunable parameters may change between steps
    assert_eq!(i.set_real(VR_YIELD_STRESS, 200.0), Fmi2Status::Ok);
    assert_eq!(i.set_real(VR_DENSITY, 2400.0), Fmi2Status::Ok);
    // communication points must match
    assert_eq!(i.step(0.5, 0.1), Fmi2Status::Error);
    assert_eq!(i.step(0.0, 0.0), Fmi2Status::Error);
    assert_eq!(i.step(0.0, 0.1), Fmi2Status::Ok);
    assert_eq!(i.step(0.1, 0.1), Fmi2Status::Ok);
    let (s, vol) = i.get_real(VR_POURED_VOLUME);
    assert_eq!(s, Fmi2Status::Ok);
    assert!((vol - 0.2 * 2e-3).abs() < 1e-9, "{vol}");
    // null pointers with n > 0 are refused, n = 0 with null is fine
    // SAFETY: live instance; the null pointers are the point of the test.
    unsafe {
        assert_eq!(
            fmi2GetReal(i.0, std::ptr::null(), 1, std::ptr::null_mut()),
            Fmi2Status::Error
        );
        assert_eq!(
            fmi2GetReal(i.0, std::ptr::null(), 0, std::ptr::null_mut()),
            Fmi2Status::Ok
        );
        assert_eq!(fmi2CancelStep(i.0), Fmi2Status::Error);
        assert_eq!(fmi2Terminate(i.0), Fmi2Status::Ok);
        assert_eq!(fmi2Terminate(i.0), Fmi2Status::Error);
    }
    assert_eq!(i.step(0.2, 0.1), Fmi2Status::Error);
    assert_eq!(i.get_real(VR_POURED_VOLUME).0, Fmi2Status::Ok);
    // reset: back to instantiated, start values
    // SAFETY: live instance.
    assert_eq!(unsafe { fmi2Reset(i.0) }, Fmi2Status::Ok);
    assert_eq!(i.get_real(VR_YIELD_STRESS).0, Fmi2Status::Error);
    assert_eq!(i.init(), Fmi2Status::Ok);
    assert_eq!(i.get_real(VR_YIELD_STRESS), (Fmi2Status::Ok, 125.0));
}

#[test]
fn null_and_foreign_components_are_refused() {
    let mut junk = [0u64; 16];
    let foreign = junk.as_mut_ptr() as Fmi2Component;
    // SAFETY: the registry refuses both pointers before any dereference.
    unsafe {
        assert_eq!(
            fmi2DoStep(std::ptr::null_mut(), 0.0, 0.1, 1),
            Fmi2Status::Error
        );
        assert_eq!(fmi2DoStep(foreign, 0.0, 0.1, 1), Fmi2Status::Error);
        assert_eq!(fmi2Reset(foreign), Fmi2Status::Error);
        fmi2FreeInstance(foreign);
        fmi2FreeInstance(std::ptr::null_mut());
    }
    // freed twice: the second is a no-op
    let i = Inst::new();
    // SAFETY: `i.0` is live; after the first free, the registry refuses it.
    unsafe {
        fmi2FreeInstance(i.0);
        assert_eq!(fmi2DoStep(i.0, 0.0, 0.1, 1), Fmi2Status::Error);
    }
    drop(i);
}

#[test]
fn instantiate_checks_its_arguments() {
    let cb = Fmi2CallbackFunctions {
        logger: None,
        allocate_memory: None,
        free_memory: None,
        step_finished: None,
        component_environment: std::ptr::null_mut(),
    };
    let name = CString::new("x").unwrap();
    let empty = CString::new("").unwrap();
    let good = CString::new(crate::guid()).unwrap();
    let bad = CString::new("{not-the-guid}").unwrap();
    // SAFETY: valid (or null) C strings and callback struct, alive for each call.
    unsafe {
        assert!(fmi2Instantiate(
            name.as_ptr(),
            FMI2_CO_SIMULATION,
            bad.as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0
        )
        .is_null());
        assert!(fmi2Instantiate(
            name.as_ptr(),
            FMI2_MODEL_EXCHANGE,
            good.as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0
        )
        .is_null());
        assert!(fmi2Instantiate(
            std::ptr::null(),
            FMI2_CO_SIMULATION,
            good.as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0
        )
        .is_null());
        assert!(fmi2Instantiate(
            empty.as_ptr(),
            FMI2_CO_SIMULATION,
            good.as_ptr(),
            std::ptr::null(),
            &cb,
            0,
            0
        )
        .is_null());
        assert!(fmi2Instantiate(
            name.as_ptr(),
            FMI2_CO_SIMULATION,
            std::ptr::null(),
            std::ptr::null(),
            &cb,
            0,
            0
        )
        .is_null());
        assert!(fmi2Instantiate(
            name.as_ptr(),
            FMI2_CO_SIMULATION,
            good.as_ptr(),
            std::ptr::null(),
            std::ptr::null(),
            0,
            0
        )
        .is_null());
    }
}

#[test]
fn fmu_state_round_trip_and_bad_blobs() {
    let i = Inst::new();
    assert_eq!(i.init(), Fmi2Status::Ok);
    assert_eq!(i.step(0.0, 0.2), Fmi2Status::Ok);
    let mut st: Fmi2FmuState = std::ptr::null_mut();
    let mut size = 0usize;
    // SAFETY: live instance; `st` and `size` are valid out-pointers; the buffer has `size` bytes.
    unsafe {
        assert_eq!(fmi2GetFMUstate(i.0, &mut st), Fmi2Status::Ok);
        assert_eq!(
            fmi2SerializedFMUstateSize(i.0, st, &mut size),
            Fmi2Status::Ok
        );
        let mut buf = vec![0 as Fmi2Byte; size];
        assert_eq!(
            fmi2SerializeFMUstate(i.0, st, buf.as_mut_ptr(), size - 1),
            Fmi2Status::Error
        );
        assert_eq!(
            fmi2SerializeFMUstate(i.0, st, buf.as_mut_ptr(), size),
            Fmi2Status::Ok
        );
        assert_eq!(i.step(0.2, 0.2), Fmi2Status::Ok);
        let after = i.get_real(VR_FLOW_DISTANCE).1;
        let mut st2: Fmi2FmuState = std::ptr::null_mut();
        assert_eq!(
            fmi2DeSerializeFMUstate(i.0, buf.as_ptr(), size, &mut st2),
            Fmi2Status::Ok
        );
        assert_eq!(fmi2SetFMUstate(i.0, st2), Fmi2Status::Ok);
        assert_eq!(i.step(0.2, 0.2), Fmi2Status::Ok);
        assert_eq!(i.get_real(VR_FLOW_DISTANCE).1, after);
        // huge size: refused before reading past the header or allocating
        assert_eq!(
            fmi2DeSerializeFMUstate(i.0, buf.as_ptr(), usize::MAX, &mut st2),
            Fmi2Status::Error
        );
        // declared length differs from size
        assert_eq!(
            fmi2DeSerializeFMUstate(i.0, buf.as_ptr(), size - 1, &mut st2),
            Fmi2Status::Error
        );
        // too short, bad magic
        assert_eq!(
            fmi2DeSerializeFMUstate(i.0, buf.as_ptr(), 4, &mut st2),
            Fmi2Status::Error
        );
        let mut bad = buf.clone();
        bad[0] ^= 1;
        assert_eq!(
            fmi2DeSerializeFMUstate(i.0, bad.as_ptr(), size, &mut st2),
            Fmi2Status::Error
        );
        // a state pointer that is not ours
        let mut junk = [0u8; 64];
        assert_eq!(
            fmi2SetFMUstate(i.0, junk.as_mut_ptr() as Fmi2FmuState),
            Fmi2Status::Error
        );
        // free twice: the second time the pointer is NULL (freed and cleared)
        assert_eq!(fmi2FreeFMUstate(i.0, &mut st), Fmi2Status::Ok);
        assert!(st.is_null());
        assert_eq!(fmi2FreeFMUstate(i.0, &mut st), Fmi2Status::Ok);
        // st2 left for fmi2FreeInstance to free
    }
}

#[test]
fn absurd_lengths_are_refused_without_allocating() {
    let i = Inst::new();
    assert_eq!(i.init(), Fmi2Status::Ok);
    let vr = [VR_FLOW_DISTANCE; 4];
    let mut out = [0.0f64; 4];
    // SAFETY: the lengths are refused before any slice is formed or memory read.
    unsafe {
        assert_eq!(
            fmi2GetReal(i.0, vr.as_ptr(), usize::MAX, out.as_mut_ptr()),
            Fmi2Status::Error
        );
        assert_eq!(
            fmi2SetDebugLogging(i.0, 1, usize::MAX, [std::ptr::null()].as_ptr()),
            Fmi2Status::Error
        );
    }
}

/// `kinetic_energy`, `max_speed` and `inlet_blocked` are the solver's own
/// observables: a pour into a small closed formwork (the hard case
/// `pour-until-full`, at 3 cm) through the C API reads, at every communication
/// point, the bits of a `Simulation` built and advanced the same way; the inlet
/// blocks once the formwork is full, and while it is blocked less than 5 % of
/// what the pour rate asks for goes in (rows that fit while the fill settles).
#[test]
fn energy_speed_and_blocked_inlet_outputs_are_the_solvers() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/scenes/hard/pour-until-full.toml"
    );
    let i = Inst::new();
    let scene_path = CString::new(path).unwrap();
    let vr = VR_SCENE;
    // SAFETY: one value reference and one live C string for the call.
    assert_eq!(
        unsafe { fmi2SetString(i.0, &vr, 1, &scene_path.as_ptr()) },
        Fmi2Status::Ok
    );
    assert_eq!(i.set_real(VR_POUR_RATE, 0.02), Fmi2Status::Ok);
    assert_eq!(i.init(), Fmi2Status::Ok);

    let mut scene = concrete_mps::Scene::load(path).unwrap();
    scene.particle_spacing = 0.03;
    let m = &mut scene.material;
    (m.yield_stress, m.plastic_viscosity, m.density, m.beta) = (125.0, 50.0, 2300.0, 0.02);
    let mut sim = concrete_mps::Simulation::from_scene(&scene).unwrap();
    sim.set_pour_rate(0.02).unwrap();

    let (mut t, h, rate) = (0.0, 0.05, 0.02);
    let (mut blocked_points, mut moving_points) = (0, 0);
    let (mut asked_while_blocked, mut poured_while_blocked) = (0.0, 0.0);
    let (mut poured_before, mut blocked_before) = (0.0, false);
    for point in 0..50 {
        if point == 40 {
            // the pour stops: the nozzle is no longer waiting
            assert_eq!(i.set_real(VR_POUR_RATE, 0.0), Fmi2Status::Ok);
            sim.set_pour_rate(0.0).unwrap();
        }
        assert_eq!(i.step(t, h), Fmi2Status::Ok, "step at t = {t}");
        t += h;
        sim.advance_to(t).unwrap();
        let o = sim.observables();
        let (s1, ke) = i.get_real(VR_KINETIC_ENERGY);
        let (s2, vmax) = i.get_real(VR_MAX_SPEED);
        let (s3, blocked) = i.get_boolean(VR_INLET_BLOCKED);
        let (s4, poured) = i.get_real(VR_POURED_VOLUME);
        assert!([s1, s2, s3, s4].iter().all(|s| *s == Fmi2Status::Ok));
        assert_eq!(
            ke.to_bits(),
            o.kinetic_energy_j.to_bits(),
            "kinetic_energy at t = {t}"
        );
        assert_eq!(
            vmax.to_bits(),
            o.max_speed_m_s.to_bits(),
            "max_speed at t = {t}"
        );
        assert_eq!(blocked, o.inlet_blocked, "inlet_blocked at t = {t}");
        moving_points += usize::from(ke > 0.0 && vmax > 0.0);
        if point < 40 && blocked && blocked_before {
            blocked_points += 1;
            asked_while_blocked += rate * h;
            poured_while_blocked += poured - poured_before;
        }
        if point >= 40 {
            assert!(!blocked, "inlet_blocked at t = {t} with pour_rate 0");
        }
        (poured_before, blocked_before) = (poured, blocked);
    }
    assert!(
        moving_points == 50,
        "the concrete stood still at {} points",
        50 - moving_points
    );
    // the formwork (0.15 m x 0.15 m x 0.2 m) is full in about 0.2 s at 0.02 m3/s
    assert!(
        blocked_points >= 30,
        "blocked at only {blocked_points} of the 39 points after the first"
    );
    assert!(
        poured_while_blocked < 0.05 * asked_while_blocked,
        "{poured_while_blocked} m3 poured while blocked, of {asked_while_blocked} m3 asked"
    );
}
