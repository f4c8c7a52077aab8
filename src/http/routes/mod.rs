//! Handlers, one file per resource: parse, call, map errors.

pub mod analysis;
pub mod campaigns;
pub mod catalog;
pub mod dataset;
pub mod keys;
pub mod ops;
pub mod page;
pub mod plots;
pub mod simulations;
