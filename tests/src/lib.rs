//! VesselNav integration tests: helpers shared by the test files in `tests/tests/`.
#![deny(missing_docs)]
