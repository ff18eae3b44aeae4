//! Many precedents at once, for filling a base (benchmarks, seeding): the rows
//! [`Store::save`] writes for a precedent — the same id, structural columns, goal key and
//! retrieval keys, and the same merge of a precedent already stored — in one immediate
//! transaction instead of one per precedent. No task or plan rows: these precedents come
//! without the plans that made them, as an import without plans does.

use super::backend::on_pool;
use super::{Store, StoreError};
use crate::engine::experience::Precedent;

impl Store {
    /// Inserts `precedents` in one transaction; a precedent already stored (same id) has its
    /// `saved` counter raised, as [`Store::save`] does. Returns how many were new.
    pub async fn save_precedents(&self, precedents: &[Precedent]) -> Result<usize, StoreError> {
        Ok(on_pool!(&self.pool, |pool, d| {
            let mut tx = pool.begin_with(d.begin_write()).await?;
            let mut new = 0;
            for p in precedents {
                if super::insert_precedent((&mut *tx).into(), p).await? == 1 {
                    new += 1;
                }
            }
            tx.commit().await?;
            new
        }))
    }

    /// Closes the base's connections (waiting for them), so that its files may be removed.
    pub async fn close(&self) {
        self.retrieval.close();
        let (tx, rx) = tokio::sync::oneshot::channel();
        if self.writer.send(super::writer::Op::Close(tx)).is_ok() {
            let _ = rx.await;
        }
        self.pool.close().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::experience::precedent_id;

    fn precedent(pred: &str) -> Precedent {
        crate::store::fixture::precedent("d[p/1]", &["block"], &[], &[(pred, &[0])], "a")
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn bulk_rows_are_those_save_writes() {
        crate::store::fixture::on_every_store("b", |store, _| async move {
            let (p, q) = (precedent("p"), precedent("q"));
            assert_eq!(
                store.save_precedents(&[p.clone(), q.clone(), p.clone()]).await.unwrap(),
                2
            );
            assert_eq!(store.precedent_count().await.unwrap(), 2);
            let find = |goal_key: String, goal_keys: &'static [&'static str]| {
                let store = store.clone();
                tokio::task::spawn_blocking(move || {
                    let keys: Vec<String> = goal_keys.iter().map(|k| k.to_string()).collect();
                    let found = store.candidates(crate::store::Wanted {
                        domain: "d[p/1]",
                        goal_key: &goal_key,
                        start_key: None,
                        goal_keys: &keys,
                        limit: 16,
                    });
                    found.unwrap().iter().map(|p| (**p).clone()).collect::<Vec<_>>()
                })
            };
            assert_eq!(find(p.goal_key(), &[]).await.unwrap(), vec![p.clone()]);
            // A part of a plan is found by its keys; a whole plan by its goal's shape.
            let mut part = q.clone();
            part.label = "so that q".into();
            store.save_precedents(std::slice::from_ref(&part)).await.unwrap();
            assert_eq!(find(String::new(), &["q"]).await.unwrap(), vec![part.clone()]);
            assert_eq!(find(q.goal_key(), &["q"]).await.unwrap(), vec![q, part]);
            let saved: i64 = on_pool!(&store.pool, |pool, d| sqlx::query_scalar(
                "SELECT saved FROM precedents WHERE id = $1"
            )
            .bind(precedent_id(&p))
            .fetch_one(pool)
            .await
            .unwrap());
            assert_eq!(saved, 2);
            store.close().await;
        })
        .await;
    }
}
