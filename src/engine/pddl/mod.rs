//! PDDL front end: an s-expression reader with source positions and a typed converter.

pub mod ast;
pub mod convert;
pub mod error;
pub mod sexpr;

pub use ast::{Domain, Problem};
pub use error::{PddlError, Pos};

/// Parses a domain file's text.
pub fn parse_domain(text: &str) -> Result<Domain, PddlError> {
    convert::domain(&sexpr::read_all(text)?)
}

/// Parses a problem file's text against its domain.
pub fn parse_problem(text: &str, domain: &Domain) -> Result<Problem, PddlError> {
    convert::problem(&sexpr::read_all(text)?, domain)
}
