//! The DEM core: pure computation, no I/O.
//!
//! Grains ([`grains`]), the contact law ([`contact`]), neighbour search
//! ([`neighbor`]) and the cruising block's owed moves ([`lag`]), the target's springs ([`bonds`]), exits ([`exits`]), the
//! time step ([`system`]), scene builders ([`jet`]) and materials ([`material`]).

pub mod bonds;
pub mod contact;
pub mod exits;
pub mod grains;
pub mod jet;
pub mod lag;
pub mod material;
pub mod neighbor;
pub mod rng;
pub mod system;
