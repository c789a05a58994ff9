//! The statements behind [`StateStore`] for [`PgStore`].

use super::{db, get, PgStore, NOTIFY_CHANNEL};
use crate::keypoints::{validate_borrows, ClassDef};
use crate::store::backend::{
    ExemplarChange, ExemplarDoc, ModelDoc, ModelVersions, OutcomeDoc, StateStore,
};
use crate::store::model_store::parse_json;
use crate::store::{validate_name, StoreError};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Writes a model's row at `version` inside `tx` and queues its notification, which the
/// listeners receive when (and only if) the transaction commits.
async fn publish_model(
    tx: &deadpool_postgres::Transaction<'_>,
    class: &str,
    task: &str,
    version: i64,
    body: &str,
) -> Result<(), StoreError> {
    tx.execute(
        "INSERT INTO task_models (class, task, version, body) VALUES ($1, $2, $3, $4)
         ON CONFLICT (class, task) DO UPDATE
         SET version = excluded.version, body = excluded.body, committed_at = now()",
        &[&class, &task, &version, &body],
    )
    .await
    .map_err(db("store a model"))?;
    let payload = format!("{class}/{task}@{version}");
    tx.execute("SELECT pg_notify($1, $2)", &[&NOTIFY_CHANNEL, &payload])
        .await
        .map_err(db("notify the replicas"))?;
    Ok(())
}

/// The pseudo path a database row is named by in errors (`postgres:task_models/cup/pour`).
fn row_path(table: &str, key: &[&str]) -> PathBuf {
    PathBuf::from(format!("postgres:{table}/{}", key.join("/")))
}

/// A document's bytes as the text column holds them.
fn text_of(path: &Path, bytes: &[u8]) -> Result<String, StoreError> {
    String::from_utf8(bytes.to_vec()).map_err(|e| StoreError::Invalid {
        path: path.to_path_buf(),
        why: format!("not UTF-8 JSON: {e}"),
    })
}

fn json_text<T: serde::Serialize>(path: &Path, value: &T) -> Result<String, StoreError> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| StoreError::Serialise {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    text.push('\n');
    Ok(text)
}

impl PgStore {
    /// One stored outcome by id (what a notification names), `None` if it is not stored.
    pub fn outcome(&self, id: &str) -> Result<Option<OutcomeDoc>, StoreError> {
        validate_name(id)?;
        let id = id.to_string();
        let pool = self.pool();
        self.block(async move {
            let client = get(&pool).await?;
            let row = client
                .query_opt(
                    "SELECT id, reported_unix_s, body FROM outcomes WHERE id = $1",
                    &[&id],
                )
                .await
                .map_err(db("read an outcome"))?;
            Ok(row.map(|r| OutcomeDoc {
                id: r.get(0),
                reported_unix_s: r.get(1),
                text: r.get::<_, String>(2).into_bytes(),
            }))
        })
    }
}

impl StateStore for PgStore {
    fn location(&self) -> String {
        self.config().location()
    }

    fn is_shared(&self) -> bool {
        true
    }

    fn classes(&self) -> Result<BTreeMap<String, ClassDef>, StoreError> {
        let pool = self.pool();
        let rows: Vec<(String, String)> = self.block(async move {
            let client = get(&pool).await?;
            let rows = client
                .query("SELECT name, body FROM classes ORDER BY name", &[])
                .await
                .map_err(db("read the class definitions"))?;
            Ok(rows.iter().map(|r| (r.get(0), r.get(1))).collect())
        })?;
        let mut classes = BTreeMap::new();
        for (name, body) in rows {
            let path = row_path("classes", &[&name]);
            let class: ClassDef = parse_json(&path, body.as_bytes())?;
            if class.name != name {
                return Err(StoreError::Invalid {
                    path,
                    why: format!("row is named {name:?} but defines class {:?}", class.name),
                });
            }
            class.validate().map_err(|e| StoreError::Invalid {
                path: path.clone(),
                why: e.to_string(),
            })?;
            classes.insert(name, class);
        }
        validate_borrows(&classes).map_err(|(name, e)| StoreError::Invalid {
            path: row_path("classes", &[&name]),
            why: e.to_string(),
        })?;
        Ok(classes)
    }

    fn put_class(&self, class: &ClassDef) -> Result<(), StoreError> {
        validate_name(&class.name)?;
        let path = row_path("classes", &[&class.name]);
        class.validate().map_err(|e| StoreError::Invalid {
            path: path.clone(),
            why: e.to_string(),
        })?;
        let (name, body) = (class.name.clone(), json_text(&path, class)?);
        let pool = self.pool();
        self.block(async move {
            let client = get(&pool).await?;
            client
                .execute(
                    "INSERT INTO classes (name, body) VALUES ($1, $2)
                     ON CONFLICT (name) DO UPDATE SET body = excluded.body",
                    &[&name, &body],
                )
                .await
                .map_err(db("store a class definition"))?;
            Ok(())
        })
    }

    fn exemplar_ids(&self, class: &str, task: &str) -> Result<Vec<String>, StoreError> {
        validate_name(class)?;
        validate_name(task)?;
        let (class, task) = (class.to_string(), task.to_string());
        let pool = self.pool();
        self.block(async move {
            let client = get(&pool).await?;
            let rows = client
                .query(
                    "SELECT id FROM exemplars WHERE class = $1 AND task = $2 ORDER BY id",
                    &[&class, &task],
                )
                .await
                .map_err(db("list exemplars"))?;
            Ok(rows.iter().map(|r| r.get(0)).collect())
        })
    }

    fn exemplar_json(&self, class: &str, task: &str, id: &str) -> Result<Vec<u8>, StoreError> {
        for name in [class, task, id] {
            validate_name(name)?;
        }
        let path = row_path("exemplars", &[class, task, id]);
        let (c, t, i) = (class.to_string(), task.to_string(), id.to_string());
        let pool = self.pool();
        let body: Option<String> = self.block(async move {
            let client = get(&pool).await?;
            let row = client
                .query_opt(
                    "SELECT body FROM exemplars WHERE class = $1 AND task = $2 AND id = $3",
                    &[&c, &t, &i],
                )
                .await
                .map_err(db("read an exemplar"))?;
            Ok(row.map(|r| r.get(0)))
        })?;
        body.map(String::into_bytes)
            .ok_or(StoreError::NotFound { path })
    }

    fn model_json(&self, class: &str, task: &str) -> Result<Option<Vec<u8>>, StoreError> {
        validate_name(class)?;
        validate_name(task)?;
        let (class, task) = (class.to_string(), task.to_string());
        let pool = self.pool();
        self.block(async move {
            let client = get(&pool).await?;
            let row = client
                .query_opt(
                    "SELECT body FROM task_models WHERE class = $1 AND task = $2",
                    &[&class, &task],
                )
                .await
                .map_err(db("read a model"))?;
            Ok(row.map(|r| r.get::<_, String>(0).into_bytes()))
        })
    }

    fn commit_model(
        &self,
        change: ExemplarChange<'_>,
        model: ModelDoc<'_>,
    ) -> Result<(), StoreError> {
        validate_name(model.class)?;
        validate_name(model.task)?;
        let path = row_path("task_models", &[model.class, model.task]);
        let body = text_of(&path, model.text)?;
        let added = match change {
            ExemplarChange::Add(e) => {
                validate_name(e.id)?;
                let at = row_path("exemplars", &[model.class, model.task, e.id]);
                Some((e.id.to_string(), text_of(&at, e.text)?))
            }
            _ => None,
        };
        let removed = match change {
            ExemplarChange::Remove(id) => Some(id.to_string()),
            _ => None,
        };
        let (class, task) = (model.class.to_string(), model.task.to_string());
        let version = i64::try_from(model.version).map_err(|_| StoreError::Invalid {
            path: path.clone(),
            why: format!("version {} does not fit a bigint", model.version),
        })?;
        let pool = self.pool();
        self.block(async move {
            let mut client = get(&pool).await?;
            let tx = client.transaction().await.map_err(db("begin a commit"))?;
            let stored = tx
                .query_opt(
                    "SELECT version FROM task_models WHERE class = $1 AND task = $2 FOR UPDATE",
                    &[&class, &task],
                )
                .await
                .map_err(db("lock a model"))?
                .map(|r| r.get::<_, i64>(0));
            if let Some(stored) = stored {
                if version != stored + 1 {
                    return Err(StoreError::Conflict(format!(
                        "model {class}/{task} is at version {stored} in the database; \
                         version {version} was built on another one (another replica wrote first)"
                    )));
                }
            }
            if let Some((id, body)) = &added {
                let n = tx
                    .execute(
                        "INSERT INTO exemplars (class, task, id, body) VALUES ($1, $2, $3, $4)
                         ON CONFLICT DO NOTHING",
                        &[&class, &task, id, body],
                    )
                    .await
                    .map_err(db("store an exemplar"))?;
                if n == 0 {
                    return Err(StoreError::Conflict(format!(
                        "exemplar {id} is already stored"
                    )));
                }
            }
            if let Some(id) = &removed {
                let n = tx
                    .execute(
                        "DELETE FROM exemplars WHERE class = $1 AND task = $2 AND id = $3",
                        &[&class, &task, id],
                    )
                    .await
                    .map_err(db("remove an exemplar"))?;
                if n == 0 {
                    return Err(StoreError::NotFound {
                        path: row_path("exemplars", &[&class, &task, id]),
                    });
                }
            }
            publish_model(&tx, &class, &task, version, &body).await?;
            tx.commit().await.map_err(db("commit a model"))?;
            Ok(())
        })
    }

    fn model_versions(&self) -> Result<ModelVersions, StoreError> {
        let pool = self.pool();
        self.block(async move {
            let client = get(&pool).await?;
            let rows = client
                .query("SELECT class, task, version FROM task_models", &[])
                .await
                .map_err(db("read the model versions"))?;
            Ok(rows
                .iter()
                .map(|r| ((r.get(0), r.get(1)), r.get::<_, i64>(2).max(0) as u64))
                .collect())
        })
    }

    fn outcomes(&self) -> Result<Vec<OutcomeDoc>, StoreError> {
        let pool = self.pool();
        self.block(async move {
            let client = get(&pool).await?;
            let rows = client
                .query(
                    "SELECT id, reported_unix_s, body FROM outcomes ORDER BY reported_unix_s, id",
                    &[],
                )
                .await
                .map_err(db("read the outcomes"))?;
            Ok(rows
                .iter()
                .map(|r| OutcomeDoc {
                    id: r.get(0),
                    reported_unix_s: r.get(1),
                    text: r.get::<_, String>(2).into_bytes(),
                })
                .collect())
        })
    }

    fn append_outcome(&self, outcome: &OutcomeDoc) -> Result<(), StoreError> {
        validate_name(&outcome.id)?;
        let body = text_of(&row_path("outcomes", &[&outcome.id]), &outcome.text)?;
        let (id, at) = (outcome.id.clone(), outcome.reported_unix_s);
        let pool = self.pool();
        self.block(async move {
            let client = get(&pool).await?;
            let n = client
                .execute(
                    "INSERT INTO outcomes (id, reported_unix_s, body) VALUES ($1, $2, $3)
                     ON CONFLICT DO NOTHING",
                    &[&id, &at, &body],
                )
                .await
                .map_err(db("store an outcome"))?;
            if n == 0 {
                return Err(StoreError::Conflict(format!(
                    "outcome {id} is already stored"
                )));
            }
            Ok(())
        })
    }

    fn put_model_set(
        &self,
        model: ModelDoc<'_>,
        exemplars: &[ExemplarDoc<'_>],
    ) -> Result<bool, StoreError> {
        validate_name(model.class)?;
        validate_name(model.task)?;
        let path = row_path("task_models", &[model.class, model.task]);
        let body = text_of(&path, model.text)?;
        let mut rows = Vec::new();
        for e in exemplars {
            validate_name(e.id)?;
            let at = row_path("exemplars", &[model.class, model.task, e.id]);
            rows.push((e.id.to_string(), text_of(&at, e.text)?));
        }
        let (class, task) = (model.class.to_string(), model.task.to_string());
        let version = i64::try_from(model.version).map_err(|_| StoreError::Invalid {
            path: path.clone(),
            why: format!("version {} does not fit a bigint", model.version),
        })?;
        let pool = self.pool();
        let changed = self.block(async move {
            let mut client = get(&pool).await?;
            let tx = client.transaction().await.map_err(db("begin an import"))?;
            let stored = tx
                .query_opt(
                    "SELECT version, body FROM task_models WHERE class = $1 AND task = $2 FOR UPDATE",
                    &[&class, &task],
                )
                .await
                .map_err(db("lock a model"))?
                .map(|r| (r.get::<_, i64>(0), r.get::<_, String>(1)));
            let ids: Vec<String> = tx
                .query(
                    "SELECT id FROM exemplars WHERE class = $1 AND task = $2 ORDER BY id",
                    &[&class, &task],
                )
                .await
                .map_err(db("list exemplars"))?
                .iter()
                .map(|r| r.get(0))
                .collect();
            let mut wanted: Vec<String> = rows.iter().map(|(id, _)| id.clone()).collect();
            wanted.sort();
            match &stored {
                Some((v, b)) if *v == version && *b == body && ids == wanted => return Ok(false),
                Some((v, b)) if *v == version && *b == body => {}
                Some((v, _)) if *v >= version => {
                    return Err(StoreError::Conflict(format!(
                        "model {class}/{task} is at version {v} in the database, \
                         newer than or as new as the imported {version} with other content"
                    )))
                }
                _ => {}
            }
            tx.execute(
                "DELETE FROM exemplars WHERE class = $1 AND task = $2",
                &[&class, &task],
            )
            .await
            .map_err(db("replace exemplars"))?;
            for (id, body) in &rows {
                tx.execute(
                    "INSERT INTO exemplars (class, task, id, body) VALUES ($1, $2, $3, $4)",
                    &[&class, &task, id, body],
                )
                .await
                .map_err(db("store an exemplar"))?;
            }
            publish_model(&tx, &class, &task, version, &body).await?;
            tx.commit().await.map_err(db("commit an import"))?;
            Ok(true)
        })?;
        Ok(changed)
    }
}
