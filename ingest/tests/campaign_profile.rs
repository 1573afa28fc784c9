//! Campaign tables (polars, through Arrow IPC) and source-profile validation.

mod common;

use common::random_run;
use flexarm_ingest::campaign::load_campaign_dir;
use flexarm_ingest::{
    write_csv, write_parquet, CsvWriteOptions, IngestError, Place, ReadOptions, SourceProfile,
};
use std::path::Path;

#[test]
fn campaign_has_one_row_per_run_and_every_sample_once() {
    let dir = tempfile::tempdir().unwrap();
    let runs: Vec<_> = (1..4).map(|s| random_run(s, 100 * s as usize)).collect();
    write_csv(
        &runs[0],
        &dir.path().join("a.csv"),
        &CsvWriteOptions::default(),
    )
    .unwrap();
    write_parquet(&runs[1], &dir.path().join("b.parquet")).unwrap();
    let m = flexarm_ingest::McapRun::from_table(
        &runs[2],
        1_700_000_000_000_000_000,
        &Default::default(),
    )
    .unwrap();
    flexarm_ingest::write_mcap(&m, &dir.path().join("c.mcap"), &Default::default()).unwrap();
    std::fs::write(dir.path().join("notes.md"), "lab notes").unwrap();
    let c = load_campaign_dir(dir.path(), &ReadOptions::default()).unwrap();
    assert_eq!(c.runs.height(), 3);
    assert_eq!(c.notes.len(), 1, "{:?}", c.notes);
    assert!(c.notes[0].contains("notes.md"));
    assert_eq!(c.samples.height(), 100 + 200 + 300);
    let ids = c.runs.column("run_id").unwrap().str().unwrap();
    let got: Vec<&str> = (0..ids.len()).map(|i| ids.get(i).unwrap()).collect();
    assert_eq!(got, vec!["rand-1", "rand-2", "rand-3"]);
    let n = c.runs.column("samples").unwrap().u64().unwrap();
    assert_eq!(
        (0..n.len()).map(|i| n.get(i).unwrap()).collect::<Vec<_>>(),
        vec![100, 200, 300]
    );
    let rate = c.runs.column("rate_hz").unwrap().f64().unwrap();
    for i in 0..rate.len() {
        assert!((rate.get(i).unwrap() - 1000.0).abs() < 1e-6);
    }
    let kf = c.runs.column("kf").unwrap().f64().unwrap();
    assert_eq!(kf.get(0), Some(0.03));
    // the long table holds the samples of every run in order: sum of force per run matches
    let force = c.samples.column("force").unwrap().f64().unwrap();
    let all: Vec<f64> = (0..force.len()).map(|i| force.get(i).unwrap()).collect();
    let mut off = 0;
    for r in &runs {
        let f = r.signal(flexarm_ingest::Role::Force).unwrap();
        assert_eq!(&all[off..off + f.len()], f);
        off += f.len();
    }
}

#[test]
fn broken_run_in_a_campaign_is_an_error_not_skipped() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("x.csv"), "t,tau_cmd,force\n0,1,NaN\n").unwrap();
    let e = load_campaign_dir(dir.path(), &ReadOptions::default()).unwrap_err();
    assert!(matches!(e, IngestError::NonFinite { .. }), "{e}");
}

#[test]
fn profile_errors_name_the_key() {
    let p = Path::new("bad.toml");
    let cases = [
        ("name='x'\ntime_column='t'\n[[map]]\ncolumn='v'\nrole='torque'\n", "torque"),
        ("name='x'\ntime_column='t'\ndelimiter='::'\n[[map]]\ncolumn='v'\nrole='tau_cmd'\n", "delimiter"),
        ("name='x'\ntime_column='t'\n[[map]]\ncolumn='v'\nrole='theta'\n", "tau_cmd"),
        ("name='x'\ntime_column='t'\n[metadata]\ncontact='perhaps'\n[[map]]\ncolumn='v'\nrole='tau_cmd'\n", "metadata.contact"),
        ("name='x'\ntime_column='t'\nbogus=1\n[[map]]\ncolumn='v'\nrole='tau_cmd'\n", "bogus"),
    ];
    for (text, needle) in cases {
        let e = SourceProfile::parse(text, p).unwrap_err();
        assert!(
            matches!(
                e,
                IngestError::BadConfig { .. } | IngestError::BadMetadata { .. }
            ),
            "{e}"
        );
        assert!(e.to_string().contains(needle), "{needle}: {e}");
    }
    let e = SourceProfile::parse(
        "name='x'\ntime_column='t'\n[[map]]\ncolumn='v'\nrole='torque'\n",
        p,
    )
    .unwrap_err();
    if let IngestError::BadConfig { place, .. } = e {
        assert_eq!(place, Place::Line(5), "TOML errors name the line");
    }
}
