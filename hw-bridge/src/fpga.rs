//! The emulated NI PXI FPGA as a [`Drive`]: its encoder registers latch the plant-sim's state, its
//! DAC codes go to the plant-sim in a `DriveFrame`, both over iceoryx2. One emulation, two clocks:
//! in lockstep a write waits for the plant's state one period on (the plant integrates exactly
//! one period per drive frame); on the wall clock a latch waits briefly for the state at its tick
//! (`latch`), and a write returns at once.

use crate::error::BridgeError;
use crate::latch::Latch;
use crate::ports::wait_for;
use ftc_shared::drive::{drive_frame, Drive, DriveCommand, DriveTick, DriveWrite, Latched};
use ftc_shared::emulation::drive::{Dac, Encoder};
use ftc_shared::ipc::frames::{drive_kind, DriveFrame, PlantFrame};
use ftc_shared::ipc::stream::{Inlet, Outlet};
use ftc_shared::model::dynamics::VecN;
use ftc_shared::platform::clock::monotonic_ns;
use ftc_shared::platform::stop::StopFlag;
use ftc_shared::JOINTS;
use std::time::Duration;

/// The registers both clocks share: encoders, DAC, and the drive frame's stream.
#[derive(Debug)]
struct Registers<'a> {
    encoder: Encoder<JOINTS>,
    dac: Dac<JOINTS>,
    period_s: f64,
    drive_out: &'a Outlet<DriveFrame>,
}

impl Registers<'_> {
    /// The DAC written with `command`, and `DriveFrame{k}` out to the plant.
    fn write(
        &self,
        tick: DriveTick,
        command: DriveCommand<JOINTS>,
        flags: u32,
    ) -> Result<DriveWrite<JOINTS>, BridgeError> {
        let (tau, brake) = command.dac_and_brake();
        let dac = self.dac.write(&tau);
        let frame = drive_frame(tick, self.period_s, &dac, (brake, command.stop_cause()), flags);
        self.drive_out.send(frame)?;
        Ok(DriveWrite { dac, status: frame.status, stop_cause: frame.stop_cause })
    }
}

/// The FPGA in lockstep: the plant's state for the next latch comes with the answer to a write.
#[derive(Debug)]
pub struct LockstepFpga<'a> {
    regs: Registers<'a>,
    plant_in: &'a Inlet<PlantFrame>,
    /// The plant's state at the coming tick.
    plant: PlantFrame,
    stop: StopFlag,
    /// How long a wait for the plant's answer polls before it blocks.
    poll: Duration,
    /// Plant frames older than the one waited for (discarded).
    pub stale_frames: u64,
}

impl<'a> LockstepFpga<'a> {
    /// Starts the plant's clock (a `START` drive frame) and waits for its state at cycle 0.
    pub fn start(
        (encoder, dac): (Encoder<JOINTS>, Dac<JOINTS>),
        period_s: f64,
        drive_out: &'a Outlet<DriveFrame>,
        plant_in: &'a Inlet<PlantFrame>,
        (stop, poll): (StopFlag, Duration),
    ) -> Result<Self, BridgeError> {
        let start = DriveFrame {
            k: 0,
            t_sent_ns: monotonic_ns(),
            t_tick_ns: 0,
            t_answer_ns: 0,
            period_s,
            applied_nm: [0.0; JOINTS],
            kind: drive_kind::START,
            brake: 0,
            clamped: 0,
            status: 0,
            dac_codes: [0; JOINTS],
            stop_cause: 0,
        };
        drive_out.send(start)?;
        let mut stale_frames = 0;
        let plant =
            wait_for(plant_in, "plant-sim", (0, |f: &PlantFrame| f.k), &mut stale_frames, (&stop, poll))?;
        let regs = Registers { encoder, dac, period_s, drive_out };
        Ok(LockstepFpga { regs, plant_in, plant, stop, poll, stale_frames })
    }
}

impl Drive<JOINTS> for LockstepFpga<'_> {
    type Error = BridgeError;

    fn latch(&mut self, _tick: DriveTick) -> Result<Latched<JOINTS>, BridgeError> {
        let counts = self.regs.encoder.latch(&VecN::from(self.plant.q));
        Ok(Latched { counts, fresh: true, age_ns: 0, stalled: false, fault: self.plant.fault != 0 })
    }

    /// The write, then `PlantFrame{k+1}`: the plant has integrated the period under it.
    fn write(
        &mut self,
        tick: DriveTick,
        command: DriveCommand<JOINTS>,
        flags: u32,
    ) -> Result<DriveWrite<JOINTS>, BridgeError> {
        let written = self.regs.write(tick, command, flags)?;
        let next = tick.k + 1;
        let waiting = (&self.stop, self.poll);
        self.plant = wait_for(
            self.plant_in,
            "plant-sim",
            (next, |f: &PlantFrame| f.k),
            &mut self.stale_frames,
            waiting,
        )?;
        Ok(written)
    }
}

/// The FPGA on the wall clock: a latch takes the plant's state at the tick (waiting for it at
/// most half the deadline), a write returns at once.
#[derive(Debug)]
pub struct RealtimeFpga<'a> {
    regs: Registers<'a>,
    plant_in: &'a Inlet<PlantFrame>,
    /// How long after its tick a latch may wait for the state at the tick.
    latch_wait_ns: u64,
    /// The latched states and what they say of the plant's timing (for the deadline report).
    pub latch: Latch,
}

impl<'a> RealtimeFpga<'a> {
    pub fn new(
        (encoder, dac): (Encoder<JOINTS>, Dac<JOINTS>),
        period_s: f64,
        deadline_ns: u64,
        drive_out: &'a Outlet<DriveFrame>,
        plant_in: &'a Inlet<PlantFrame>,
    ) -> Self {
        let regs = Registers { encoder, dac, period_s, drive_out };
        RealtimeFpga { regs, plant_in, latch_wait_ns: deadline_ns / 2, latch: Latch::default() }
    }
}

impl Drive<JOINTS> for RealtimeFpga<'_> {
    type Error = BridgeError;

    fn latch(&mut self, tick: DriveTick) -> Result<Latched<JOINTS>, BridgeError> {
        let t_k = tick.k as f64 * self.regs.period_s;
        let wait_until = tick.t_tick_ns + self.latch_wait_ns;
        let Some((plant, fresh, stalled)) = self.latch.at_tick(self.plant_in, tick.k, t_k, wait_until)?
        else {
            return Err(BridgeError::PeerTimeout { peer: "plant-sim", cycle: tick.k, waited_s: 0 });
        };
        Ok(Latched {
            counts: self.regs.encoder.latch(&VecN::from(plant.q)),
            fresh,
            age_ns: ((t_k - plant.t_s) * 1e9).max(0.0) as u64,
            stalled,
            fault: plant.fault != 0,
        })
    }

    fn write(
        &mut self,
        tick: DriveTick,
        command: DriveCommand<JOINTS>,
        flags: u32,
    ) -> Result<DriveWrite<JOINTS>, BridgeError> {
        self.regs.write(tick, command, flags)
    }
}
