pub mod cli;
pub mod engine;
pub mod planning;
pub mod service;
pub mod http;
pub mod store;
