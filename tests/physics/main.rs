//! The physics, proven against closed forms and invariants: one contact, one film, films under
//! sustained load, conservation, the neighbour list, collision events, the mill's balances.

#[path = "../common/mod.rs"]
mod common;

mod collision_events;
mod conservation;
mod films_under_load;
mod friction;
mod lubrication;
mod mill;
mod neighbours;
mod restitution;
mod spatial_order;
