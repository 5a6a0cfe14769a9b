//! dlo-rod's integration tests, one test crate (one binary to build and link) with a module
//! per concern; the fixtures they share are the modules `common` (a unit rod, poses, node
//! distances) and `scene` (the Task C cable, board and pegs).

mod common;
mod contact;
mod friction;
mod gripper_refused;
mod mechanics;
mod pressed_on_board;
mod scene;
mod solver;
