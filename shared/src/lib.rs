//! Ignition's library: the booster model, the two-phase trajectory optimizer
//! and the ignition-point reachability engine.

pub mod aero_data;
pub mod booster;
pub mod bundle;
pub mod config_layer;
pub mod env;
pub mod integrate;
pub mod lander;
pub mod mission;
pub mod model;
pub mod optim;
pub mod profile;
pub mod protocol;
pub mod reach;
pub mod scalar;
pub mod scenario;
pub mod tables;
pub mod trajectory;
pub mod validation;
pub mod verify;
pub mod wire;
