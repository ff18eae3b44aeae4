//! `hiermap experience list | show | export | import | prune | delete`: the experience base
//! seen and kept by hand. Exit codes: 0 done, 2 bad input (an unknown id, a malformed file,
//! a missing base), 3 a storage failure.

use super::{Experience, read};
use crate::engine::experience::{Precedent, RoleAtom};
use crate::store::{
    ExperienceDoc, ExportSink, ExportSummary, ListQuery, PrecedentDetail, PrecedentPage, PruneOptions, StoreError,
};
use clap::{Args, Subcommand, ValueEnum};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Args)]
pub struct ExperienceArgs {
    /// The experience base: a SQLite URL or a PostgreSQL one (postgres://…).
    #[arg(long, global = true, value_name = "URL", env = "HIERMAP_DB", hide_env_values = true, default_value = crate::store::DEFAULT_URL)]
    db: String,
    #[command(subcommand)]
    command: ExperienceCommand,
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum OutFormat {
    Text,
    Json,
}

#[derive(Subcommand)]
enum ExperienceCommand {
    /// List precedents in id order, a page at a time.
    List {
        /// Only this domain: its name (`blocks`) or its full fingerprint.
        #[arg(long)]
        domain: Option<String>,
        /// Precedents per page.
        #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u32).range(1..=100_000))]
        limit: u32,
        /// Continue after this id (the `next_cursor` of the page before).
        #[arg(long)]
        cursor: Option<String>,
        #[arg(long, value_enum, default_value = "text")]
        format: OutFormat,
    },
    /// Show one precedent: when it applies, what it achieves, its steps, its counters.
    Show {
        id: String,
        #[arg(long, value_enum, default_value = "text")]
        format: OutFormat,
    },
    /// Write every precedent with its counters as JSON (docs/experience-format.md); `-` = stdout.
    Export {
        file: PathBuf,
        /// Include every stored plan.
        #[arg(long)]
        plans: bool,
    },
    /// Read an export document (`-` = stdin) in one transaction: new precedents are added,
    /// known ones have their counters added.
    Import { file: PathBuf },
    /// Remove the precedents that meet every criterion given (at least one).
    #[command(group(clap::ArgGroup::new("criterion").required(true).multiple(true)
        .args(["unused", "older_than_days", "keep_top"])))]
    Prune {
        /// Never reused.
        #[arg(long)]
        unused: bool,
        /// Created more than N days ago.
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(0..=36_500))]
        older_than_days: Option<u32>,
        /// Not among the N most reused.
        #[arg(long, value_name = "N")]
        keep_top: Option<u32>,
    },
    /// Remove one precedent.
    Delete { id: String },
}

/// A failed command: its message and exit code.
struct Failure(i32, String);

fn bad(msg: impl Into<String>) -> Failure {
    Failure(2, msg.into())
}

impl From<StoreError> for Failure {
    fn from(e: StoreError) -> Self {
        Failure(3, e.to_string())
    }
}

pub fn run(args: ExperienceArgs) -> i32 {
    match run_inner(args) {
        Ok(()) => 0,
        Err(Failure(code, msg)) => {
            eprintln!("hiermap: experience: {msg}");
            code
        }
    }
}

fn run_inner(args: ExperienceArgs) -> Result<(), Failure> {
    let url = args.db.as_str();
    if let Err(why) = crate::store::check_url(url) {
        return Err(bad(format!("--db {why}")));
    }
    // Only `import` may create a base, and only from a well-formed document; the other
    // commands read or trim a base that exists.
    let existing = || must_exist(url).and_then(|()| Experience::open(url).map_err(|e| Failure(3, e)));
    match args.command {
        ExperienceCommand::List {
            domain,
            limit,
            cursor,
            format,
        } => {
            let x = existing()?;
            let page =
                x.rt.block_on(x.store.list_precedents(&ListQuery { domain, limit, cursor }))?;
            match format {
                OutFormat::Json => println!("{}", serde_json::to_string_pretty(&page).expect("pages serialise")),
                OutFormat::Text => print!("{}", list_text(&page)),
            }
        }
        ExperienceCommand::Show { id, format } => {
            let x = existing()?;
            let detail = x.rt.block_on(x.store.precedent(&id))?;
            let detail = detail.ok_or_else(|| {
                bad(format!(
                    "no precedent {id} in {}",
                    crate::store::postgres::redacted(url)
                ))
            })?;
            match format {
                OutFormat::Json => println!("{}", serde_json::to_string_pretty(&show_json(&detail)).expect("JSON")),
                OutFormat::Text => print!("{}", show_text(&detail)),
            }
        }
        ExperienceCommand::Export { file, plans } => {
            let x = existing()?;
            let n = export_file(&x, &file, plans)?;
            if file != Path::new("-") {
                let plans = if plans {
                    format!(" and {} plan(s)", n.plans)
                } else {
                    String::new()
                };
                println!("exported {} precedent(s){plans} to {}", n.precedents, file.display());
            }
        }
        ExperienceCommand::Import { file } => {
            let name = if file == Path::new("-") {
                "stdin".to_string()
            } else {
                file.display().to_string()
            };
            let text = read(&file).map_err(bad)?;
            let doc = ExperienceDoc::parse(&text).map_err(|e| bad(format!("{name}: {e}")))?;
            let x = Experience::open(url).map_err(|e| Failure(3, e))?;
            let r = x.rt.block_on(x.store.import(&doc))?;
            for (from, to) in &doc.rekeyed {
                eprintln!("hiermap: experience: {name}: precedent {from} re-keyed to {to} (the id of its structure)");
            }
            let plans = if doc.plans.is_some() {
                format!("; plans: {} added, {} already present", r.plans_added, r.plans_present)
            } else {
                String::new()
            };
            println!(
                "imported {} precedent(s), merged {} (re-keyed {}){plans}",
                r.imported,
                r.merged,
                doc.rekeyed.len()
            );
        }
        ExperienceCommand::Prune {
            unused,
            older_than_days,
            keep_top,
        } => {
            let x = existing()?;
            let opts = PruneOptions {
                unused,
                older_than_days,
                keep_top,
            };
            let r = x.rt.block_on(x.store.prune(&opts))?;
            println!("removed {} precedent(s), {} kept", r.removed, r.kept);
        }
        ExperienceCommand::Delete { id } => {
            let x = existing()?;
            if !x.rt.block_on(x.store.delete_precedent(&id))? {
                return Err(bad(format!(
                    "no precedent {id} in {}",
                    crate::store::postgres::redacted(url)
                )));
            }
            println!("removed {id}");
        }
    }
    Ok(())
}

/// Refuses a base that is not there, rather than creating an empty one by mistake.
fn must_exist(url: &str) -> Result<(), Failure> {
    match crate::store::missing_file(url) {
        // The store's error names the URL.
        Err(e) => Err(bad(format!("--db: {e}"))),
        Ok(Some(file)) => Err(bad(format!(
            "--db {url}: no experience base there ({} does not exist)",
            file.display()
        ))),
        Ok(None) => Ok(()),
    }
}

/// Streams the export to `file` (`-` = stdout), a chunk at a time: a base of any size costs
/// a chunk of memory. A file is written beside its place and renamed when whole, so a
/// failed export never leaves half a document under the name.
fn export_file(x: &Experience, file: &Path, plans: bool) -> Result<ExportSummary, Failure> {
    if file == Path::new("-") {
        let mut sink = WriteSink(std::io::BufWriter::new(std::io::stdout()));
        let n =
            x.rt.block_on(x.store.export_to(plans, &mut sink))
                .map_err(|e| match e {
                    StoreError::Export(e) => Failure(3, format!("stdout: {e}")),
                    e => e.into(),
                })?;
        sink.0.flush().map_err(|e| Failure(3, format!("stdout: {e}")))?;
        return Ok(n);
    }
    let mut partial = file.as_os_str().to_owned();
    partial.push(".partial");
    let partial = PathBuf::from(partial);
    let out = std::fs::File::create(&partial).map_err(|e| bad(format!("{}: {e}", partial.display())))?;
    let mut sink = WriteSink(std::io::BufWriter::new(out));
    let written =
        x.rt.block_on(x.store.export_to(plans, &mut sink))
            .and_then(|n| sink.0.flush().map(|()| n).map_err(StoreError::Export));
    let n = match written {
        Ok(n) => n,
        Err(e) => {
            let _ = std::fs::remove_file(&partial);
            return Err(match e {
                StoreError::Export(e) => Failure(3, format!("{}: {e}", file.display())),
                e => e.into(),
            });
        }
    };
    drop(sink);
    std::fs::rename(&partial, file).map_err(|e| {
        let _ = std::fs::remove_file(&partial);
        Failure(3, format!("{}: {e}", file.display()))
    })?;
    Ok(n)
}

/// An export sink over a writer.
struct WriteSink<W>(W);

impl<W: Write + Send> ExportSink for WriteSink<W> {
    async fn send(&mut self, chunk: Vec<u8>) -> std::io::Result<()> {
        self.0.write_all(&chunk)
    }
}

/// The name of a domain fingerprint (`blocks[clear/1,…]` → `blocks`).
fn domain_name(fingerprint: &str) -> &str {
    fingerprint.split('[').next().unwrap_or(fingerprint)
}

fn list_text(page: &PrecedentPage) -> String {
    if page.precedents.is_empty() {
        return "no precedents\n".into();
    }
    let mut out = format!(
        "{:<18} {:>5} {:>5} {:>5} {:>5}  {:<24}  {}\n",
        "id", "saved", "used", "roles", "steps", "created", "domain"
    );
    for p in &page.precedents {
        out += &format!(
            "{:<18} {:>5} {:>5} {:>5} {:>5}  {:<24}  {}\n",
            p.id,
            p.saved,
            p.used,
            p.role_count,
            p.column_count,
            p.created_at,
            domain_name(&p.domain)
        );
    }
    out += &format!("{} precedent(s)", page.precedents.len());
    if let Some(c) = &page.next_cursor {
        out += &format!("; more with --cursor {c}");
    }
    out + "\n"
}

/// A role as the text shows it: its type and index (`block?0`).
fn role(p: &Precedent, r: u32) -> String {
    match p.roles.get(r as usize) {
        Some(t) => format!("{t}?{r}"),
        None => format!("?{r}"),
    }
}

fn atom(p: &Precedent, name: &str, roles: &[u32]) -> String {
    let mut s = format!("({name}");
    for &r in roles {
        s += " ";
        s += &role(p, r);
    }
    s + ")"
}

fn atoms(p: &Precedent, list: &[RoleAtom], out: &mut String) {
    if list.is_empty() {
        *out += "    (none)\n";
    }
    for a in list {
        *out += &format!("    {}\n", atom(p, &a.pred, &a.roles));
    }
}

fn show_text(d: &PrecedentDetail) -> String {
    let s = &d.stored;
    let p = &s.precedent;
    let mut out = format!("precedent {}\n", s.id);
    out += &format!("  domain: {} ({})\n", domain_name(&p.domain), p.domain);
    let roles: Vec<String> = (0..p.roles.len() as u32).map(|r| role(p, r)).collect();
    out += &format!("  roles ({}): {}\n", roles.len(), roles.join(" "));
    out += &format!("  applies when ({} condition(s)):\n", p.conditions.len());
    atoms(p, &p.conditions, &mut out);
    out += &format!("  achieves ({} effect(s)):\n", p.effects.len());
    atoms(p, &p.effects, &mut out);
    out += &format!("  steps ({}):\n", p.columns.len());
    for (i, c) in p.columns.iter().enumerate() {
        out += &format!("    {:>2}. {}\n", i + 1, atom(p, &c.action, &c.roles));
    }
    out += &format!(
        "  saved {} time(s), reused {} time(s), created {}\n",
        s.saved, s.used, s.created_at
    );
    if d.used_by.is_empty() {
        out += "  reused by no stored plan\n";
    } else {
        let plans: Vec<String> = d
            .used_by
            .iter()
            .map(|u| format!("#{} ({}, {})", u.plan, u.problem, u.created_at))
            .collect();
        out += &format!("  reused by plans: {}\n", plans.join(", "));
    }
    out
}

/// The export form of the precedent with `used_by` beside it.
fn show_json(d: &PrecedentDetail) -> serde_json::Value {
    serde_json::to_value(d).expect("precedents serialise")
}
