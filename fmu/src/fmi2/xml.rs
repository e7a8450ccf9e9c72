//! `modelDescription.xml` generated from the model's variable table, and the
//! GUID derived from it (so it changes whenever the interface changes).

use std::fmt::Write;

use super::{Causality, ModelInfo, Start, LOG_CATEGORIES};

/// Escape text for an XML attribute.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for ch in text.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\n' => out.push_str("&#10;"),
            c => out.push(c),
        }
    }
    out
}

/// A real written so that it reads back as the same f64.
fn real(v: f64) -> String {
    format!("{v:?}")
}

fn fnv1a(bytes: &[u8], seed: u64) -> u64 {
    let mut h = seed;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

/// GUID: a hash of the model description (with an empty guid) and the crate
/// version, written as `{8-4-4-4-12}` hex digits.
pub fn guid(info: &ModelInfo) -> String {
    let text = model_description_with_guid(info, "");
    let seed = fnv1a(env!("CARGO_PKG_VERSION").as_bytes(), 0xcbf29ce484222325);
    let a = fnv1a(text.as_bytes(), seed);
    let b = fnv1a(text.as_bytes(), a ^ 0x9e3779b97f4a7c15);
    let hex = format!("{a:016x}{b:016x}");
    format!(
        "{{{}-{}-{}-{}-{}}}",
        &hex[0..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

/// The complete `modelDescription.xml`.
pub fn model_description(info: &ModelInfo) -> String {
    model_description_with_guid(info, &guid(info))
}

fn model_description_with_guid(info: &ModelInfo, guid: &str) -> String {
    let mut x = String::new();
    // `write!` into a String cannot fail; results are ignored on purpose.
    let _ = writeln!(x, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        x,
        r#"<fmiModelDescription fmiVersion="2.0" modelName="{}" guid="{}" description="{}" generationTool="concrete-mps-fmu {}" variableNamingConvention="flat" numberOfEventIndicators="0">"#,
        escape(info.model_name),
        escape(guid),
        escape(info.description),
        env!("CARGO_PKG_VERSION"),
    );
    let _ = writeln!(
        x,
        r#"  <CoSimulation modelIdentifier="{}" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false"/>"#,
        escape(info.model_identifier)
    );
    let _ = writeln!(x, "  <UnitDefinitions>");
    for u in info.units {
        let mut base = String::new();
        for (name, e) in [("kg", u.kg), ("m", u.m), ("s", u.s)] {
            if e != 0 {
                let _ = write!(base, r#" {name}="{e}""#);
            }
        }
        let _ = writeln!(
            x,
            r#"    <Unit name="{}"><BaseUnit{base}/></Unit>"#,
            escape(u.name)
        );
    }
    let _ = writeln!(x, "  </UnitDefinitions>");
    let _ = writeln!(x, "  <LogCategories>");
    for (name, descr) in LOG_CATEGORIES {
        let _ = writeln!(
            x,
            r#"    <Category name="{}" description="{}"/>"#,
            escape(name),
            escape(descr)
        );
    }
    let _ = writeln!(x, "  </LogCategories>");
    let (t0, t1, h) = info.default_experiment;
    let _ = writeln!(
        x,
        r#"  <DefaultExperiment startTime="{}" stopTime="{}" stepSize="{}"/>"#,
        real(t0),
        real(t1),
        real(h)
    );
    let _ = writeln!(x, "  <ModelVariables>");
    for (k, v) in info.variables.iter().enumerate() {
        let _ = writeln!(x, "    <!-- index {} -->", k + 1);
        let _ = writeln!(
            x,
            r#"    <ScalarVariable name="{}" valueReference="{}" causality="{}" variability="{}" description="{}">"#,
            escape(v.name),
            v.vr,
            v.causality.xml_name(),
            v.variability.xml_name(),
            escape(v.description)
        );
        let mut attrs = String::new();
        if let Some(unit) = v.unit {
            let _ = write!(attrs, r#" unit="{}""#, escape(unit));
        }
        match v.start {
            Some(Start::Real(r)) => {
                let _ = write!(attrs, r#" start="{}""#, real(r));
            }
            Some(Start::Integer(i)) => {
                let _ = write!(attrs, r#" start="{i}""#);
            }
            Some(Start::Boolean(b)) => {
                let _ = write!(attrs, r#" start="{b}""#);
            }
            Some(Start::String(s)) => {
                let _ = write!(attrs, r#" start="{}""#, escape(s));
            }
            None => {}
        }
        if let Some((min, max)) = v.bounds {
            let _ = write!(attrs, r#" min="{}" max="{}""#, real(min), real(max));
        }
        let _ = writeln!(x, "      <{}{attrs}/>", v.ty.xml_name());
        let _ = writeln!(x, "    </ScalarVariable>");
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "  <ModelStructure>");
    let outputs: Vec<usize> = info
        .variables
        .iter()
        .enumerate()
        .filter(|(_, v)| v.causality == Causality::Output)
        .map(|(k, _)| k + 1)
        .collect();
    let _ = writeln!(x, "    <Outputs>");
    for k in &outputs {
        let _ = writeln!(x, r#"      <Unknown index="{k}"/>"#);
    }
    let _ = writeln!(x, "    </Outputs>");
    // Outputs have initial="calculated" (the default): each is an initial unknown.
    let _ = writeln!(x, "    <InitialUnknowns>");
    for k in &outputs {
        let _ = writeln!(x, r#"      <Unknown index="{k}"/>"#);
    }
    let _ = writeln!(x, "    </InitialUnknowns>");
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "</fmiModelDescription>");
    x
}
