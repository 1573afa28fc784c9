//! MATLAB MAT-files (level 5): variables to columns by name or through a source profile, the
//! compressed (v7) and big-endian forms, `inspect`'s listing, and the refusals (truncated,
//! v7.3/HDF5, v4, a profile naming a missing or unreadable variable, bad values), each naming
//! the file and the variable. The files are made by `common/mat5.rs`, written from the format
//! document; one hand-assembled file checks that writer against the document's layout.

mod common;

use common::mat5::{zlib_stored, Mat5};
use common::Rng;
use flexarm_ingest::campaign::load_campaign_dir;
use flexarm_ingest::inspect::inspect;
use flexarm_ingest::mat::{parse_mat, MatData};
use flexarm_ingest::{read_run, IngestError, ReadOptions, Role, SignalRule, SourceProfile};
use std::path::{Path, PathBuf};

fn deflate(b: &[u8]) -> Vec<u8> {
    miniz_oxide::deflate::compress_to_vec_zlib(b, 6)
}

struct Signals {
    t: Vec<f64>,
    tau: Vec<f64>,
    theta: Vec<f64>,
    force: Vec<f64>,
}

fn signals(n: usize, seed: u64) -> Signals {
    let mut rng = Rng(seed | 1);
    Signals {
        t: (0..n).map(|i| i as f64 * 1e-3).collect(),
        tau: (0..n).map(|_| 2.0 * rng.unit()).collect(),
        theta: (0..n).map(|_| 0.3 * rng.unit()).collect(),
        force: (0..n).map(|_| 5.0 * rng.unit()).collect(),
    }
}

/// A run as a lab would save it: `t`, `tau_cmd`, `theta`, `force`, metadata variables.
fn canonical(s: &Signals, m: Mat5) -> Mat5 {
    m.column("t", &s.t)
        .column("tau_cmd", &s.tau)
        .row("theta", &s.theta)
        .column("force", &s.force)
        .text("run_id", "step-07")
        .text("experiment", "step")
        .logical("contact", true)
        .scalar("kf", 0.03)
}

fn write(dir: &Path, name: &str, m: &Mat5) -> PathBuf {
    let p = dir.join(name);
    m.write(&p);
    p
}

fn profile(text: &str) -> SourceProfile {
    SourceProfile::parse(text, Path::new("lab.toml")).unwrap()
}

fn with_profile(p: SourceProfile) -> ReadOptions {
    ReadOptions {
        profile: Some(p),
        ..ReadOptions::default()
    }
}

fn assert_names(err: &IngestError, path: &Path, words: &[&str]) {
    let msg = err.to_string();
    assert!(
        msg.contains(&path.display().to_string()),
        "file not named: {msg}"
    );
    for w in words {
        assert!(msg.contains(w), "`{w}` not in: {msg}");
    }
}

/// `x = [1 2 3]` saved by MATLAB v6, byte by byte as the format document lays it out (its
/// Figure 1-5 with a 1x3 double): the writer of the other tests is held to this.
fn hand_made() -> Vec<u8> {
    let mut b = b"MATLAB 5.0 MAT-file, written by hand".to_vec();
    b.resize(116, b' ');
    b.extend([0; 8]);
    b.extend([0x00, 0x01, b'I', b'M']);
    b.extend([14, 0, 0, 0, 72, 0, 0, 0]); // miMATRIX, 72 bytes
    b.extend([6, 0, 0, 0, 8, 0, 0, 0, 6, 0, 0, 0, 0, 0, 0, 0]); // flags: mxDOUBLE_CLASS
    b.extend([5, 0, 0, 0, 8, 0, 0, 0, 1, 0, 0, 0, 3, 0, 0, 0]); // dims 1x3
    b.extend([1, 0, 1, 0, b'x', 0, 0, 0]); // small miINT8 name "x"
    b.extend([9, 0, 0, 0, 24, 0, 0, 0]); // miDOUBLE, 24 bytes
    for x in [1.0f64, 2.0, 3.0] {
        b.extend(x.to_le_bytes());
    }
    b
}

#[test]
fn the_writer_lays_out_bytes_as_the_format_document() {
    let by_hand = hand_made();
    let mut m = Mat5::new().row("x", &[1.0, 2.0, 3.0]);
    m.header_text = "MATLAB 5.0 MAT-file, written by hand".into();
    assert_eq!(m.bytes(), by_hand);
    let f = parse_mat(&by_hand, Path::new("x.mat")).unwrap();
    assert_eq!(f.variables.len(), 1);
    let v = &f.variables[0];
    assert_eq!((v.name.as_str(), v.class.as_str()), ("x", "double"));
    assert_eq!(v.dims, [1, 3]);
    assert_eq!(v.data, MatData::Numeric(vec![1.0, 2.0, 3.0]));
    assert_eq!(f.header, "MATLAB 5.0 MAT-file, written by hand");
}

#[test]
fn canonical_names_read_without_a_profile_in_every_form() {
    let dir = tempfile::tempdir().unwrap();
    let s = signals(500, 3);
    let forms = [
        ("plain.mat", canonical(&s, Mat5::new())),
        ("v7.mat", canonical(&s, Mat5::new().compressed(deflate))),
        (
            "stored.mat",
            canonical(&s, Mat5::new().compressed(zlib_stored)),
        ),
        ("big.mat", canonical(&s, Mat5::new().big_endian())),
        (
            "big-v7.mat",
            canonical(&s, Mat5::new().big_endian().compressed(deflate)),
        ),
    ];
    for (name, m) in &forms {
        let p = write(dir.path(), name, m);
        let run = read_run(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(
            run.column_names(),
            ["t", "tau_cmd", "theta", "force"],
            "{name}"
        );
        assert_eq!(run.t(), &s.t[..], "{name}");
        assert_eq!(run.signal(Role::TauCmd).unwrap(), &s.tau[..], "{name}");
        assert_eq!(run.signal(Role::Theta).unwrap(), &s.theta[..], "{name}");
        assert_eq!(run.signal(Role::Force).unwrap(), &s.force[..], "{name}");
        let m = run.metadata();
        assert_eq!(m["run_id"], "step-07", "{name}");
        assert_eq!(m["experiment"], "step");
        assert_eq!(m["contact"], "true");
        assert_eq!(run.meta_f64("kf"), Some(0.03));
    }
    // the compressed file is smaller than the plain one, so it really is compressed
    let size = |n: &str| std::fs::metadata(dir.path().join(n)).unwrap().len();
    assert!(size("v7.mat") < size("plain.mat"));
}

#[test]
fn matrix_columns_and_integer_classes_map_through_a_profile() {
    let dir = tempfile::tempdir().unwrap();
    let s = signals(200, 5);
    // data = [t_ms, u_counts, y]: samples down the rows, one signal per column
    let n = s.t.len();
    let mut data: Vec<f64> = s.t.iter().map(|t| t * 1000.0).collect();
    let counts: Vec<i32> = (0..n as i32).map(|i| (i * 37) % 2001 - 1000).collect();
    data.extend(counts.iter().map(|c| *c as f64));
    data.extend(&s.theta);
    let m = Mat5::new()
        .double("data", n, 3, &data)
        .int32("enc", &counts)
        .double_as_int16("step", &vec![1i16; n])
        .scalar("gain", 2.5)
        .structure("setup");
    let p = write(dir.path(), "lab.mat", &m);
    let prof = profile(
        r#"
name = "lab-rig"
time_column = "data_1"
time_scale = 0.001
[metadata]
rig = "lab"
[[map]]
column = "data_2"
role = "tau_cmd"
scale = 0.001
[[map]]
column = "data_3"
role = "theta"
[[map]]
column = "enc"
name = "encoder"
"#,
    );
    let run = read_run(&p, &with_profile(prof)).unwrap();
    assert_eq!(
        run.column_names(),
        ["t", "tau_cmd", "theta", "encoder", "step"]
    );
    for (a, b) in run.t().iter().zip(&s.t) {
        assert!((a - b).abs() < 1e-15, "{a} vs {b}");
    }
    let tau: Vec<f64> = counts.iter().map(|c| 0.001 * *c as f64).collect();
    assert_eq!(run.signal(Role::TauCmd).unwrap(), &tau[..]);
    assert_eq!(run.signal(Role::Theta).unwrap(), &s.theta[..]);
    let enc: Vec<f64> = counts.iter().map(|c| *c as f64).collect();
    assert_eq!(run.column("encoder").unwrap(), &enc[..]);
    assert_eq!(run.column("step").unwrap(), &vec![1.0; n][..]);
    let meta = run.metadata();
    assert_eq!(meta["rig"], "lab");
    assert_eq!(meta["source_profile"], "lab-rig");
    assert_eq!(meta["gain"], "2.5");
    assert_eq!(meta["run_id"], "lab", "the file stem");
}

#[test]
fn the_sample_rate_can_stand_for_the_time() {
    let dir = tempfile::tempdir().unwrap();
    let s = signals(100, 9);
    let m = Mat5::new()
        .scalar("fs", 500.0)
        .column("u", &s.tau)
        .column("y", &s.force);
    let p = write(dir.path(), "rate.mat", &m);
    let map = "[[map]]\ncolumn = 'u'\nrole = 'tau_cmd'\n[[map]]\ncolumn = 'y'\nrole = 'force'\n";
    for head in ["sample_rate_variable = 'fs'", "sample_rate_hz = 500.0"] {
        let prof = profile(&format!("name = 'r'\n{head}\n{map}"));
        let run = read_run(&p, &with_profile(prof)).unwrap();
        assert_eq!(run.len(), 100);
        assert_eq!(run.t()[0], 0.0);
        assert_eq!(run.t()[50], 0.1, "{head}");
        assert_eq!(run.signal(Role::Force).unwrap(), &s.force[..]);
    }
    // without a profile, a scalar sample_period_s gives the clock
    let m = Mat5::new()
        .scalar("sample_period_s", 0.002)
        .column("tau_cmd", &s.tau)
        .column("force", &s.force);
    let p = write(dir.path(), "period.mat", &m);
    let run = read_run(&p, &ReadOptions::default()).unwrap();
    assert_eq!(run.t()[3], 3.0 * 0.002);
    assert_eq!(run.sample_period_s(), Some(0.002));
}

#[test]
fn inspect_lists_every_variable_with_class_dims_and_role() {
    let dir = tempfile::tempdir().unwrap();
    let s = signals(50, 1);
    let mut data = s.tau.clone();
    data.extend(&s.theta);
    let m = Mat5::new()
        .compressed(deflate)
        .column("t", &s.t)
        .double("data", 50, 2, &data)
        .column("force", &s.force)
        .complex("z", &[1.0, 2.0], &[0.5, 0.5])
        .structure("setup")
        .text("run_id", "x1");
    let p = write(dir.path(), "look.mat", &m);
    let r = inspect(&p, None).unwrap();
    assert_eq!(r.format, "mat");
    let names: Vec<&str> = r.items.iter().map(|i| i.name.as_str()).collect();
    assert_eq!(
        names,
        ["t", "data", "data_1", "data_2", "force", "z", "setup", "run_id"]
    );
    let item = |n: &str| r.items.iter().find(|i| i.name == n).unwrap();
    assert_eq!(item("t").role.as_deref(), Some("t"));
    assert_eq!(item("force").role.as_deref(), Some("force"));
    assert_eq!(item("force").count, 50);
    assert!((item("force").rate_hz.unwrap() - 1000.0).abs() < 1e-6);
    assert_eq!(item("data").dims.as_deref(), Some(&[50usize, 2][..]));
    assert_eq!(item("data").class.as_deref(), Some("double"));
    assert!(item("z").note.as_deref().unwrap().contains("complex"));
    assert_eq!(item("setup").class.as_deref(), Some("struct"));
    assert!(item("setup")
        .note
        .as_deref()
        .unwrap()
        .starts_with("not read"));
    assert_eq!(r.metadata["run_id"], "x1");
    assert_eq!(r.mat.as_ref().unwrap().compressed_variables, 6);
    // with a profile, the mapped columns of the matrix carry their roles
    let prof = profile(
        "name='p'\ntime_column='t'\n[[map]]\ncolumn='data_1'\nrole='tau_cmd'\n\
         [[map]]\ncolumn='data_2'\nrole='theta'\n",
    );
    let r = inspect(&p, Some(&prof)).unwrap();
    let item = |n: &str| r.items.iter().find(|i| i.name == n).unwrap().clone();
    assert_eq!(item("data_1").role.as_deref(), Some("tau_cmd"));
    assert_eq!(item("data_2").role.as_deref(), Some("theta"));
    let text = r.to_text();
    assert!(text.contains("data_2") && text.contains("struct"), "{text}");
}

#[test]
fn a_campaign_folder_takes_mat_files() {
    let dir = tempfile::tempdir().unwrap();
    for (k, seed) in [(1, 11u64), (2, 12)] {
        let s = signals(100 * k, seed);
        write(
            dir.path(),
            &format!("run{k}.mat"),
            &canonical(&s, Mat5::new()),
        );
    }
    let c = load_campaign_dir(dir.path(), &ReadOptions::default()).unwrap();
    assert_eq!(c.runs.height(), 2);
    assert_eq!(c.samples.height(), 300);
}

#[test]
fn refusals_name_the_file_and_the_place() {
    let dir = tempfile::tempdir().unwrap();
    let s = signals(20, 2);
    let opts = ReadOptions::default();
    // v7.3: HDF5 behind a 512-byte user block whose header says so
    let mut v73 = Mat5::new();
    v73.header_text =
        "MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 2024 HDF5 schema 1.00 ."
            .into();
    v73.version = 0x0200;
    let mut b = v73.bytes();
    b.resize(512, 0);
    b.extend(b"\x89HDF\r\n\x1a\n");
    b.resize(2048, 0);
    let p = dir.path().join("big.mat");
    std::fs::write(&p, &b).unwrap();
    let e = read_run(&p, &opts).unwrap_err();
    assert!(matches!(e, IngestError::MatVersion { .. }), "{e}");
    assert_names(&e, &p, &["v7.3", "HDF5", "-v7"]);
    assert_names(&inspect(&p, None).unwrap_err(), &p, &["v7.3"]);
    // v4: a binary type word first
    let p = dir.path().join("old.mat");
    let mut v4 = vec![0u8, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0];
    v4.resize(200, 0);
    std::fs::write(&p, &v4).unwrap();
    assert_names(&read_run(&p, &opts).unwrap_err(), &p, &["v4", "-v7"]);
    // empty file
    let p = dir.path().join("empty.mat");
    std::fs::write(&p, b"").unwrap();
    assert_names(&read_run(&p, &opts).unwrap_err(), &p, &["empty"]);
    // truncated in the middle of a variable (plain and compressed)
    for (name, m) in [
        ("cut.mat", canonical(&s, Mat5::new())),
        ("cut7.mat", canonical(&s, Mat5::new().compressed(deflate))),
    ] {
        let b = m.bytes();
        let p = dir.path().join(name);
        std::fs::write(&p, &b[..b.len() - 13]).unwrap();
        let e = read_run(&p, &opts).unwrap_err();
        assert_names(&e, &p, &["data element 8"]);
        assert!(e.to_string().contains("truncated"), "{e}");
    }
    // a profile naming a variable the file lacks
    let p = write(dir.path(), "ok.mat", &canonical(&s, Mat5::new()));
    let prof = profile("name='p'\ntime_column='t'\n[[map]]\ncolumn='torque'\nrole='tau_cmd'\n");
    let e = read_run(&p, &with_profile(prof)).unwrap_err();
    assert_names(&e, &p, &["torque", "profile `p`", "tau_cmd, theta, force"]);
    // ... or one that is not a signal
    let m = canonical(&s, Mat5::new()).structure("setup");
    let p = write(dir.path(), "st.mat", &m);
    let prof = profile("name='p'\ntime_column='t'\n[[map]]\ncolumn='setup'\nrole='tau_cmd'\n");
    let e = read_run(&p, &with_profile(prof)).unwrap_err();
    assert_names(&e, &p, &["variable `setup`", "struct"]);
    let prof =
        profile("name='p'\nsample_rate_variable='fs'\n[[map]]\ncolumn='tau_cmd'\nrole='tau_cmd'\n");
    let e = read_run(&p, &with_profile(prof)).unwrap_err();
    assert_names(&e, &p, &["`fs`", "kf"]);
    // a mapped variable of another length
    let m = Mat5::new()
        .column("t", &s.t)
        .column("tau_cmd", &s.tau)
        .column("theta", &s.theta[..19]);
    let p = write(dir.path(), "short.mat", &m);
    assert_names(
        &read_run(&p, &opts).unwrap_err(),
        &p,
        &["variable `theta`", "19 samples", "20"],
    );
    // NaN and time going backwards: the MATLAB index of the value
    let mut tau = s.tau.clone();
    tau[4] = f64::NAN;
    let m = Mat5::new()
        .column("t", &s.t)
        .column("tau_cmd", &tau)
        .column("force", &s.force);
    let p = write(dir.path(), "nan.mat", &m);
    assert_names(&read_run(&p, &opts).unwrap_err(), &p, &["tau_cmd(5)"]);
    let mut data = s.t.clone();
    data.swap(6, 7);
    data.extend(&s.tau);
    data.extend(&s.force);
    let m = Mat5::new().double("d", 20, 3, &data);
    let p = write(dir.path(), "back.mat", &m);
    let prof = profile(
        "name='p'\ntime_column='d_1'\n[[map]]\ncolumn='d_2'\nrole='tau_cmd'\n\
         [[map]]\ncolumn='d_3'\nrole='force'\n",
    );
    let e = read_run(&p, &with_profile(prof)).unwrap_err();
    assert_names(&e, &p, &["variable `d`", "d(8,1)", "backwards"]);
    // no time at all, and no required signals
    let m = Mat5::new()
        .column("tau_cmd", &s.tau)
        .column("theta", &s.theta);
    let p = write(dir.path(), "not.mat", &m);
    assert_names(
        &read_run(&p, &opts).unwrap_err(),
        &p,
        &["`t`", "sample_period_s"],
    );
    let m = Mat5::new().column("t", &s.t).column("u", &s.tau);
    let p = write(dir.path(), "u.mat", &m);
    assert_names(&read_run(&p, &opts).unwrap_err(), &p, &["tau_cmd"]);
    let any = ReadOptions {
        signals: SignalRule::AnyColumns,
        ..ReadOptions::default()
    };
    assert_eq!(read_run(&p, &any).unwrap().column_names(), ["t", "u"]);
    // a corrupt zlib stream
    let mut b = canonical(&s, Mat5::new().compressed(deflate)).bytes();
    b[128 + 8 + 20] ^= 0xff;
    let p = dir.path().join("zbad.mat");
    std::fs::write(&p, &b).unwrap();
    assert_names(&read_run(&p, &opts).unwrap_err(), &p, &["data element 1"]);
    // a second variable of one name
    let m = Mat5::new().column("t", &s.t).column("t", &s.t);
    let p = write(dir.path(), "twice.mat", &m);
    assert_names(
        &read_run(&p, &opts).unwrap_err(),
        &p,
        &["variable `t`", "used again"],
    );
}

/// Every cut and thousands of byte flips of valid files: an error or a table, never a panic.
#[test]
fn damaged_files_never_panic() {
    let s = signals(12, 4);
    let files = [
        canonical(&s, Mat5::new()).structure("st").bytes(),
        canonical(&s, Mat5::new().compressed(deflate)).bytes(),
        canonical(&s, Mat5::new().big_endian()).bytes(),
    ];
    let path = Path::new("damaged.mat");
    let mut rng = Rng(99);
    for b in &files {
        for cut in 0..b.len() {
            if let Ok(f) = parse_mat(&b[..cut], path) {
                // a cut on an element boundary reads the whole variables before it
                assert!(f.variables.len() < 9);
            }
        }
        for _ in 0..3000 {
            let mut d = b.clone();
            for _ in 0..1 + rng.next_u64() % 4 {
                let i = (rng.next_u64() % d.len() as u64) as usize;
                d[i] = rng.next_u64() as u8;
            }
            let _ = parse_mat(&d, path);
        }
    }
}
