//! What stands in for hardware: the "true" plant (Eq. 5) and the emulated NI FPGA drive — the
//! encoder counter registers and the DAC.

pub mod drive;
pub mod plant;
