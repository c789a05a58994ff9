//! Copying the run-time state between backends: `keygrasp store import` (a `models/`
//! directory into an empty database) and `export` (back out). Idempotent: a second copy finds
//! every class, model version and outcome already there and changes nothing.

use super::{model_path, model_version_of, ExemplarDoc, ModelDoc, StateStore, StoreError};

/// What a copy did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CopyReport {
    /// Class definitions written (new or changed).
    pub classes: usize,
    /// Models (with their exemplar sets) written.
    pub models: usize,
    /// Models already there at the same version and text.
    pub models_unchanged: usize,
    /// Outcomes appended.
    pub outcomes: usize,
}

/// Copies classes, every model with its exemplars, and (when `outcomes` is true) the
/// outcomes the target lacks, from `from` to `to`.
pub fn copy_state(
    from: &dyn StateStore,
    to: &dyn StateStore,
    outcomes: bool,
) -> Result<CopyReport, StoreError> {
    let mut report = CopyReport::default();
    let classes = from.classes()?;
    let existing = to.classes().unwrap_or_default();
    for class in classes.values() {
        if existing.get(&class.name) != Some(class) {
            to.put_class(class)?;
            report.classes += 1;
        }
    }
    for (name, class) in &classes {
        for task in &class.tasks {
            let Some(text) = from.model_json(name, task)? else {
                continue;
            };
            let at = std::path::Path::new(&from.location()).join(model_path(name, task));
            let version = model_version_of(&at, name, task, &text)?;
            let ids = from.exemplar_ids(name, task)?;
            let texts = ids
                .iter()
                .map(|id| from.exemplar_json(name, task, id))
                .collect::<Result<Vec<_>, _>>()?;
            let exemplars: Vec<ExemplarDoc> = ids
                .iter()
                .zip(&texts)
                .map(|(id, text)| ExemplarDoc { id, text })
                .collect();
            let model = ModelDoc {
                class: name,
                task,
                version,
                text: &text,
            };
            if to.put_model_set(model, &exemplars)? {
                report.models += 1;
            } else {
                report.models_unchanged += 1;
            }
        }
    }
    if outcomes {
        let have: std::collections::BTreeSet<String> =
            to.outcomes()?.into_iter().map(|r| r.id).collect();
        for record in from.outcomes()? {
            if !have.contains(&record.id) {
                to.append_outcome(&record)?;
                report.outcomes += 1;
            }
        }
    }
    Ok(report)
}
