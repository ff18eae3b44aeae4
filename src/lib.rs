pub mod cli;
pub mod engine;
pub mod feedback;
pub mod http;
pub mod planning;
pub mod service;
pub mod store;
