//! `flexarm identify --report DIR` end to end on a small generated campaign: the folder holds
//! well-formed SVG figures and an index, the spectrum marks the fitted model's modes (checked
//! against the modal frequencies printed by `--json`), and a bad folder is refused before the
//! fit with a message naming it.

mod common;
use common::{flexarm, ok};

use std::path::Path;

/// Tags open and close in order (a small XML well-formedness check: no text `<` or `&`
/// unescaped, every element closed, one root).
fn assert_well_formed_xml(name: &str, text: &str) {
    let mut stack: Vec<String> = Vec::new();
    let mut rest = text.trim();
    assert!(rest.starts_with("<svg"), "{name}: does not start with <svg");
    let mut roots = 0;
    while let Some(i) = rest.find('<') {
        let text_part = &rest[..i];
        assert!(
            !text_part.contains('>'),
            "{name}: stray '>' in text {text_part:?}"
        );
        for (j, _) in text_part.match_indices('&') {
            let ent = &text_part[j..];
            assert!(
                ["&amp;", "&lt;", "&gt;", "&quot;", "&#"]
                    .iter()
                    .any(|e| ent.starts_with(e)),
                "{name}: bare & in {text_part:?}"
            );
        }
        let end = rest[i..].find('>').expect("unclosed tag") + i;
        let tag = &rest[i + 1..end];
        if let Some(close) = tag.strip_prefix('/') {
            let open = stack
                .pop()
                .unwrap_or_else(|| panic!("{name}: </{close}> unopened"));
            assert_eq!(open, close.trim(), "{name}: mismatched tags");
        } else if !tag.ends_with('/') && !tag.starts_with('?') && !tag.starts_with('!') {
            let el = tag.split_whitespace().next().unwrap().to_string();
            if stack.is_empty() {
                roots += 1;
            }
            stack.push(el);
        } else if stack.is_empty() {
            roots += 1;
        }
        rest = &rest[end + 1..];
    }
    assert!(stack.is_empty(), "{name}: unclosed {stack:?}");
    assert_eq!(roots, 1, "{name}: one root element");
}

/// The report's campaign `DIR/camp` (truth in `DIR/truth.json`).
fn generate(dir: &Path) -> std::path::PathBuf {
    let camp = dir.join("camp");
    let truth = dir.join("truth.json");
    common::generate(&camp, &truth, 11, "free_random:1,closed_loop:1", None);
    camp
}

#[test]
fn report_holds_figures_index_and_the_fitted_modes() {
    let dir = tempfile::tempdir().unwrap();
    let camp = generate(dir.path());
    let rep = dir.path().join("report");
    let out = flexarm()
        .arg("identify")
        .arg(&camp)
        .args(["--rig", "paper", "--free", "mode1_hz,mode2_hz", "--json"])
        .args(["--nelder-mead-iters", "0", "--lm-iters", "5", "--report"])
        .arg(&rep)
        .output()
        .unwrap();
    ok(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let files: Vec<String> = v["report"]["files"]
        .as_array()
        .expect("report.files")
        .iter()
        .map(|f| f.as_str().unwrap().to_string())
        .collect();
    for f in [
        "index.md",
        "index.html",
        "signals-free_random-01.svg",
        "signals-closed_loop-01.svg",
        "residuals-free_random-01.svg",
        "residuals-closed_loop-01.svg",
        "spectrum-free_random-01.svg",
    ] {
        assert!(files.iter().any(|g| g == f), "{f} missing from {files:?}");
        assert!(rep.join(f).is_file(), "{f} not written");
    }
    // Exactly the listed files (and the marker) and nothing half-written beside the folder.
    let on_disk: Vec<String> = std::fs::read_dir(&rep)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .collect();
    assert_eq!(on_disk.len(), files.len(), "{on_disk:?} vs {files:?}");
    let siblings: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-") || n.contains(".old-"))
        .collect();
    assert!(siblings.is_empty(), "{siblings:?}");
    for f in files.iter().filter(|f| f.ends_with(".svg")) {
        let text = std::fs::read_to_string(rep.join(f)).unwrap();
        assert_well_formed_xml(f, &text);
        assert!(text.contains("<polyline"), "{f}: draws nothing");
    }
    // The residual figures show the 99 % bounds and mark the feedback side.
    let resid = std::fs::read_to_string(rep.join("residuals-closed_loop-01.svg")).unwrap();
    assert!(resid.contains("99 % bound") && resid.contains("feedback side"));
    // The spectrum marks each fitted modal frequency, as `--json` reports it.
    let spec = std::fs::read_to_string(rep.join("spectrum-free_random-01.svg")).unwrap();
    let md = std::fs::read_to_string(rep.join("index.md")).unwrap();
    for k in ["mode1_hz", "mode2_hz"] {
        let hz = v["params"][k].as_f64().unwrap();
        let label = format!("{k} = {hz:.2}");
        assert!(spec.contains(&label), "spectrum lacks `{label}`");
        // Row: parameter | value | unit | initial | 95 % low | 95 % high | identifiable
        let row = table_row(&md, k).unwrap_or_else(|| panic!("index lacks the {k} row"));
        assert_eq!(row.len(), 7, "{row:?}");
        let iv = v["intervals_95"][k].as_array().unwrap();
        for (cell, want) in [
            (1, hz),
            (4, iv[0].as_f64().unwrap()),
            (5, iv[1].as_f64().unwrap()),
        ] {
            let got: f64 = row[cell].parse().unwrap();
            assert!(
                (got / want - 1.0).abs() < 1e-6,
                "{k} cell {cell}: {got} vs {want}"
            );
        }
    }
    for key in ["AIC", "BIC", "FPE", "NRMSE", "fit %", "whiteness p"] {
        assert!(md.contains(key), "index lacks {key}");
    }
    let html = std::fs::read_to_string(rep.join("index.html")).unwrap();
    assert!(html.contains("<img src=\"spectrum-free_random-01.svg\""));
    assert_eq!(
        html.matches("<table>").count(),
        html.matches("</table>").count()
    );

    // A second run replaces the earlier report whole.
    let out = flexarm()
        .arg("identify")
        .arg(&camp)
        .args(["--rig", "paper", "--free", "mode1_hz", "--lm-iters", "2"])
        .args(["--nelder-mead-iters", "0", "--report"])
        .arg(&rep)
        .output()
        .unwrap();
    ok(&out);
    let md2 = std::fs::read_to_string(rep.join("index.md")).unwrap();
    assert_eq!(table_row(&md2, "mode1_hz").unwrap().len(), 7);
    // mode2_hz is now fixed: a row of the three-column table of fixed parameters.
    assert_eq!(table_row(&md2, "mode2_hz").unwrap().len(), 3);
}

/// The cells of the first Markdown table row whose first cell is `first`.
fn table_row(md: &str, first: &str) -> Option<Vec<String>> {
    md.lines().find_map(|l| {
        let cells: Vec<String> = l
            .trim()
            .strip_prefix('|')?
            .strip_suffix('|')?
            .split('|')
            .map(|c| c.trim().to_string())
            .collect();
        (cells.first().map(String::as_str) == Some(first)).then_some(cells)
    })
}

#[test]
fn a_bad_report_folder_is_refused_before_the_fit() {
    let dir = tempfile::tempdir().unwrap();
    let camp = generate(dir.path());
    // Under a regular file, and an existing folder with other content.
    let file = dir.path().join("plain.txt");
    std::fs::write(&file, "x").unwrap();
    let busy = dir.path().join("busy");
    std::fs::create_dir(&busy).unwrap();
    std::fs::write(busy.join("keep.txt"), "mine").unwrap();
    for (bad, needle) in [
        (file.join("rep"), "plain.txt"),
        (dir.path().join("no/such/rep"), "no/such"),
        (busy.clone(), "not empty"),
    ] {
        let out = flexarm()
            .arg("identify")
            .arg(&camp)
            .args(["--rig", "paper", "--free", "mode1_hz", "--report"])
            .arg(&bad)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{} accepted", bad.display());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("--report") && err.contains(needle),
            "{}: {err}",
            bad.display()
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    assert_eq!(
        std::fs::read_to_string(busy.join("keep.txt")).unwrap(),
        "mine"
    );
}
