pub mod cli;
pub mod engine;
pub mod planning;
pub mod store;
