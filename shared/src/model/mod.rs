//! The robot and what it is asked to do: the URDF chain and its rigid-body dynamics (MODEL.md),
//! the expressions that trajectories and faults are written in, the trajectory and the faults.

pub mod articulated;
pub mod dynamics;
pub mod expression;
pub mod fault;
pub mod robot;
pub mod trajectory;
