//! Helpers shared by the integration tests.

pub mod defaults_cases;
