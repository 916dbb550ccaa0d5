//! The drive emulation of the NI PXI FPGA interface (DESIGN.md, "One cycle"): encoder counter
//! registers and the DAC. One module, used by `hw-bridge` and by the in-process `ftcctl sim`, so
//! both paths compute the same numbers.
//!
//! Encoders (MODEL.md, Section 6.1): `lines`-line incremental encoders on the motors, ×4
//! quadrature, gear `ratio`:1, so one count is 2π/(4·lines·ratio) rad at the joint. The register
//! is an `i32` that wraps like a real counter; [`EncoderDecoder`] unwraps it.
//!
//! DAC: 16-bit codes for ±`volts_full_scale`, `nm_per_volt` per joint; commands beyond the torque
//! limit (the smaller of the URDF effort and the DAC full scale) are clamped and counted.

use crate::model::dynamics::VecN;

/// Joint angle ↔ motor quadrature counts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Encoder<const N: usize> {
    counts_per_rad: [f64; N],
}

impl<const N: usize> Encoder<N> {
    /// `lines` per motor revolution, decoded ×4, through gears `ratio`:1.
    pub fn new(lines: u32, ratio: &VecN<N>) -> Self {
        let per_rev = 4.0 * f64::from(lines);
        Encoder { counts_per_rad: std::array::from_fn(|i| per_rev * ratio[i] / std::f64::consts::TAU) }
    }

    /// One count in rad, per joint.
    pub fn resolution_rad(&self) -> VecN<N> {
        VecN::from_fn(|i, _| 1.0 / self.counts_per_rad[i])
    }

    /// The counter registers for joint angles `q` (rounded to whole counts, wrapping i32).
    pub fn latch(&self, q: &VecN<N>) -> [i32; N] {
        std::array::from_fn(|i| {
            let counts = (q[i] * self.counts_per_rad[i]).round();
            // Two's-complement wrap of the multi-turn count, as the hardware register does.
            (counts.rem_euclid(4_294_967_296.0) as u64 as u32) as i32
        })
    }

    /// Counts (unwrapped) to joint angle.
    pub fn angle(&self, counts: &[i64; N]) -> VecN<N> {
        VecN::from_fn(|i, _| counts[i] as f64 / self.counts_per_rad[i])
    }
}

/// Turns wrapping counter registers into a continuous multi-turn count (the controller side).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EncoderDecoder<const N: usize> {
    last: [i32; N],
    total: [i64; N],
    started: bool,
}

impl<const N: usize> Default for EncoderDecoder<N> {
    fn default() -> Self {
        EncoderDecoder { last: [0; N], total: [0; N], started: false }
    }
}

impl<const N: usize> EncoderDecoder<N> {
    /// Reads the registers; the first read is taken as absolute (homed at q = 0 ↔ count 0).
    pub fn update(&mut self, registers: &[i32; N]) -> [i64; N] {
        for (i, &r) in registers.iter().enumerate() {
            self.total[i] = if self.started {
                self.total[i] + i64::from(r.wrapping_sub(self.last[i]))
            } else {
                i64::from(r)
            };
            self.last[i] = r;
        }
        self.started = true;
        self.total
    }
}

/// What the DAC did with one torque command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DacOutput<const N: usize> {
    pub codes: [i16; N],
    /// The torque the drives apply (quantised, clamped), N·m.
    pub applied_nm: VecN<N>,
    /// Which joints were clamped at their limit.
    pub clamped: [bool; N],
}

/// The DAC: torque command → 16-bit code → applied torque.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dac<const N: usize> {
    nm_per_code: [f64; N],
    limit_nm: [f64; N],
}

/// Largest positive 16-bit DAC code (+full scale).
pub const DAC_FULL_SCALE_CODE: f64 = 32767.0;

impl<const N: usize> Dac<N> {
    /// `nm_per_volt` per joint, `volts_full_scale` at code ±32767, and the torque limits (URDF
    /// effort); the effective limit is the smaller of the two.
    pub fn new(nm_per_volt: &VecN<N>, volts_full_scale: f64, effort_nm: &[f64; N]) -> Self {
        let full_nm: [f64; N] = std::array::from_fn(|i| nm_per_volt[i] * volts_full_scale);
        Dac {
            nm_per_code: std::array::from_fn(|i| full_nm[i] / DAC_FULL_SCALE_CODE),
            limit_nm: std::array::from_fn(|i| full_nm[i].min(effort_nm[i])),
        }
    }

    /// The torque limit per joint (N·m).
    pub fn limit_nm(&self) -> VecN<N> {
        VecN::from_column_slice(&self.limit_nm)
    }

    /// Writes a command. The caller refuses non-finite commands before this (the bridge faults
    /// on them); here a NaN would be written as code 0.
    pub fn write(&self, tau_nm: &VecN<N>) -> DacOutput<N> {
        let mut out = DacOutput { codes: [0; N], applied_nm: VecN::zeros(), clamped: [false; N] };
        for i in 0..N {
            let lim = self.limit_nm[i];
            let t = tau_nm[i];
            out.clamped[i] = t.abs() > lim;
            let code = (t.clamp(-lim, lim) / self.nm_per_code[i]).round();
            let code =
                if code.is_finite() { code.clamp(-DAC_FULL_SCALE_CODE, DAC_FULL_SCALE_CODE) } else { 0.0 };
            out.codes[i] = code as i16;
            out.applied_nm[i] = code * self.nm_per_code[i];
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoder_resolution_and_rounding() {
        let enc = Encoder::<3>::new(2048, &VecN::<3>::new(120.0, 120.0, 100.0));
        let res = enc.resolution_rad();
        assert!((res[0] - std::f64::consts::TAU / (8192.0 * 120.0)).abs() < 1e-18);
        assert!((res[2] - std::f64::consts::TAU / (8192.0 * 100.0)).abs() < 1e-18);
        let q = VecN::<3>::new(0.3, -0.7, 1.0);
        let regs = enc.latch(&q);
        let back = enc.angle(&regs.map(i64::from));
        for i in 0..3 {
            assert!((back[i] - q[i]).abs() <= 0.5 * res[i] + 1e-15);
        }
        assert_eq!(enc.latch(&VecN::<3>::new(0.4 * res[0], -0.6 * res[1], 0.0)), [0, -1, 0]);
    }

    #[test]
    fn registers_wrap_and_the_decoder_unwraps() {
        // A huge gear ratio so a modest angle runs the i32 register over.
        let enc = Encoder::<1>::new(2048, &VecN::<1>::new(1.0e6));
        let mut dec = EncoderDecoder::<1>::default();
        let step = 2.0e-3;
        let mut q = 0.0;
        let mut wrapped = false;
        for _ in 0..2000 {
            q += step;
            let reg = enc.latch(&VecN::<1>::new(q));
            wrapped |= reg[0] < 0;
            let total = dec.update(&reg);
            assert!((enc.angle(&total)[0] - q).abs() < 1e-6);
        }
        assert!(wrapped, "the test must really wrap the register");
    }

    #[test]
    fn dac_quantises_and_clamps() {
        let dac = Dac::<2>::new(&VecN::<2>::new(150.0, 80.0), 10.0, &[1500.0, 500.0]);
        assert_eq!(dac.limit_nm(), VecN::<2>::new(1500.0, 500.0));
        let out = dac.write(&VecN::<2>::new(100.0, -900.0));
        assert_eq!(out.clamped, [false, true]);
        assert!((out.applied_nm[0] - 100.0).abs() <= 0.5 * 1500.0 / 32767.0);
        assert!((out.applied_nm[1] + 500.0).abs() <= 0.5 * 800.0 / 32767.0);
        assert_eq!(out.codes[0], (100.0 / (1500.0 / 32767.0_f64)).round() as i16);
        let full = dac.write(&VecN::<2>::new(1e9, -1e9));
        assert_eq!(full.codes[0], 32767);
    }
}
