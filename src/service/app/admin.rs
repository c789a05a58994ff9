//! The model store's calls: listing models, reading, adding and deleting exemplars (adding
//! and deleting retrain off the async workers and swap the registry).

use super::App;
use crate::service::errors::ServiceError;
use crate::service::metrics;
use crate::service::models::ModelRow;
use crate::task_model::{AddedExemplar, Exemplar, TaskModel};
use std::sync::Arc;
use std::time::Instant;

impl App {
    /// UNAVAILABLE while the database is lost: the replica serves read-only.
    fn writable(&self) -> Result<(), ServiceError> {
        if self.store_online() {
            Ok(())
        } else {
            Err(ServiceError::Unavailable(
                "the model database is unreachable: this replica serves its last models \
                 read-only; retry the upload later"
                    .into(),
            ))
        }
    }

    /// Every (class, task) the server can plan for.
    pub fn list_models(&self) -> Result<Vec<ModelRow>, ServiceError> {
        Ok(self.models()?.rows())
    }

    /// The model of one (class, task).
    pub fn model(&self, class: &str, task: &str) -> Result<ModelRow, ServiceError> {
        let models = self.models()?;
        models
            .class(class)
            .map_err(|e| ServiceError::NotFound(e.to_string()))?;
        models
            .rows()
            .into_iter()
            .find(|r| r.class == class && r.task == task)
            .ok_or_else(|| {
                ServiceError::NotFound(format!(
                    "class {} has no task {}",
                    crate::service::api::echo(class),
                    crate::service::api::echo(task)
                ))
            })
    }

    /// Validates and stores an exemplar, retrains its model off the runtime and swaps it in.
    pub async fn add_exemplar(
        self: &Arc<Self>,
        exemplar: Exemplar,
    ) -> Result<AddedExemplar, ServiceError> {
        self.models()?;
        self.writable()?;
        let app = self.clone();
        let model = format!("{}/{}", exemplar.class, exemplar.task);
        let start = Instant::now();
        let span = tracing::info_span!("retrain", model = %crate::service::api::echo(&model));
        let result = tokio::task::spawn_blocking(move || {
            let models = app.models()?;
            span.in_scope(|| models.add_exemplar(exemplar))
        })
        .await
        .map_err(ServiceError::from_join)?;
        metrics::retrain(&model, result.is_ok(), start.elapsed());
        let added = result?;
        tracing::info!(
            model = %added.model.id(),
            version = added.model.version,
            "exemplar added, model swapped in"
        );
        Ok(added)
    }

    /// One stored exemplar.
    pub fn exemplar(&self, id: &str) -> Result<Exemplar, ServiceError> {
        self.models()?.exemplar(id)
    }

    /// Removes an exemplar, retrains and swaps; returns the new model.
    pub async fn delete_exemplar(
        self: &Arc<Self>,
        id: &str,
    ) -> Result<Arc<TaskModel>, ServiceError> {
        self.models()?;
        self.writable()?;
        let app = self.clone();
        let owned = id.to_string();
        let start = Instant::now();
        let result = tokio::task::spawn_blocking(move || app.models()?.delete_exemplar(&owned))
            .await
            .map_err(ServiceError::from_join)?;
        let model = result?;
        metrics::retrain(&model.id(), true, start.elapsed());
        Ok(model)
    }
}
