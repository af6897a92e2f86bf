//! The hand-written Fortran module must stay in step with the generated C header: every C function it
//! binds exists, and every `bind(C)` derived type has the fields of its C struct, in order, with matching
//! kinds. (The Fortran example in examples/run.sh then exercises the module for real.)
use std::collections::HashMap;

fn sources() -> (String, String) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    (
        std::fs::read_to_string(dir.join("include/nicil.h")).unwrap(),
        std::fs::read_to_string(dir.join("fortran/nicil_mod.f90")).unwrap(),
    )
}

/// Fields of each `typedef struct Name { ... } Name;` as (kind, name) with kind ∈ double/int/u64/struct X.
fn c_structs(h: &str) -> HashMap<String, Vec<(String, String)>> {
    let mut out = HashMap::new();
    let mut rest = h;
    while let Some(p) = rest.find("typedef struct ") {
        rest = &rest[p + "typedef struct ".len()..];
        let name: String = rest.chars().take_while(|c| c.is_alphanumeric()).collect();
        let Some(open) = rest.find('{') else { break };
        if rest[..open].contains(';') {
            continue; // opaque: `typedef struct NicilHandle NicilHandle;`
        }
        let close = rest.find('}').unwrap();
        let fields = rest[open + 1..close]
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty() && !l.starts_with("//"))
            .map(|l| {
                let l = l.trim_end_matches(';');
                let (ty, field) = l.rsplit_once(' ').unwrap();
                let field = field.split('[').next().unwrap().to_string();
                let kind = match ty {
                    "double" => "double".to_string(),
                    "int" => "int".to_string(),
                    "uint64_t" => "u64".to_string(),
                    t => t.to_string(),
                };
                (kind, field)
            })
            .collect();
        out.insert(name, fields);
    }
    out
}

fn fortran_types(f: &str) -> HashMap<String, Vec<(String, String)>> {
    let c_name = |t: &str| match t {
        "c_eta" => "struct NicilEta".to_string(),
        "c_timesteps" => "struct NicilTimesteps".to_string(),
        "c_diagnostics" => "struct NicilDiagnostics".to_string(),
        "c_output" => "struct NicilOutput".to_string(),
        "c_ionisation" => "struct NicilIonisation".to_string(),
        other => format!("unknown Fortran type {other}"),
    };
    let mut out = HashMap::new();
    let mut current: Option<(String, Vec<(String, String)>)> = None;
    for line in f.lines().map(str::trim) {
        if let Some(name) = line.strip_prefix("type, bind(C) :: ") {
            current = Some((c_name(name.trim()), Vec::new()));
        } else if line.starts_with("end type") {
            if let Some((n, v)) = current.take() {
                out.insert(n.trim_start_matches("struct ").to_string(), v);
            }
        } else if let Some((_, fields)) = current.as_mut() {
            let (ty, names) = line.split_once("::").unwrap();
            let kind = match ty.trim() {
                "real(c_double)" => "double".to_string(),
                "integer(c_int)" => "int".to_string(),
                "integer(c_int64_t)" => "u64".to_string(),
                t => c_name(t.trim_start_matches("type(").trim_end_matches(')')),
            };
            for n in names.split(',') {
                let n = n.trim().split('(').next().unwrap().to_string();
                fields.push((kind.clone(), n));
            }
        }
    }
    out
}

#[test]
fn fortran_binds_only_functions_the_header_declares() {
    let (h, f) = sources();
    let mut n = 0;
    for part in f.split("bind(C, name='").skip(1) {
        let name = part.split('\'').next().unwrap();
        assert!(
            h.contains(&format!(" {name}(")),
            "nicil_mod.f90 binds {name}, which nicil.h does not declare"
        );
        n += 1;
    }
    assert!(n >= 15, "only {n} bindings found");
}

#[test]
fn fortran_derived_types_match_the_c_structs() {
    let (h, f) = sources();
    let c = c_structs(&h);
    let ft = fortran_types(&f);
    assert_eq!(ft.len(), 5, "{:?}", ft.keys());
    for (name, fields) in &ft {
        let cf = c.get(name).unwrap_or_else(|| panic!("no C struct {name}"));
        assert_eq!(
            fields, cf,
            "Fortran type for {name} differs from the C struct"
        );
    }
}
