//! Administration of the experience base: listing, showing, deleting and pruning precedents,
//! and the versioned JSON export form (`docs/experience-format.md`) with its import.
//!
//! Precedents travel through serde: an exported precedent is its `Precedent` JSON with the
//! base's counters beside it, so fields the engine adds later (with `#[serde(default)]`)
//! are exported and imported without any change here. The structural columns are written
//! exactly as [`Store::save`] writes them.

use super::backend::{Dialect, on_pool, pg_time, text_in};
use super::contents::{PlanHalves, Text, join_plan};
use super::{Store, StoreError};
use crate::engine::budget::Budget;
use crate::engine::experience::Precedent;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// The `format` field of an export document.
pub const EXPORT_FORMAT: &str = "hiermap-experience";
/// The version of the export document this build writes and reads.
pub const EXPORT_VERSION: u64 = 1;
/// The task kinds of an exported plan.
/// The status of an imported plan that said it was solved but whose steps the validator
/// could not pass here (the record lacks its task's text, or the steps fail it).
pub const UNVERIFIED: &str = "unverified";

/// One line of the precedents list: a precedent's id, domain, size and counters.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct PrecedentSummary {
    pub id: String,
    pub domain: String,
    pub role_count: i64,
    pub column_count: i64,
    pub saved: i64,
    pub used: i64,
    pub created_at: String,
}

/// What to list: an optional domain (its full fingerprint or just its name), a page size and
/// the cursor of the page before (the last id it showed).
#[derive(Clone, Debug)]
pub struct ListQuery {
    pub domain: Option<String>,
    pub limit: u32,
    pub cursor: Option<String>,
}

/// A page of precedents in id order, and the cursor of the next page if there is one.
#[derive(Clone, Debug, Serialize, serde::Deserialize, utoipa::ToSchema)]
#[schema(as = PrecedentList)]
pub struct PrecedentPage {
    pub precedents: Vec<PrecedentSummary>,
    /// The `cursor` of the next page; null on the last.
    #[schema(required)]
    pub next_cursor: Option<String>,
}

/// A stored precedent with its counters, as the base exports it: `id`, `saved`, `used`,
/// `created_at`, then every field of the precedent as serde writes it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[schema(as = Precedent)]
pub struct StoredPrecedent {
    pub id: String,
    /// Times a plan produced it.
    pub saved: i64,
    /// Times it was reused.
    pub used: i64,
    pub created_at: String,
    #[serde(flatten)]
    pub precedent: Precedent,
}

impl StoredPrecedent {
    /// The export form.
    pub fn to_json(&self) -> Value {
        serde_json::to_value(self).expect("precedents serialise")
    }
}

/// A plan that reused a precedent.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, serde::Deserialize, utoipa::ToSchema)]
pub struct PlanUse {
    pub plan: i64,
    pub problem: String,
    pub created_at: String,
}

/// A precedent with the plans that reused it.
#[derive(Clone, Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct PrecedentDetail {
    #[serde(flatten)]
    pub stored: StoredPrecedent,
    pub used_by: Vec<PlanUse>,
}

/// Which precedents `prune` removes: those that meet *every* criterion given.
#[derive(Clone, Copy, Debug, Default)]
pub struct PruneOptions {
    /// Never reused (`used = 0`).
    pub unused: bool,
    /// Created more than this many days ago.
    pub older_than_days: Option<u32>,
    /// Outside the first N by `used` (then `saved`, then id).
    pub keep_top: Option<u32>,
}

impl PruneOptions {
    pub fn is_empty(&self) -> bool {
        !self.unused && self.older_than_days.is_none() && self.keep_top.is_none()
    }
}

/// What `prune` did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PruneReport {
    pub removed: u64,
    pub kept: i64,
}

/// A stored plan with its task, as exported. Kind and status stay text here, so that an
/// import names the place of a wrong one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct PlanRecord {
    #[schema(value_type = super::PlanKind)]
    pub kind: String,
    pub domain: String,
    pub problem: String,
    /// UTC, such as 2026-01-31T12:00:00.000Z.
    #[schema(pattern = r"^[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}(\.[0-9]+)?Z$")]
    pub created_at: String,
    /// A finished plan's status (never queued or running).
    #[schema(value_type = super::Status)]
    pub status: String,
    pub length: i64,
    pub planning_ms: f64,
    pub reused: bool,
    /// The plan JSON as the base keeps it.
    #[schema(value_type = crate::engine::plan::Plan)]
    pub body: Value,
}

/// An export document: precedents with counters and, optionally, plans.
#[derive(Clone, Debug)]
pub struct ExperienceDoc {
    pub exported_at: Option<String>,
    pub precedents: Vec<StoredPrecedent>,
    pub plans: Option<Vec<PlanRecord>>,
    /// Precedents whose id in the file was not the id of their structure: (file id, id).
    pub rekeyed: Vec<(String, String)>,
}

/// A malformed export document; the message starts with the JSON path of the fault.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct FormatError(pub String);

/// What `import` did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ImportReport {
    /// Precedents new to the base.
    pub imported: usize,
    /// Precedents already present, whose counters were added.
    pub merged: usize,
    pub plans_added: usize,
    /// Plans already present (same task and body), skipped.
    pub plans_present: usize,
}

impl ExperienceDoc {
    /// The document as JSON.
    pub fn to_json(&self) -> Value {
        let mut m = Map::new();
        m.insert("format".into(), Value::String(EXPORT_FORMAT.into()));
        m.insert("version".into(), Value::from(EXPORT_VERSION));
        if let Some(at) = &self.exported_at {
            m.insert("exported_at".into(), Value::String(at.clone()));
        }
        m.insert(
            "precedents".into(),
            Value::Array(self.precedents.iter().map(StoredPrecedent::to_json).collect()),
        );
        if let Some(plans) = &self.plans {
            m.insert(
                "plans".into(),
                serde_json::to_value(plans).expect("plan records serialise"),
            );
        }
        Value::Object(m)
    }

    /// Reads and checks an export document. Every precedent's id is recomputed from its
    /// structure; a different id in the file is recorded in `rekeyed`.
    pub fn parse(text: &str) -> Result<Self, FormatError> {
        Self::parse_in(text, &Budget::unlimited())
    }

    /// [`ExperienceDoc::parse`] with the checking of its plans under `budget`: a plan the
    /// validator has not passed when the budget is spent is kept `unverified`.
    pub fn parse_in(text: &str, budget: &Budget) -> Result<Self, FormatError> {
        let err = |path: &str, msg: String| FormatError(format!("{path}: {msg}"));
        let root: Value = serde_json::from_str(text).map_err(|e| err("$", format!("not JSON: {e}")))?;
        let Value::Object(root) = root else {
            return Err(err("$", "expected an object".into()));
        };
        match root.get("format") {
            Some(Value::String(f)) if f == EXPORT_FORMAT => {}
            Some(Value::String(f)) => {
                return Err(err("$.format", format!("expected \"{EXPORT_FORMAT}\", found \"{f}\"")));
            }
            Some(_) => return Err(err("$.format", "expected a string".into())),
            None => return Err(err("$.format", format!("missing (expected \"{EXPORT_FORMAT}\")"))),
        }
        match root.get("version") {
            Some(v) if v.as_u64() == Some(EXPORT_VERSION) => {}
            Some(v) if v.as_u64().is_some() => {
                return Err(err(
                    "$.version",
                    format!("this hiermap reads version {EXPORT_VERSION}; the file is version {v}"),
                ));
            }
            Some(_) => return Err(err("$.version", "expected an integer".into())),
            None => return Err(err("$.version", "missing".into())),
        }
        let exported_at = match root.get("exported_at") {
            None | Some(Value::Null) => None,
            Some(Value::String(s)) => Some(s.clone()),
            Some(_) => return Err(err("$.exported_at", "expected a string".into())),
        };
        let entries = match root.get("precedents") {
            Some(Value::Array(a)) => a,
            Some(_) => return Err(err("$.precedents", "expected an array".into())),
            None => return Err(err("$.precedents", "missing".into())),
        };
        let mut precedents = Vec::with_capacity(entries.len());
        let mut rekeyed = vec![];
        for (i, entry) in entries.iter().enumerate() {
            let at = format!("$.precedents[{i}]");
            if !entry.is_object() {
                return Err(err(&at, "expected an object".into()));
            }
            let meta: Meta = typed(entry, &at)?;
            let precedent: Precedent = typed(entry, &at)?;
            // Every index and count against the precedent's own roles, effects and columns:
            // the replay of an imported precedent reads nothing it has not checked.
            precedent
                .check()
                .map_err(|f| FormatError(format!("{}: {}", path_below(&at, &f.path), f.message)))?;
            let id = crate::engine::experience::structure_id(&precedent);
            if let Some(file_id) = meta.id
                && file_id != id
            {
                rekeyed.push((file_id, id.clone()));
            }
            let counter = |n: u64, name: &str| {
                i64::try_from(n).map_err(|_| err(&format!("{at}.{name}"), format!("{n} is too large")))
            };
            if let Some(t) = &meta.created_at
                && !is_timestamp(t)
            {
                return Err(err(
                    &format!("{at}.created_at"),
                    format!("expected a UTC time such as 2026-01-31T12:00:00.000Z, found \"{t}\""),
                ));
            }
            precedents.push(StoredPrecedent {
                id,
                precedent,
                saved: counter(meta.saved, "saved")?,
                used: counter(meta.used, "used")?,
                created_at: meta.created_at.unwrap_or_default(),
            });
        }
        let plans = match root.get("plans") {
            None | Some(Value::Null) => None,
            Some(Value::Array(a)) => Some(
                a.iter()
                    .enumerate()
                    .map(|(i, p)| {
                        let at = format!("$.plans[{i}]");
                        let r: PlanRecord = typed(p, &at)?;
                        // A NUL is no character of a task, and PostgreSQL's text cannot hold one.
                        for (field, text) in [("domain", &r.domain), ("problem", &r.problem)] {
                            if text.contains('\0') {
                                return Err(err(&format!("{at}.{field}"), "holds a NUL character (U+0000)".into()));
                            }
                        }
                        if super::PlanKind::parse(&r.kind).is_none() {
                            let kinds: Vec<&str> =
                                super::PlanKind::ALL.into_iter().map(super::PlanKind::name).collect();
                            return Err(err(
                                &format!("{at}.kind"),
                                format!("expected one of {}, found \"{}\"", kinds.join(", "), r.kind),
                            ));
                        }
                        if !super::Status::parse(&r.status).is_some_and(super::Status::is_final) {
                            let finals: Vec<&str> = super::Status::ALL
                                .into_iter()
                                .filter(|s| s.is_final())
                                .map(super::Status::name)
                                .collect();
                            return Err(err(
                                &format!("{at}.status"),
                                format!("expected one of {}, found \"{}\"", finals.join(", "), r.status),
                            ));
                        }
                        // The body is what `GET /api/plans/{id}` serves: it must be a plan.
                        let body = typed::<crate::engine::plan::Plan>(&r.body, &format!("{at}.body"))?;
                        let mut r = r;
                        // A plan is solved only where the validator passed its steps: a
                        // record that says so is checked against its task when the record
                        // holds the task's text, and is otherwise kept as `unverified`.
                        if r.status == "solved" && !solves(&r, &body, budget) {
                            r.status = UNVERIFIED.into();
                        }
                        if !is_timestamp(&r.created_at) {
                            return Err(err(
                                &format!("{at}.created_at"),
                                format!(
                                    "expected a UTC time such as 2026-01-31T12:00:00.000Z, found \"{}\"",
                                    r.created_at
                                ),
                            ));
                        }
                        Ok(r)
                    })
                    .collect::<Result<Vec<_>, _>>()?,
            ),
            Some(_) => return Err(err("$.plans", "expected an array".into())),
        };
        Ok(ExperienceDoc {
            exported_at,
            precedents,
            plans,
            rekeyed,
        })
    }
}

/// The counters and id of an exported precedent (its other keys are the precedent's).
#[derive(Deserialize)]
struct Meta {
    id: Option<String>,
    #[serde(default = "one")]
    saved: u64,
    #[serde(default)]
    used: u64,
    created_at: Option<String>,
}

fn one() -> u64 {
    1
}

/// Deserialises `v` as a `T`, naming the JSON path of a fault below `at`.
fn typed<T: serde::de::DeserializeOwned>(v: &Value, at: &str) -> Result<T, FormatError> {
    serde_path_to_error::deserialize(v.clone()).map_err(|e| {
        let path = path_below(at, &e.path().to_string());
        FormatError(format!("{path}: {}", e.inner()))
    })
}

/// Does the validator pass the record's steps on its task, exactly as many as it says it has?
/// Only a PDDL task whose domain and problem the record holds as text can be checked.
fn solves(r: &PlanRecord, body: &crate::engine::plan::Plan, budget: &Budget) -> bool {
    use crate::engine::{pddl, plan::StepKind, validate};
    if r.kind != "pddl" || body.status != crate::engine::plan::PlanStatus::Solved {
        return false;
    }
    let Ok(domain) = pddl::parse_domain_in(&r.domain, budget) else {
        return false;
    };
    let Ok(problem) = pddl::parse_problem_in(&r.problem, &domain, budget) else {
        return false;
    };
    if body.steps.iter().any(|s| s.kind != StepKind::Action) {
        return false;
    }
    let steps = validate::action_steps(&body.steps);
    let Ok(report) = validate::validate_in(&domain, &problem, &steps, budget) else {
        return false;
    };
    report.valid && report.steps == steps.len() && usize::try_from(r.length) == Ok(steps.len())
}

/// `at.inner` as one JSON path (`inner` may start with an index).
fn path_below(at: &str, inner: &str) -> String {
    if inner.is_empty() || inner == "." {
        at.to_string()
    } else if inner.starts_with('[') {
        format!("{at}{inner}")
    } else {
        format!("{at}.{inner}")
    }
}

/// `YYYY-MM-DDTHH:MM:SS[.fff…]Z` (UTC), the form the base writes.
fn is_timestamp(t: &str) -> bool {
    let b = t.as_bytes();
    let num = |r: std::ops::Range<usize>, max: u32| {
        b.get(r)
            .filter(|s| s.iter().all(u8::is_ascii_digit))
            .and_then(|s| std::str::from_utf8(s).ok()?.parse::<u32>().ok())
            .is_some_and(|n| n <= max)
    };
    let month = b.get(5..7).is_some_and(|m| m != b"00");
    let day = b.get(8..10).is_some_and(|d| d != b"00");
    // A day the month has (both backends read the time as a date: PostgreSQL refuses
    // 2026-02-31, SQLite would move it to March).
    let field = |r: std::ops::Range<usize>| -> u32 {
        b.get(r)
            .and_then(|s| std::str::from_utf8(s).ok()?.parse().ok())
            .unwrap_or(0)
    };
    let (year, m, d) = (field(0..4), field(5..7), field(8..10));
    let leap = year % 4 == 0 && (year % 100 != 0 || year % 400 == 0);
    let days_in_month = match m {
        2 if leap => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    };
    b.len() >= 20
        && year >= 1
        && d <= days_in_month
        && num(0..4, 9999)
        && b[4] == b'-'
        && num(5..7, 12)
        && month
        && b[7] == b'-'
        && num(8..10, 31)
        && day
        && b[10] == b'T'
        && num(11..13, 23)
        && b[13] == b':'
        && num(14..16, 59)
        && b[16] == b':'
        && num(17..19, 59)
        && b[b.len() - 1] == b'Z'
        && (b.len() == 20 || (b[19] == b'.' && b.len() > 21 && b[20..b.len() - 1].iter().all(u8::is_ascii_digit)))
}

/// The structural columns of a precedent, exactly as `save` writes them.
fn structural(p: &Precedent) -> [String; 4] {
    let j = |v: &dyn super::erased::Json| v.json();
    [j(&p.roles), j(&p.conditions), j(&p.effects), j(&p.columns)]
}

/// A precedent from its stored columns, through serde (fields it lacks take their defaults).
fn precedent_from_columns(
    id: &str,
    domain: String,
    (label, words): (String, String),
    [roles, conditions, effects, columns]: [String; 4],
) -> Result<Precedent, StoreError> {
    let mut m = Map::new();
    m.insert("domain".into(), Value::String(domain));
    m.insert("label".into(), Value::String(label));
    if !words.is_empty() {
        let v: Value = serde_json::from_str(&words).map_err(|e| StoreError::Corrupt(format!("{id}.words: {e}")))?;
        m.insert("words".into(), v);
    }
    for (name, text) in [
        ("roles", roles),
        ("conditions", conditions),
        ("effects", effects),
        ("columns", columns),
    ] {
        let v: Value = serde_json::from_str(&text).map_err(|e| StoreError::Corrupt(format!("{id}.{name}: {e}")))?;
        m.insert(name.into(), v);
    }
    serde_json::from_value(Value::Object(m)).map_err(|e| StoreError::Corrupt(format!("{id}: {e}")))
}

pub(super) type PrecedentRow = (
    String,
    String,
    String,
    String,
    String,
    String,
    i64,
    i64,
    String,
    String,
    String,
);

/// A plan as [`PLAN_EXPORT_QUERY`] reads it: its task, its row and its stored halves.
#[derive(sqlx::FromRow)]
pub(super) struct ExportedPlan {
    pub kind: String,
    pub domain: String,
    pub problem: String,
    pub created_at: String,
    pub status: String,
    pub length: i64,
    pub planning_ms: f64,
    pub reused: bool,
    body: String,
    stats: Option<String>,
}

impl ExportedPlan {
    /// The plan's whole JSON text.
    pub fn body(&self) -> Result<String, StoreError> {
        join_plan(&self.body, self.stats.as_deref())
    }

    fn into_record(self) -> Result<PlanRecord, StoreError> {
        let body = serde_json::from_str(&self.body()?)
            .map_err(|e| StoreError::Corrupt(format!("plan of {}: {e}", self.problem)))?;
        Ok(PlanRecord {
            kind: self.kind,
            domain: self.domain,
            problem: self.problem,
            created_at: self.created_at,
            status: self.status,
            length: self.length,
            planning_ms: self.planning_ms,
            reused: self.reused,
            body,
        })
    }
}

/// The counters of a precedent imported again: added, but never past the largest integer
/// SQLite keeps (beyond it, SQLite would make the sum a float).
const SATURATING_SAVED: &str =
    "CASE WHEN excluded.saved > 9223372036854775807 - precedents.saved THEN 9223372036854775807
                                     ELSE precedents.saved + excluded.saved END";
const SATURATING_USED: &str = "CASE WHEN excluded.used > 9223372036854775807 - precedents.used THEN 9223372036854775807
                                    ELSE precedents.used + excluded.used END";

/// The exported plans (those with a plan) with their tasks, in plan order: kind, domain,
/// problem, created_at, status, length, planning_ms, reused, the body and its stats (to
/// join with [`join_plan`]).
pub(super) const PLAN_EXPORT_QUERY: &str =
    "SELECT t.kind, d.text AS domain, p.text AS problem, pl.created_at, pl.status, pl.length, pl.planning_ms,
            pl.reused, b.text AS body, pl.stats
     FROM plans pl JOIN tasks t ON t.id = pl.task_id JOIN contents d ON d.hash = t.domain_hash
          JOIN contents p ON p.hash = t.problem_hash JOIN contents b ON b.hash = pl.body_hash
     ORDER BY pl.id";

pub(super) const PRECEDENT_COLUMNS: &str =
    "id, domain, roles, conditions, effects, columns, saved, used, created_at, label, words";

pub(super) fn stored_from_row(
    (id, domain, roles, conditions, effects, columns, saved, used, created_at, label, words): PrecedentRow,
) -> Result<StoredPrecedent, StoreError> {
    let precedent = precedent_from_columns(&id, domain, (label, words), [roles, conditions, effects, columns])?;
    Ok(StoredPrecedent {
        id,
        precedent,
        saved,
        used,
        created_at,
    })
}

impl Store {
    /// A page of precedents in id order, after `q.cursor`, of `q.domain` if given (its full
    /// fingerprint or its name: the fingerprint's part before `[`).
    pub async fn list_precedents(&self, q: &ListQuery) -> Result<PrecedentPage, StoreError> {
        let limit = q.limit.max(1);
        let sql = self.dialect().pick(
            "SELECT id, domain, json_array_length(roles), json_array_length(columns), saved, used, created_at
             FROM precedents
             WHERE ($1 IS NULL OR domain = $1 OR substr(domain, 1, length($1) + 1) = $1 || '[')
               AND ($2 IS NULL OR id > $2)
             ORDER BY id
             LIMIT $3",
            "SELECT id, domain, CAST(json_array_length(roles::json) AS BIGINT),
                    CAST(json_array_length(columns::json) AS BIGINT), saved, used, created_at
             FROM precedents
             WHERE ($1::TEXT IS NULL OR domain = $1 OR substr(domain, 1, length($1) + 1) = $1 || '[')
               AND ($2::TEXT IS NULL OR id > $2)
             ORDER BY id
             LIMIT $3",
        );
        let rows: Vec<(String, String, i64, i64, i64, i64, String)> =
            on_pool!(&self.pool, |pool, d| sqlx::query_as(sql)
                .bind(q.domain.as_deref().map(|s| text_in(d, s)))
                .bind(q.cursor.as_deref().map(|s| text_in(d, s)))
                .bind(i64::from(limit) + 1)
                .fetch_all(pool)
                .await?);
        let mut precedents: Vec<PrecedentSummary> = rows
            .into_iter()
            .map(
                |(id, domain, role_count, column_count, saved, used, created_at)| PrecedentSummary {
                    id,
                    domain,
                    role_count,
                    column_count,
                    saved,
                    used,
                    created_at,
                },
            )
            .collect();
        let next_cursor = if precedents.len() > limit as usize {
            precedents.truncate(limit as usize);
            precedents.last().map(|p| p.id.clone())
        } else {
            None
        };
        Ok(PrecedentPage {
            precedents,
            next_cursor,
        })
    }

    /// One precedent with its counters and the plans that reused it; `None` if unknown.
    pub async fn precedent(&self, id: &str) -> Result<Option<PrecedentDetail>, StoreError> {
        let uses = self.dialect().pick(
            "SELECT pl.id, p.text, pl.created_at FROM plans pl JOIN tasks t ON t.id = pl.task_id
                    JOIN contents p ON p.hash = t.problem_hash
             WHERE CASE WHEN json_valid(pl.stats) THEN
                   EXISTS (SELECT 1 FROM json_each(pl.stats, '$.precedents_used') j WHERE j.value = $1)
                   ELSE 0 END
             ORDER BY pl.id",
            // Stats are written by this program only, as JSON.
            "SELECT pl.id, p.text, pl.created_at FROM plans pl JOIN tasks t ON t.id = pl.task_id
                    JOIN contents p ON p.hash = t.problem_hash
             WHERE pl.stats IS NOT NULL AND jsonb_exists(pl.stats::jsonb -> 'precedents_used', $1)
             ORDER BY pl.id",
        );
        // No id holds a NUL (PostgreSQL's text could not even be asked for one).
        if id.contains('\0') {
            return Ok(None);
        }
        let one = format!("SELECT {PRECEDENT_COLUMNS} FROM precedents WHERE id = $1");
        let (row, used_by): (Option<PrecedentRow>, Vec<(i64, String, String)>) = on_pool!(&self.pool, |pool, d| {
            let row = sqlx::query_as(&one).bind(id).fetch_optional(pool).await?;
            if row.is_none() {
                return Ok(None);
            }
            (row, sqlx::query_as(uses).bind(id).fetch_all(pool).await?)
        });
        let Some(row) = row else { return Ok(None) };
        let stored = stored_from_row(row)?;
        Ok(Some(PrecedentDetail {
            stored,
            used_by: used_by
                .into_iter()
                .map(|(plan, problem, created_at)| PlanUse {
                    plan,
                    problem,
                    created_at,
                })
                .collect(),
        }))
    }

    /// Removes one precedent (its retrieval keys go with it); false if it was not there.
    pub async fn delete_precedent(&self, id: &str) -> Result<bool, StoreError> {
        if id.contains('\0') {
            return Ok(false);
        }
        let done = on_pool!(&self.pool, |pool, d| sqlx::query(
            "DELETE FROM precedents WHERE id = $1"
        )
        .bind(id)
        .execute(pool)
        .await?
        .rows_affected());
        Ok(done > 0)
    }

    /// Removes the precedents that meet every criterion of `opts` (none given: none removed).
    pub async fn prune(&self, opts: &PruneOptions) -> Result<PruneReport, StoreError> {
        let sql = self.dialect().pick(
            "DELETE FROM precedents WHERE id IN (
               SELECT id FROM (SELECT id, used, created_at,
                                      ROW_NUMBER() OVER (ORDER BY used DESC, saved DESC, id) AS rank
                               FROM precedents) AS ranked
               WHERE (NOT $1 OR used = 0)
                 AND ($2 IS NULL OR created_at < strftime('%Y-%m-%dT%H:%M:%fZ', 'now', '-' || $2 || ' days'))
                 AND ($3 IS NULL OR rank > $3))",
            concat!(
                "DELETE FROM precedents WHERE id IN (
               SELECT id FROM (SELECT id, used, created_at,
                                      ROW_NUMBER() OVER (ORDER BY used DESC, saved DESC, id) AS rank
                               FROM precedents) AS ranked
               WHERE (NOT $1 OR used = 0)
                 AND ($2::BIGINT IS NULL OR created_at < ",
                pg_time!("clock_timestamp() - make_interval(days => $2::INT)"),
                ")
                 AND ($3::BIGINT IS NULL OR rank > $3))"
            ),
        );
        Ok(on_pool!(&self.pool, |pool, d| {
            let mut tx = pool.begin_with(d.begin_write()).await?;
            let removed = if opts.is_empty() {
                0
            } else {
                sqlx::query(sql)
                    .bind(opts.unused)
                    .bind(opts.older_than_days.map(|n| i64::from(n.min(MAX_DAYS))))
                    .bind(opts.keep_top.map(i64::from))
                    .execute(&mut *tx)
                    .await?
                    .rows_affected()
            };
            let kept: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM precedents")
                .fetch_one(&mut *tx)
                .await?;
            tx.commit().await?;
            PruneReport { removed, kept }
        }))
    }

    /// Every precedent (in id order) with its counters and, if `with_plans`, every plan, as
    /// values in memory; [`Store::export_to`] writes the same document without holding it.
    pub async fn export(&self, with_plans: bool) -> Result<ExperienceDoc, StoreError> {
        let now = format!("SELECT {}", self.dialect().now());
        let all = format!("SELECT {PRECEDENT_COLUMNS} FROM precedents ORDER BY id");
        // One read transaction, so precedents and plans are of one moment.
        let (exported_at, rows, plans): (String, Vec<PrecedentRow>, Option<Vec<ExportedPlan>>) =
            on_pool!(&self.pool, |pool, d| {
                let mut tx = pool.begin_with(d.begin_snapshot()).await?;
                let exported_at = sqlx::query_scalar(&now).fetch_one(&mut *tx).await?;
                let rows = sqlx::query_as(&all).fetch_all(&mut *tx).await?;
                let plans = if with_plans {
                    Some(sqlx::query_as(PLAN_EXPORT_QUERY).fetch_all(&mut *tx).await?)
                } else {
                    None
                };
                tx.commit().await?;
                (exported_at, rows, plans)
            });
        let precedents = rows.into_iter().map(stored_from_row).collect::<Result<Vec<_>, _>>()?;
        let plans = match plans {
            Some(rows) => Some(
                rows.into_iter()
                    .map(ExportedPlan::into_record)
                    .collect::<Result<Vec<_>, _>>()?,
            ),
            None => None,
        };
        Ok(ExperienceDoc {
            exported_at: Some(exported_at),
            precedents,
            plans,
            rekeyed: vec![],
        })
    }

    /// Imports a document in one writing transaction: a precedent already present has the
    /// file's counters added (and the earlier creation time kept), a new one is inserted; the
    /// retrieval keys of each are rebuilt. A plan already present (same task kind, domain,
    /// problem, creation time and body) is skipped.
    pub async fn import(&self, doc: &ExperienceDoc) -> Result<ImportReport, StoreError> {
        let d = self.dialect();
        let (time, earlier) = match d {
            Dialect::Sqlite => ("strftime('%Y-%m-%dT%H:%M:%fZ', {})", "min"),
            Dialect::Postgres => (PG_TIME_OF, "LEAST"),
        };
        let time_of = |param: &str| time.replace("{}", param);
        let upsert = format!(
            "INSERT INTO precedents (id, domain, roles, conditions, effects, columns, saved, used, created_at, goal_key, label, words, keyset, start_key)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, COALESCE({created}, {now}), $10, $11, $12, $13, $14)
             ON CONFLICT(id) DO UPDATE SET saved = {SATURATING_SAVED}, used = {SATURATING_USED},
                                           created_at = {earlier}(precedents.created_at, excluded.created_at), keyset = excluded.keyset",
            created = time_of("NULLIF($9, '')"),
            now = d.now(),
        );
        let present_plan = format!(
            // The stats as stored now ($4), or whole ($5): a row written before they were kept
            // without their default fields.
            "SELECT id FROM plans pl WHERE task_id = $1 AND created_at = {} AND body_hash = $3 AND stats IN ($4, $5)",
            time_of("$2")
        );
        let (body, no_body) = d.legacy_body();
        let add_plan = format!(
            "INSERT INTO plans (task_id, status, length, planning_ms, reused, body_hash, stats, kind, name, created_at, finished_at{body})
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, {at}, {at}{no_body})",
            at = time_of("$10")
        );
        let mut report = ImportReport::default();
        on_pool!(&self.pool, |pool, d| {
            let mut tx = pool.begin_with(d.begin_write()).await?;
            for sp in &doc.precedents {
                let p = &sp.precedent;
                let present: Option<String> = sqlx::query_scalar("SELECT id FROM precedents WHERE id = $1")
                    .bind(&sp.id)
                    .fetch_optional(&mut *tx)
                    .await?;
                let [roles, conditions, effects, columns] = structural(p);
                let (goal_key, start_key) = (p.goal_key(), p.start_key());
                sqlx::query(&upsert)
                    .bind(&sp.id)
                    .bind(text_in(d, &p.domain))
                    .bind(roles)
                    .bind(conditions)
                    .bind(effects)
                    .bind(columns)
                    .bind(sp.saved)
                    .bind(sp.used)
                    .bind(&sp.created_at)
                    .bind(text_in(d, &goal_key))
                    .bind(text_in(d, &p.label))
                    .bind(
                        p.words
                            .as_ref()
                            .map(|w| serde_json::to_string(w).expect("words serialise"))
                            .unwrap_or_default(),
                    )
                    .bind(serde_json::to_string(&p.keys()).expect("keys serialise"))
                    .bind(text_in(d, &start_key))
                    .execute(&mut *tx)
                    .await?;
                sqlx::query("DELETE FROM precedent_keys WHERE precedent_id = $1")
                    .bind(&sp.id)
                    .execute(&mut *tx)
                    .await?;
                super::index_keys((&mut *tx).into(), &sp.id, p).await?;
                if present.is_some() {
                    report.merged += 1;
                } else {
                    report.imported += 1;
                }
            }
            for r in doc.plans.iter().flatten() {
                let body = serde_json::to_string(&r.body).expect("JSON values serialise");
                let halves = PlanHalves::of_text(&body);
                let (domain, problem) = (Text::new(r.domain.clone()), Text::new(r.problem.clone()));
                for t in [&domain, &problem, &halves.body] {
                    super::contents::put((&mut *tx).into(), t).await?;
                }
                let task_id = super::contents::task_id((&mut *tx).into(), &r.kind, &domain, &problem).await?;
                let present: Option<i64> = sqlx::query_scalar(&present_plan)
                    .bind(task_id)
                    .bind(&r.created_at)
                    .bind(&halves.body.hash)
                    .bind(&halves.stats)
                    .bind(super::stats::expand(&halves.stats).as_ref())
                    .fetch_optional(&mut *tx)
                    .await?;
                if present.is_some() {
                    report.plans_present += 1;
                    continue;
                }
                sqlx::query(&add_plan)
                    .bind(task_id)
                    .bind(&r.status)
                    .bind(r.length)
                    .bind(r.planning_ms)
                    .bind(r.reused)
                    .bind(&halves.body.hash)
                    .bind(&halves.stats)
                    .bind(&r.kind)
                    .bind(text_in(d, &r.problem))
                    .bind(&r.created_at)
                    .execute(&mut *tx)
                    .await?;
                report.plans_added += 1;
            }
            tx.commit().await?;
        });
        Ok(report)
    }
}

/// Days of age beyond which everything is older (an age in days is bound as a 32-bit
/// interval in PostgreSQL): more than 2,700 years.
pub(super) const MAX_DAYS: u32 = 1_000_000;

/// A timestamp parameter `{}` as stored in PostgreSQL (UTC, ISO 8601 with milliseconds), as
/// SQLite's `strftime` gives it.
const PG_TIME_OF: &str = "to_char(CAST({} AS TIMESTAMPTZ) AT TIME ZONE 'UTC', 'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"')";

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::experience::precedent_id;

    fn sample() -> Precedent {
        crate::store::fixture::precedent(
            "blocks[clear/1,on/2,unstack:2]",
            &["block", "block"],
            &[("on", &[0, 1])],
            &[("clear", &[1])],
            "unstack",
        )
    }

    fn doc_text(entries: Value) -> String {
        serde_json::json!({"format": EXPORT_FORMAT, "version": 1, "precedents": entries}).to_string()
    }

    #[test]
    fn precedent_fields_do_not_collide_with_the_counters() {
        let Value::Object(fields) = serde_json::to_value(sample()).unwrap() else {
            panic!("a precedent serialises to an object")
        };
        assert!(
            fields
                .keys()
                .all(|k| !["id", "saved", "used", "created_at"].contains(&k.as_str()))
        );
    }

    #[test]
    fn a_document_round_trips() {
        let p = sample();
        let sp = StoredPrecedent {
            id: precedent_id(&p),
            precedent: p,
            saved: 2,
            used: 5,
            created_at: "2026-01-31T12:00:00.000Z".into(),
        };
        let doc = ExperienceDoc {
            exported_at: None,
            precedents: vec![sp.clone()],
            plans: None,
            rekeyed: vec![],
        };
        let back = ExperienceDoc::parse(&doc.to_json().to_string()).unwrap();
        assert_eq!(back.precedents, vec![sp]);
        assert!(back.rekeyed.is_empty());
    }

    #[test]
    fn faults_are_named_by_their_json_path() {
        let mut entry = StoredPrecedent {
            id: "x".into(),
            precedent: sample(),
            saved: 1,
            used: 0,
            created_at: "2026-01-31T12:00:00Z".into(),
        }
        .to_json();
        let good = entry.clone();
        entry["columns"][0]["action"] = Value::from(5);
        let e = ExperienceDoc::parse(&doc_text(serde_json::json!([good.clone(), entry]))).unwrap_err();
        assert!(e.0.starts_with("$.precedents[1].columns[0].action: "), "{e}");
        assert!(e.0.contains("expected a string"), "{e}");
        let mut bad = good.clone();
        bad.as_object_mut().unwrap().remove("effects");
        let e = ExperienceDoc::parse(&doc_text(serde_json::json!([bad]))).unwrap_err();
        assert!(e.0.starts_with("$.precedents[0]: missing field `effects`"), "{e}");
        let mut bad = good.clone();
        bad["used"] = Value::from(-1);
        let e = ExperienceDoc::parse(&doc_text(serde_json::json!([bad]))).unwrap_err();
        assert!(e.0.starts_with("$.precedents[0].used: "), "{e}");
        let mut bad = good.clone();
        bad["created_at"] = Value::from("yesterday");
        let e = ExperienceDoc::parse(&doc_text(serde_json::json!([bad]))).unwrap_err();
        assert!(e.0.starts_with("$.precedents[0].created_at: "), "{e}");
        let mut bad = good.clone();
        bad["effects"][0]["roles"][0] = Value::from(2);
        let e = ExperienceDoc::parse(&doc_text(serde_json::json!([bad]))).unwrap_err();
        assert!(
            e.0.starts_with("$.precedents[0].effects[0].roles[0]: role 2 is not one"),
            "{e}"
        );
        let e =
            ExperienceDoc::parse(r#"{"format": "hiermap-experience", "version": 2, "precedents": []}"#).unwrap_err();
        assert!(e.0.starts_with("$.version: "), "{e}");
        let e = ExperienceDoc::parse(r#"{"version": 1, "precedents": []}"#).unwrap_err();
        assert!(e.0.starts_with("$.format: "), "{e}");
        let e = ExperienceDoc::parse("[1,").unwrap_err();
        assert!(e.0.starts_with("$: not JSON"), "{e}");
        // A wrong id is re-keyed to the id of the structure.
        let doc = ExperienceDoc::parse(&doc_text(serde_json::json!([good]))).unwrap();
        assert_eq!(doc.rekeyed, vec![("x".to_string(), precedent_id(&sample()))]);
        assert_eq!(doc.precedents[0].id, precedent_id(&sample()));
    }

    #[test]
    fn exported_plans_are_checked() {
        let plan = crate::engine::plan::Plan {
            status: crate::engine::plan::PlanStatus::Solved,
            kind: crate::engine::plan::TaskKind::Pddl,
            domain: "d".into(),
            problem: "p".into(),
            steps: vec![],
            subplans: vec![],
            explanation: String::new(),
            stats: Default::default(),
            coalition: None,
        };
        let record = |kind: &str, status: &str, body: Value| {
            serde_json::json!({"format": EXPORT_FORMAT, "version": 1, "precedents": [], "plans": [{
                "kind": kind, "domain": "d", "problem": "p", "created_at": "2026-01-31T12:00:00Z",
                "status": status, "length": 0, "planning_ms": 0.5, "reused": false, "body": body,
            }]})
            .to_string()
        };
        let good = serde_json::to_value(&plan).unwrap();
        assert!(ExperienceDoc::parse(&record("multi-agent", "interrupted", good.clone())).is_ok());
        let e = ExperienceDoc::parse(&record("weird", "solved", good.clone())).unwrap_err();
        assert!(e.0.starts_with("$.plans[0].kind: "), "{e}");
        let e = ExperienceDoc::parse(&record("pddl", "queued", good)).unwrap_err();
        assert!(e.0.starts_with("$.plans[0].status: "), "{e}");
        let e = ExperienceDoc::parse(&record("pddl", "solved", serde_json::json!({"foo": 1}))).unwrap_err();
        assert!(e.0.starts_with("$.plans[0].body"), "{e}");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 1)]
    async fn counters_imported_again_saturate() {
        crate::store::fixture::on_every_store("x", |store, _| async move {
            let mut entry = StoredPrecedent {
                id: String::new(),
                precedent: sample(),
                saved: i64::MAX,
                used: i64::MAX,
                created_at: "2026-01-31T12:00:00Z".into(),
            }
            .to_json();
            entry.as_object_mut().unwrap().remove("id");
            let doc = ExperienceDoc::parse(&doc_text(serde_json::json!([entry]))).unwrap();
            store.import(&doc).await.unwrap();
            store.import(&doc).await.unwrap();
            let page = store
                .list_precedents(&ListQuery {
                    domain: None,
                    limit: 10,
                    cursor: None,
                })
                .await
                .unwrap();
            assert_eq!(
                (page.precedents[0].saved, page.precedents[0].used),
                (i64::MAX, i64::MAX)
            );
        })
        .await;
    }

    /// A plan imported again is found present whether its row keeps the stats as they are
    /// stored now (without their default fields) or whole, as rows written before do.
    #[tokio::test(flavor = "multi_thread", worker_threads = 1)]
    async fn a_plan_imported_again_is_present_whatever_form_its_stats_have() {
        crate::store::fixture::on_every_store("ix", |store, url| async move {
            let url = url.as_str();
            use crate::store::backend::on_pool;
            let plan = crate::store::fixture::plan("p", 1.5);
            let text = serde_json::json!({"format": EXPORT_FORMAT, "version": 1, "precedents": [], "plans": [{
                "kind": "pddl", "domain": "d", "problem": "p", "created_at": "2026-01-31T12:00:00.000Z",
                "status": "solved", "length": 1, "planning_ms": 1.5, "reused": false,
                "body": serde_json::to_value(&plan).unwrap(),
            }]})
            .to_string();
            let doc = ExperienceDoc::parse(&text).unwrap();
            assert_eq!(store.import(&doc).await.unwrap().plans_added, 1);
            let again = store.import(&doc).await.unwrap();
            assert_eq!((again.plans_added, again.plans_present), (0, 1), "{url}");
            // The row as an earlier version wrote it: its stats whole.
            let whole = serde_json::to_string(&plan.stats).unwrap();
            let changed = on_pool!(&store.pool, |pool, d| sqlx::query("UPDATE plans SET stats = $1")
                .bind(&whole)
                .execute(pool)
                .await
                .unwrap()
                .rows_affected());
            assert_eq!(changed, 1);
            let again = store.import(&doc).await.unwrap();
            assert_eq!((again.plans_added, again.plans_present), (0, 1), "{url}");
            store.close().await;
        })
        .await;
    }

    #[test]
    fn timestamps() {
        let cases = [
            ("2026-01-31T12:00:00Z", true),
            ("2026-01-31T12:00:00.123Z", true),
            ("2026-01-31T12:00:00.", false),
            ("2026-01-31 12:00:00Z", false),
            ("2026-01-31T12:00:00.Z", false),
            ("2026-01-31", false),
            ("2026-13-01T12:00:00Z", false),
            ("2026-00-01T12:00:00Z", false),
            ("2026-01-31T24:00:00Z", false),
            ("2026-02-29T12:00:00Z", false),
            ("2028-02-29T12:00:00Z", true),
            ("2026-04-31T12:00:00Z", false),
            ("0000-01-01T12:00:00Z", false),
        ];
        for (text, is) in cases {
            assert_eq!(is_timestamp(text), is, "{text}");
        }
    }
}
