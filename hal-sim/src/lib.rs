//! VesselNav simulated HAL and phantom simulators.
#![deny(missing_docs)]
