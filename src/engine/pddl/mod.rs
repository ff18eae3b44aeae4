//! PDDL front end: an s-expression reader with source positions and a typed converter.

pub mod ast;
pub mod convert;
pub mod derived;
pub mod error;
pub mod sexpr;

pub use ast::{Domain, Problem};
pub use error::{PddlError, PddlFile, Pos};

use super::budget::Budget;

/// Parses a domain file's text.
pub fn parse_domain(text: &str) -> Result<Domain, PddlError> {
    parse_domain_in(text, &Budget::unlimited())
}

/// Parses a problem file's text against its domain.
pub fn parse_problem(text: &str, domain: &Domain) -> Result<Problem, PddlError> {
    parse_problem_in(text, domain, &Budget::unlimited())
}

/// [`parse_domain`] under a budget: a spent budget is [`PddlError::Stopped`].
pub fn parse_domain_in(text: &str, budget: &Budget) -> Result<Domain, PddlError> {
    let exprs = sexpr::read_all_in(text, budget)?;
    budget.check()?;
    let d = convert::domain(&exprs)?;
    budget.check()?;
    Ok(d)
}

/// [`parse_problem`] under a budget: a spent budget is [`PddlError::Stopped`].
pub fn parse_problem_in(text: &str, domain: &Domain, budget: &Budget) -> Result<Problem, PddlError> {
    let exprs = sexpr::read_file_in(text, PddlFile::Problem, budget)?;
    budget.check()?;
    let p = convert::problem(&exprs, domain)?;
    budget.check()?;
    Ok(p)
}

/// Orders a domain's rules into strata again (after rules were added to it).
pub use derived::stratify;

/// The text of a PDDL file's bytes (see [`sexpr::text_of`]).
pub use sexpr::text_of;
