//! Learning agents. Today: the temporal-difference pieces value-based agents share
//! ([`td`]); each agent will be one file here with its own loop.

pub mod td;
