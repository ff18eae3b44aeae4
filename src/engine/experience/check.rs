//! The check every precedent passes before it is used: one that came from outside the
//! engine (an imported document, a row of the base, which anyone can edit) is untrusted,
//! and replay indexes roles, effects and columns by the numbers it holds. A precedent that
//! passes has every index in range and words that fit its columns, so replay cannot index
//! past the end of anything; one that fails is refused with the place of its first fault.

use super::{Column, Precedent, RoleAtom};

/// Most roles, atoms, columns or pieces of words a precedent may hold: far above what a plan
/// the engine can make leaves, and low enough that what replay allocates per precedent
/// (a slot per role, a step per column) stays small whatever a document says.
pub const MAX_ITEMS: usize = 100_000;

/// The first fault of a precedent: where (a path below the precedent, `words.steps`,
/// `columns[3].roles[1]`) and what.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct Fault {
    pub path: String,
    pub message: String,
}

fn fault(path: impl Into<String>, message: impl Into<String>) -> Fault {
    Fault {
        path: path.into(),
        message: message.into(),
    }
}

/// Every list at most [`MAX_ITEMS`] long.
fn size(path: impl FnOnce() -> String, n: usize) -> Result<(), Fault> {
    if n > MAX_ITEMS {
        return Err(fault(path(), format!("{n} items; at most {MAX_ITEMS} are read")));
    }
    Ok(())
}

/// A role index that names one of the `n` roles.
fn role(path: impl FnOnce() -> String, r: u32, n: usize) -> Result<(), Fault> {
    if r as usize >= n {
        return Err(fault(
            path(),
            format!("role {r} is not one of the precedent's {n} roles"),
        ));
    }
    Ok(())
}

/// An atom or column (at the path `at` gives): its name (`name`, in the field `field`) is
/// not empty and its roles name roles of the `n`.
fn named_roles(at: &dyn Fn() -> String, field: &str, name: &str, roles: &[u32], n: usize) -> Result<(), Fault> {
    if name.is_empty() {
        let what = if field == "pred" { "predicate" } else { field };
        return Err(fault(format!("{}.{field}", at()), format!("an empty {what} name")));
    }
    size(|| format!("{}.roles", at()), roles.len())?;
    for (k, &r) in roles.iter().enumerate() {
        role(|| format!("{}.roles[{k}]", at()), r, n)?;
    }
    Ok(())
}

/// A list of `got` items where `want` belong; `says` tells what they are for.
fn counted(path: &str, got: usize, want: usize, says: impl FnOnce() -> String) -> Result<(), Fault> {
    if got != want {
        return Err(fault(path, format!("{got} {}", says())));
    }
    Ok(())
}

fn atoms(name: &str, list: &[RoleAtom], n: usize) -> Result<(), Fault> {
    size(|| name.to_string(), list.len())?;
    for (j, a) in list.iter().enumerate() {
        named_roles(&|| format!("{name}[{j}]"), "pred", &a.pred, &a.roles, n)?;
    }
    Ok(())
}

fn columns(list: &[Column], n: usize) -> Result<(), Fault> {
    size(|| "columns".into(), list.len())?;
    if list.iter().all(|c| c.communicate) {
        return Err(fault("columns", "no action to replay (a precedent has at least one)"));
    }
    for (j, c) in list.iter().enumerate() {
        named_roles(&|| format!("columns[{j}]"), "action", &c.action, &c.roles, n)?;
        if let Some(a) = c.agent {
            role(|| format!("columns[{j}].agent"), a, n)?;
        }
        size(|| format!("columns[{j}].params"), c.params.len())?;
    }
    Ok(())
}

impl Precedent {
    /// Checks the precedent against itself: every role index names a role, the words have
    /// one sentence per action column, their sub-plans are ascending runs of those steps,
    /// their facts and goal order name roles and effects that exist. What it cannot check
    /// (that its steps apply, that its words say what they do) replay checks on the task.
    pub fn check(&self) -> Result<(), Fault> {
        let n = self.roles.len();
        size(|| "roles".into(), n)?;
        if let Some(j) = self.roles.iter().position(String::is_empty) {
            return Err(fault(format!("roles[{j}]"), "an empty type name"));
        }
        atoms("conditions", &self.conditions, n)?;
        atoms("effects", &self.effects, n)?;
        columns(&self.columns, n)?;
        let Some(w) = &self.words else { return Ok(()) };
        let steps = self.columns.iter().filter(|c| !c.communicate).count();
        counted("words.steps", w.steps.len(), steps, || {
            format!("sentences for {steps} steps (one sentence per column that is an action)")
        })?;
        let template = |path: &dyn Fn() -> String, t: &super::Template| -> Result<(), Fault> {
            size(path, t.role_count())?;
            match t.roles().find(|&r| r as usize >= n) {
                Some(r) => Err(fault(
                    path(),
                    format!("role {r} is not one of the precedent's {n} roles"),
                )),
                None => Ok(()),
            }
        };
        for (j, t) in w.steps.iter().enumerate() {
            template(&|| format!("words.steps[{j}]"), t)?;
        }
        template(&|| "words.summary".into(), &w.summary)?;
        size(|| "words.parts".into(), w.parts.len())?;
        let mut after = 0;
        for (j, (from, to, t)) in w.parts.iter().enumerate() {
            if *from <= after || from > to || *to > steps {
                return Err(fault(
                    format!("words.parts[{j}]"),
                    format!(
                        "steps {from} to {to}: a sub-plan is a run of steps 1 to {steps}, after the one before (which ends at {after})"
                    ),
                ));
            }
            after = *to;
            template(&|| format!("words.parts[{j}][2]"), t)?;
        }
        size(|| "words.touched".into(), w.touched.len())?;
        for (j, (a, _)) in w.touched.iter().enumerate() {
            named_roles(&|| format!("words.touched[{j}][0]"), "pred", &a.pred, &a.roles, n)?;
        }
        if !w.goal_order.is_empty() {
            let e = self.effects.len();
            let mut seen = vec![false; e];
            counted("words.goal_order", w.goal_order.len(), e, || {
                format!("indices for {e} effects (an order of all of them)")
            })?;
            for (j, &k) in w.goal_order.iter().enumerate() {
                match seen.get_mut(k as usize) {
                    Some(s) if !*s => *s = true,
                    Some(_) => return Err(fault(format!("words.goal_order[{j}]"), format!("effect {k} twice"))),
                    None => {
                        return Err(fault(
                            format!("words.goal_order[{j}]"),
                            format!("effect {k} is not one of the precedent's {e} effects"),
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}
