//! `--free`: the parameters a fit moves, as named, or the default ones and those named with a
//! leading `+` (`--free +hub_inertia_kg_m2`).

use anyhow::{bail, Result};
use flexarm_simulate::ParamSet;

/// The names given; or, where every name is written `+NAME`, the default list
/// ([`flexarm_identify::fit::default_free`]) and those names. Mixing the two forms is
/// refused (which list was meant is not clear). `None`: the default list.
pub fn free_list(given: Option<&[String]>, params: &ParamSet) -> Result<Option<Vec<String>>> {
    let Some(given) = given else {
        return Ok(None);
    };
    let added = given.iter().filter(|n| n.starts_with('+')).count();
    if added == 0 {
        return Ok(Some(given.to_vec()));
    }
    if added != given.len() {
        bail!("--free: either every name with a leading `+` (added to the default) or none");
    }
    let mut free = flexarm_identify::fit::default_free(params);
    for n in given {
        let n = n.trim_start_matches('+');
        if !free.iter().any(|f| f == n) {
            free.push(n.to_string());
        }
    }
    Ok(Some(free))
}

#[cfg(test)]
mod tests {
    use super::*;
    use flexarm_simulate::{ArmModel, ModeSource, Rig};

    fn params() -> ParamSet {
        ArmModel::from_rig(&Rig::paper(), ModeSource::Table, None)
            .unwrap()
            .params()
    }

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn plain_names_are_the_list_and_none_is_the_default() {
        let p = params();
        assert_eq!(free_list(None, &p).unwrap(), None);
        let given = names(&["mode1_hz", "hub_inertia_kg_m2"]);
        assert_eq!(free_list(Some(&given), &p).unwrap(), Some(given));
    }

    #[test]
    fn plus_names_are_added_to_the_default_once() {
        let p = params();
        let default = flexarm_identify::fit::default_free(&p);
        assert!(default.iter().any(|n| n == "mode1_hz"));
        assert!(!default.iter().any(|n| n == "hub_inertia_kg_m2"));
        let got = free_list(Some(&names(&["+hub_inertia_kg_m2", "+mode1_hz"])), &p)
            .unwrap()
            .unwrap();
        let mut want = default.clone();
        want.push("hub_inertia_kg_m2".into());
        assert_eq!(got, want);
    }

    #[test]
    fn mixed_forms_are_refused() {
        let e = free_list(Some(&names(&["+hub_inertia_kg_m2", "mode1_hz"])), &params())
            .unwrap_err()
            .to_string();
        assert!(e.contains("--free") && e.contains('+'), "{e}");
    }
}
