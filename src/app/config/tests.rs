//! Parsing, override and validation tests of the case schema.

use super::*;

const PULSE: &str = r#"
name = "pulse"
[mesh]
domain = [[0.0, 0.0], [1.0, 1.0]]
cells = [8, 8]
periodic = ["x", "y"]
[time]
dt = 0.1
t_end = 1.0
[transport]
velocity = [1.0, 1.0]
"#;

#[test]
fn size_products_are_checked_and_name_the_key() {
    let p = Path::new("x.toml");
    let lattice = "particles.layout=lattice";
    let study = "convergence={levels = 8, k = [1]}";
    for (sets, key) in [
        // 2^32 · 2^32 wraps to 0 in 64-bit arithmetic
        (&["mesh.cells=[4294967296,4294967296]"][..], "mesh.cells"),
        (&["mesh.cells=[9223372036854775807,2]"], "mesh.cells"),
        // the rectangles fit, the four triangles of each do not
        (
            &[
                "mesh.cells=[4611686018427387904,1]",
                "mesh.diagonal=crossed",
            ],
            "mesh.cells",
        ),
        (
            &["particles.per_cell=9223372036854775807"],
            "particles.per_cell",
        ),
        (&["particles.per_cell=70000000"], "particles.per_cell"),
        (
            &[lattice, "particles.lattice=[4294967296,4294967296]"],
            "particles.lattice",
        ),
        (
            &[lattice, "particles.lattice=[70000,70000]"],
            "particles.lattice",
        ),
        // 2^7 · [1e6, 40] rectangles, 2^7 · 2^7 · 60² lattice points
        (&[study, "mesh.cells=[1000000,40]"], "convergence.levels"),
        (
            &[study, lattice, "particles.lattice=[4000,4000]"],
            "convergence.levels",
        ),
    ] {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let c = parse_case(p, PULSE, &sets).unwrap();
        let e = validate(p, &c).unwrap_err().to_string();
        assert!(e.contains(&format!("`{key}`")), "{sets:?}: {e}");
    }
    // the same keys at sizes that fit pass
    let sets = [study.to_string(), lattice.to_string()];
    validate(p, &parse_case(p, PULSE, &sets).unwrap()).unwrap();
}

#[test]
fn ordering_defaults_by_mesh_kind_and_hashes_as_before() {
    use crate::app::run::case_hash;
    use crate::linalg::Ordering;
    let p = Path::new("x.toml");
    let gmsh = PULSE.replace(
        "domain = [[0.0, 0.0], [1.0, 1.0]]\ncells = [8, 8]\nperiodic = [\"x\", \"y\"]",
        "file = \"square.msh\"",
    );
    let case = |text: &str, ordering: Option<&str>| {
        let sets: Vec<String> = ordering
            .map(|o| format!("solver.ordering=\"{o}\""))
            .into_iter()
            .collect();
        parse_case(p, text, &sets).unwrap()
    };
    let structured = case(PULSE, None);
    let unstructured = case(&gmsh, None);
    assert!(unstructured.mesh.file.is_some());
    assert_eq!(
        structured.solver.ordering_for(&structured.mesh),
        Ordering::NestedDissection
    );
    assert_eq!(
        unstructured.solver.ordering_for(&unstructured.mesh),
        Ordering::Metis
    );
    for text in [PULSE, gmsh.as_str()] {
        for (o, want) in [
            ("nested-dissection", Ordering::NestedDissection),
            ("metis", Ordering::Metis),
            ("amd", Ordering::Amd),
        ] {
            let c = case(text, Some(o));
            assert_eq!(c.solver.ordering_for(&c.mesh), want);
        }
    }
    // the hash is that of the ordering in effect, absent when geometric: a structured
    // case hashes as before the key existed, with or without it
    assert_eq!(
        case_hash(&case(PULSE, Some("nested-dissection"))),
        case_hash(&structured)
    );
    assert_ne!(
        case_hash(&case(PULSE, Some("metis"))),
        case_hash(&structured)
    );
    // a Gmsh case without the key runs METIS: not the trajectory of one that runs the
    // geometric order (as Gmsh cases did before this default)
    assert_eq!(
        case_hash(&case(&gmsh, Some("metis"))),
        case_hash(&unstructured)
    );
    assert_ne!(
        case_hash(&case(&gmsh, Some("nested-dissection"))),
        case_hash(&unstructured)
    );
}

#[test]
fn parses_and_overrides() {
    let p = Path::new("x.toml");
    let c = parse_case(
        p,
        PULSE,
        &["mesh.cells=[16,16]".into(), "mesh.diagonal=crossed".into()],
    )
    .unwrap();
    assert_eq!(c.mesh.cells, Some([16, 16]));
    assert_eq!(c.mesh.diagonal, Some(Diagonal::Crossed));
    validate(p, &c).unwrap();
}

#[test]
fn unknown_key_names_line_and_key() {
    let text = PULSE.replace("cells = [8, 8]", "cels = [8, 8]");
    let e = parse_case(Path::new("x.toml"), &text, &[])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("x.toml:5") && e.contains("cels") && e.contains("[mesh]"),
        "{e}"
    );
    assert!(!e.contains('\n'));
}

#[test]
fn bad_values_name_the_key() {
    let p = Path::new("x.toml");
    for (set, key) in [
        ("time.dt=-1.0", "time.dt"),
        ("discretisation.k=4", "discretisation.k"),
        ("mesh.cells=[0,4]", "mesh.cells"),
    ] {
        let c = parse_case(p, PULSE, &[set.into()]).unwrap();
        let e = validate(p, &c).unwrap_err().to_string();
        assert!(e.contains(key), "{e}");
    }
    let e = parse_case(p, PULSE, &["mesh.foo=1".into()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("foo"), "{e}");
}

const TWO_PHASE: &str = r#"
name = "tp"
model = "two_phase"
[mesh]
domain = [[0.0, 0.0], [2.0, 1.0]]
cells = [8, 4]
[time]
dt = 0.1
t_end = 1.0
[fluid]
rho_light = 1.0
rho_heavy = 3.0
nu = 0.01
gravity = [0.0, -1.0]
[interface]
y0 = 0.5
amplitude = 0.05
wavelength = 2.0
"#;

/// The case `TWO_PHASE` with `[interface]` replaced by `[initial] heavy_boxes = boxes`.
fn with_boxes(boxes: &str) -> String {
    let start = TWO_PHASE.find("[interface]").unwrap();
    format!("{}[initial]\nheavy_boxes = {boxes}\n", &TWO_PHASE[..start])
}

#[test]
fn two_phase_tables_are_an_enum_of_the_model() {
    let p = Path::new("x.toml");
    let c = parse_case(p, TWO_PHASE, &[]).unwrap();
    validate(p, &c).unwrap();
    let t = c.two_phase_tables().unwrap();
    assert!(matches!(t.layout, InitialLayout::Interface(_)));
    assert_eq!(
        t.fluid.viscosity().unwrap(),
        crate::flow::two_phase::Viscosity::Kinematic(0.01)
    );
    assert!(c.transport_table().is_err());
    // the layout decides the side of the heavy fluid
    let above = InitialLayout::Interface(c.interface.as_ref().unwrap());
    assert!(above.is_heavy([0.3, 0.9]) && !above.is_heavy([0.3, 0.1]));
    let c = parse_case(p, TWO_PHASE, &["interface.heavy=\"below\"".into()]).unwrap();
    validate(p, &c).unwrap();
    let below = InitialLayout::Interface(c.interface.as_ref().unwrap());
    assert!(!below.is_heavy([0.3, 0.9]) && below.is_heavy([0.3, 0.1]));
    // boxes: heavy inside any box, boundary included
    let c = parse_case(
        p,
        &with_boxes("[[[0.0, 0.0], [0.5, 1.0]], [[1.5, 0.0], [2.0, 0.25]]]"),
        &[],
    )
    .unwrap();
    validate(p, &c).unwrap();
    let t = c.two_phase_tables().unwrap();
    assert!(matches!(t.layout, InitialLayout::HeavyBoxes(b) if b.len() == 2));
    for (x, heavy) in [
        ([0.25, 0.5], true),
        ([0.5, 1.0], true),
        ([0.75, 0.5], false),
        ([1.75, 0.2], true),
        ([1.75, 0.3], false),
    ] {
        assert_eq!(t.layout.is_heavy(x), heavy, "{x:?}");
    }
    // per-phase viscosity
    let sets = [
        "fluid={rho_light = 1.0, rho_heavy = 3.0, mu_light = 0.5, mu_heavy = 2.0, gravity = [0.0, -1.0]}"
            .to_string(),
    ];
    let c = parse_case(p, TWO_PHASE, &sets).unwrap();
    validate(p, &c).unwrap();
    assert_eq!(
        c.two_phase_tables().unwrap().fluid.viscosity().unwrap(),
        crate::flow::two_phase::Viscosity::PerPhase {
            rho_light: 1.0,
            mu_light: 0.5,
            rho_heavy: 3.0,
            mu_heavy: 2.0
        }
    );
}

#[test]
fn invalid_combinations_name_the_key() {
    let p = Path::new("x.toml");
    let fluid = |extra: &str| {
        format!("fluid={{rho_light = 1.0, rho_heavy = 3.0, gravity = [0.0, -1.0]{extra}}}")
    };
    let cases: Vec<(String, Vec<String>, &str)> = vec![
        (TWO_PHASE.into(), vec!["fluid.mu_light=0.1".into(), "fluid.mu_heavy=0.3".into()], "fluid.mu_light"),
        (TWO_PHASE.into(), vec!["fluid.mu_heavy=0.3".into()], "fluid.mu_heavy"),
        (TWO_PHASE.into(), vec![fluid(", mu_light = 0.1")], "fluid.mu_heavy"),
        (TWO_PHASE.into(), vec![fluid(", mu_heavy = 0.1")], "fluid.mu_light"),
        (TWO_PHASE.into(), vec![fluid("")], "fluid.nu"),
        (TWO_PHASE.into(), vec![fluid(", mu_light = 0.0, mu_heavy = 1.0")], "fluid.mu_light"),
        (TWO_PHASE.into(), vec![fluid(", mu_light = 1.0, mu_heavy = -1.0")], "fluid.mu_heavy"),
        (
            TWO_PHASE.into(),
            vec!["fluid={rho_light = 2.0, rho_heavy = 2.0, mu_light = 1.0, mu_heavy = 3.0, gravity = [0.0, -1.0]}".into()],
            "fluid.mu_heavy",
        ),
        (TWO_PHASE.into(), vec!["fluid.nu=0.0".into(), "two_phase.inertia=false".into()], "fluid.nu"),
        (TWO_PHASE.into(), vec!["initial={heavy_boxes = [[[0.0, 0.0], [1.0, 1.0]]]}".into()], "initial"),
        (TWO_PHASE.into(), vec!["transport={velocity = [1.0, 0.0]}".into()], "transport"),
        (with_boxes("[[[0.0, 0.0], [2.5, 1.0]]]"), vec![], "initial.heavy_boxes"),
        (with_boxes("[[[-0.1, 0.0], [1.0, 1.0]]]"), vec![], "initial.heavy_boxes"),
        (with_boxes("[[[1.0, 0.0], [0.5, 1.0]]]"), vec![], "initial.heavy_boxes"),
        (with_boxes("[]"), vec![], "initial.heavy_boxes"),
        (PULSE.into(), vec!["fluid={rho_light = 1.0, rho_heavy = 3.0, nu = 0.1, gravity = [0.0, -1.0]}".into()], "fluid"),
        (PULSE.into(), vec!["interface={y0 = 0.5, amplitude = 0.0, wavelength = 1.0}".into()], "interface"),
        (
            TWO_PHASE.into(),
            vec!["particles.min_per_cell=20".into(), "particles.max_per_cell=10".into()],
            "particles.max_per_cell",
        ),
    ];
    for (text, sets, key) in cases {
        let c = parse_case(p, &text, &sets).unwrap();
        let e = validate(p, &c).unwrap_err().to_string();
        assert!(e.contains(&format!("key `{key}`")), "{sets:?}: {e}");
        assert!(!e.contains('\n'), "{e}");
    }
    // an unknown side is a schema error naming the key
    let e = parse_case(
        p,
        &TWO_PHASE.replace("wavelength = 2.0", "wavelength = 2.0\nheavy = \"sideways\""),
        &[],
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("sideways") && e.contains("heavy"), "{e}");
}

const PULSE_3D: &str = r#"
name = "pulse_3d"
[mesh]
domain = [[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]
cells = [2, 3, 4]
periodic = ["x", "z"]
[particles]
layout = "lattice"
lattice = [10, 15, 20]
[time]
dt = 0.1
t_end = 1.0
[transport]
velocity = [1.0, 0.5, 0.25]
[convergence]
levels = 3
k = [1, 2]
"#;

#[test]
fn a_3d_mesh_makes_a_3d_case() {
    let p = Path::new("x.toml");
    let c = load_case_3d(p, PULSE_3D, &[]).unwrap().expect("3D");
    assert_eq!(c.mesh.cells, [2, 3, 4]);
    assert_eq!(c.mesh.periodic_flags(), [true, false, true]);
    assert_eq!(c.mesh.num_tetrahedra(), Some(6 * 24));
    assert_eq!(c.num_particles(), Some(3000));
    let r = c.refined(2, 2).unwrap();
    assert_eq!(
        (r.mesh.cells, r.particles.lattice),
        ([8, 12, 16], [40, 60, 80])
    );
    assert_eq!((r.discretisation.k, r.time.dt), (2, 0.025));
    // an override can make the case 3D, and a 2D case is not one
    assert!(load_case_3d(p, PULSE, &[]).unwrap().is_none());
    let sets = [
        "mesh.domain=[[0.0,0.0,0.0],[1.0,1.0,1.0]]".to_string(),
        "mesh.cells=[2,2,2]".into(),
    ];
    let table = raw_table(PULSE, &sets).unwrap();
    assert_eq!(mesh_dimension(&table, true), 3);
    // a Stokes study's cells are levels, not directions
    let levels = toml::from_str("[mesh]\ncells = [4, 8, 16]").unwrap();
    assert_eq!(mesh_dimension(&levels, false), 2);
    assert_eq!(mesh_dimension(&levels, true), 3);
}

#[test]
fn bad_3d_meshes_name_the_key() {
    let p = Path::new("x.toml");
    let domain = "domain = [[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]";
    for (text, key) in [
        (
            PULSE_3D.replace(domain, "domain = [[0.0, 0.0], [1.0, 2.0, 3.0]]"),
            "mesh.domain",
        ),
        (
            PULSE_3D.replace(domain, "domain = [[0.0, 0.0, 0.0]]"),
            "mesh.domain",
        ),
        (
            PULSE_3D.replace(domain, "domain = [[0.0, 0.0, 0.0], [1.0, 2.0, -3.0]]"),
            "mesh.domain",
        ),
        (
            PULSE_3D.replace("cells = [2, 3, 4]", "cells = [2, 3]"),
            "mesh.cells",
        ),
        (
            PULSE_3D.replace("cells = [2, 3, 4]", "cells = [2, 3, 4, 5]"),
            "mesh.cells",
        ),
        (
            PULSE_3D.replace("cells = [2, 3, 4]", "cells = [2, 0, 4]"),
            "mesh.cells",
        ),
        (
            PULSE_3D.replace("cells = [2, 3, 4]", "cells = [2000, 2000, 2000]"),
            "mesh.cells",
        ),
        (
            PULSE_3D.replace("[mesh]", "[mesh]\ndiagonal = \"crossed\""),
            "mesh.diagonal",
        ),
        (
            PULSE_3D.replace("[mesh]", "[mesh]\nfile = \"a.msh\""),
            "mesh.file",
        ),
        (
            PULSE_3D.replace("name = \"pulse_3d\"", "name = \"x\"\nmodel = \"two_phase\""),
            "two_phase.zeta_density",
        ),
        (
            format!(
                "{}[two_phase]\nzeta_density = 100.0\n",
                PULSE_3D.replace("name = \"pulse_3d\"", "name = \"x\"\nmodel = \"two_phase\"")
            ),
            "transport",
        ),
        (
            format!("{PULSE_3D}[boundaries]\nleft = \"no_slip\"\n"),
            "boundaries",
        ),
        (
            PULSE_3D.replace("layout = \"lattice\"", "min_per_cell = 4"),
            "particles.min_per_cell",
        ),
        (
            PULSE_3D.replace("lattice = [10, 15, 20]", "lattice = [10, 0, 20]"),
            "particles.lattice",
        ),
        (
            PULSE_3D.replace("levels = 3", "levels = 9"),
            "convergence.levels",
        ),
        (
            PULSE_3D.replace("levels = 3", "levels = 8"),
            "convergence.levels",
        ),
    ] {
        let e = load_case_3d(p, &text, &[]).unwrap_err().to_string();
        assert!(e.contains(key), "{key}: {e}");
        assert!(!e.contains('\n'), "{e}");
    }
    // the type errors of serde name the key and the line
    let text = PULSE_3D.replace("velocity = [1.0, 0.5, 0.25]", "velocity = [1.0, 0.5]");
    let e = load_case_3d(p, &text, &[]).unwrap_err().to_string();
    assert!(e.contains("velocity") && e.contains("[transport]"), "{e}");
    let text = PULSE_3D.replace("periodic = [\"x\", \"z\"]", "periodic = [\"x\", \"w\"]");
    let e = load_case_3d(p, &text, &[]).unwrap_err().to_string();
    assert!(e.contains("periodic"), "{e}");
}
