//! The offline commands: [`strip`] (`rlgd strip`) and [`sim`] (`rlgd sim`).

pub mod sim;
pub mod strip;
