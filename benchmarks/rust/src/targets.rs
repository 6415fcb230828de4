//! The timed units: the bundle step, the EKF step alone, SVF + ID, GRF, and the node's full
//! per-cycle call.
//!
//! Each unit owns its estimator and a pre-generated buffer of one period of inputs
//! ([`crate::trajectory`]); [`Unit::input`] builds the input of step `k` (outside the timed
//! region) and [`Unit::run`] is the timed call. The EKF's inputs are what the bundle feeds it on
//! the same period (its GRF torques `u~` and the encoder readings), so the EKF alone sees exactly
//! the load it sees inside the bundle.

use std::hint::black_box;

use orthosis_estimator::grf::InsoleForces;
use orthosis_estimator::node::{Node, NodeConfig, RxFrame, Verdict};
use orthosis_estimator::observer::EncoderMeasurement;
use orthosis_estimator::wire::{
    AliveCounter, DriveFeedback, DriveState, Insole, JointEncoder, SampleFrames, WireFrame,
    FRAME_LEN,
};
use orthosis_estimator::{
    Estimator, EstimatorConfig, GrfEstimator, Model, Observer, Sample, Svf, Vector2,
};

use crate::trajectory::{samples, TrajectoryOptions, PERIOD_SAMPLES};

/// A timed unit of work.
pub trait Unit {
    /// The input of one step.
    type Input: Copy;
    /// Short name (the key in the harness's JSON).
    const NAME: &'static str;
    /// The input of step `k` (any `k`: the inputs repeat with the period).
    fn input(&self, k: usize) -> Self::Input;
    /// One step; returns one number of the result so that nothing is optimized away.
    fn run(&mut self, input: &Self::Input) -> f64;
}

/// The period's samples and the bundle's GRF torques on them.
#[derive(Debug, Clone)]
pub struct Inputs {
    /// One period of samples (`time_us = k * 1000`).
    pub samples: Vec<Sample>,
    /// The bundle's `u~` (GRF torques) at each sample of the period, after one period of warm-up.
    pub u_tilde: Vec<Vector2>,
    /// The SVF acceleration of `phi1` at each sample (the input of GRF's optional inertia term).
    pub phi1_dd: Vec<f64>,
}

impl Inputs {
    /// Generates one period with `opts` and runs the default bundle over it twice (the second
    /// pass gives the recorded `u~`).
    pub fn new(opts: &TrajectoryOptions) -> Self {
        let samples = samples(PERIOD_SAMPLES, opts);
        let mut est = new_bundle();
        let mut u_tilde = Vec::with_capacity(samples.len());
        let mut phi1_dd = Vec::with_capacity(samples.len());
        for pass in 0..2 {
            for (k, s) in samples.iter().enumerate() {
                let mut s = *s;
                s.time_us = ((pass * samples.len() + k) as u64) * 1000;
                let e = est.step(&s);
                if pass == 1 {
                    u_tilde.push(e.grf);
                    phi1_dd.push(e.svf[0].z);
                }
            }
        }
        Self {
            samples,
            u_tilde,
            phi1_dd,
        }
    }

    fn index(&self, k: usize) -> usize {
        k % self.samples.len()
    }

    fn sample(&self, k: usize) -> Sample {
        let mut s = self.samples[self.index(k)];
        s.time_us = k as u64 * 1000;
        s
    }
}

/// The default bundle (Table 1 "Ref.", balanced seat, the paper's noise densities).
pub fn new_bundle() -> Estimator {
    Estimator::new(EstimatorConfig::default())
        .unwrap_or_else(|e| panic!("the default configuration is valid: {e}"))
}

/// The full bundle step: SVF + ID, GRF and the EKF on one sample.
pub struct BundleUnit {
    inputs: Inputs,
    est: Estimator,
}

impl BundleUnit {
    /// A fresh bundle over `inputs`.
    pub fn new(inputs: Inputs) -> Self {
        Self {
            inputs,
            est: new_bundle(),
        }
    }
}

impl Unit for BundleUnit {
    type Input = Sample;
    const NAME: &'static str = "bundle";
    #[inline(always)]
    fn input(&self, k: usize) -> Sample {
        self.inputs.sample(k)
    }
    #[inline(always)]
    fn run(&mut self, s: &Sample) -> f64 {
        let e = black_box(self.est.step(black_box(s)));
        e.obs.y
    }
}

/// The bundle step with the model shear in the GRF input: an insole without shear sensing
/// (`grf_shear` false, `model_shear` true), the per-step path of a calibrated model.
pub struct BundleModelShearUnit {
    inputs: Inputs,
    est: Estimator,
}

impl BundleModelShearUnit {
    /// A fresh bundle with the model shear over `inputs`.
    pub fn new(inputs: Inputs) -> Self {
        let cfg = EstimatorConfig {
            grf_shear: false,
            model_shear: true,
            ..EstimatorConfig::default()
        };
        Self {
            inputs,
            est: Estimator::new(cfg)
                .unwrap_or_else(|e| panic!("the model-shear configuration is valid: {e}")),
        }
    }
}

impl Unit for BundleModelShearUnit {
    type Input = Sample;
    const NAME: &'static str = "bundle_model_shear";
    #[inline(always)]
    fn input(&self, k: usize) -> Sample {
        self.inputs.sample(k)
    }
    #[inline(always)]
    fn run(&mut self, s: &Sample) -> f64 {
        let e = black_box(self.est.step(black_box(s)));
        e.obs.y
    }
}

/// The EKF step alone (predict with RK4 and the covariance, two scalar Joseph updates).
pub struct EkfUnit {
    inputs: Inputs,
    obs: Observer,
}

impl EkfUnit {
    /// The bundle's observer, started on the first sample of `inputs`.
    pub fn new(inputs: Inputs) -> Self {
        let est = new_bundle();
        let mut obs = *est.observer();
        let s = inputs.samples[0];
        let q = Vector2::new(s.ankle_angle_rad, s.ankle_angle_rad - s.knee_flexion_rad);
        obs.start(&q, &inputs.u_tilde[0]);
        Self { inputs, obs }
    }
}

impl Unit for EkfUnit {
    type Input = (Vector2, EncoderMeasurement);
    const NAME: &'static str = "ekf";
    #[inline(always)]
    fn input(&self, k: usize) -> Self::Input {
        let i = self.inputs.index(k);
        let s = &self.inputs.samples[i];
        (
            self.inputs.u_tilde[i],
            EncoderMeasurement {
                ankle_rad: Some(s.ankle_angle_rad),
                knee_flexion_rad: Some(s.knee_flexion_rad),
            },
        )
    }
    #[inline(always)]
    fn run(&mut self, (u, m): &Self::Input) -> f64 {
        let out = black_box(self.obs.step(black_box(u), black_box(m)));
        out.torque.y
    }
}

/// The SVF on both angles followed by inverse dynamics (20).
pub struct SvfIdUnit {
    inputs: Inputs,
    svf: [Svf; 2],
    model: Model,
}

impl SvfIdUnit {
    /// Filters with the bundle's cut-off and the bundle's model.
    pub fn new(inputs: Inputs) -> Self {
        let est = new_bundle();
        let cfg = est.config();
        let svf = Svf::new(cfg.cutoff_hz, cfg.dt)
            .unwrap_or_else(|e| panic!("the default filter is valid: {e}"));
        Self {
            inputs,
            svf: [svf, svf],
            model: *est.model(),
        }
    }
}

impl Unit for SvfIdUnit {
    type Input = Vector2;
    const NAME: &'static str = "svf_id";
    #[inline(always)]
    fn input(&self, k: usize) -> Vector2 {
        let s = &self.inputs.samples[self.inputs.index(k)];
        Vector2::new(s.ankle_angle_rad, s.ankle_angle_rad - s.knee_flexion_rad)
    }
    #[inline(always)]
    fn run(&mut self, q: &Vector2) -> f64 {
        let q = black_box(q);
        let y1 = self.svf[0].update(q.x);
        let y2 = self.svf[1].update(q.y);
        let u = self.model.inverse(
            &Vector2::new(y1.x, y2.x),
            &Vector2::new(y1.y, y2.y),
            &Vector2::new(y1.z, y2.z),
        );
        black_box(u).y
    }
}

/// GRF statics (21)-(27) from the insole and the ankle angle.
pub struct GrfUnit {
    inputs: Inputs,
    grf: GrfEstimator,
}

impl GrfUnit {
    /// The bundle's GRF estimator settings (shear on, inertia term off).
    pub fn new(inputs: Inputs) -> Self {
        let cfg = EstimatorConfig::default();
        Self {
            inputs,
            grf: GrfEstimator::new(&cfg.body, cfg.foot, cfg.grf_shear, cfg.grf_inertia),
        }
    }
}

impl Unit for GrfUnit {
    type Input = (InsoleForces, f64, f64);
    const NAME: &'static str = "grf";
    #[inline(always)]
    fn input(&self, k: usize) -> Self::Input {
        let i = self.inputs.index(k);
        let s = &self.inputs.samples[i];
        (s.insole, s.ankle_angle_rad, self.inputs.phi1_dd[i])
    }
    #[inline(always)]
    fn run(&mut self, (f, phi1, phi1_dd): &Self::Input) -> f64 {
        let u = self
            .grf
            .torques(black_box(f), black_box(*phi1), black_box(*phi1_dd));
        black_box(u).y
    }
}

/// The full per-cycle call of the estimator node ([`Node::cycle`]): decode and E2E-check the
/// cycle's three sensor frames (joint encoder, insole, drive feedback), plausibility, the bundle
/// step, supervision, the assist law, command shaping and the encoded command (and, every tenth
/// cycle, status) frame. The frames are encoded beforehand (the plant's side of the bus); the
/// timed call gets them as received.
pub struct NodeUnit {
    frames: Vec<[[u8; FRAME_LEN]; 3]>,
    node: Node,
    verdicts: [Verdict; 3],
}

impl NodeUnit {
    /// The default node over `inputs` (alive counters `k mod 15`: the period of 4500 cycles is
    /// a multiple of 15, so the counters stay in sequence across the repetitions).
    pub fn new(inputs: Inputs) -> Self {
        let frames = inputs
            .samples
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let counter = AliveCounter::nth(k as u64);
                // The sensors echo the SYNC they sampled on: the node's command of cycle k.
                let [enc, ins] = SampleFrames::new(s, Some(counter))
                    .encode(counter)
                    .unwrap_or_else(|e| panic!("sample {k} does not encode: {e:?}"));
                let drive = DriveFeedback {
                    state: DriveState::Enabled,
                    motor_torque_nm: 0.0,
                    last_command_counter: None,
                };
                let drive = drive
                    .encode(counter)
                    .unwrap_or_else(|e| panic!("frame {k} does not encode: {e:?}"));
                [enc.data, ins.data, drive.data]
            })
            .collect();
        let node = Node::new(NodeConfig::default())
            .unwrap_or_else(|e| panic!("the default node configuration is valid: {e}"));
        Self {
            frames,
            node,
            verdicts: [Verdict::Accepted; 3],
        }
    }

    /// The node (to inspect its state after a run).
    pub fn node(&self) -> &Node {
        &self.node
    }

    /// One more cycle `k`, untimed, with its whole output (a check that the node assists
    /// normally on the benchmark's input: every frame accepted, no fault).
    pub fn cycle_output(&mut self, k: usize) -> orthosis_estimator::node::CycleOutput {
        let rx = sample_rx(&self.frames[k % self.frames.len()]);
        self.node
            .cycle(k as u64, &rx, &mut self.verdicts, 50.0, false)
    }

    /// The verdicts of the last cycle's frames.
    pub fn verdicts(&self) -> &[Verdict; 3] {
        &self.verdicts
    }
}

impl Unit for NodeUnit {
    type Input = usize;
    const NAME: &'static str = "node_cycle";
    #[inline(always)]
    fn input(&self, k: usize) -> usize {
        k
    }
    #[inline(always)]
    fn run(&mut self, k: &usize) -> f64 {
        let k = *black_box(k);
        let rx = sample_rx(&self.frames[k % self.frames.len()]);
        let out = black_box(
            self.node
                .cycle(k as u64, &rx, &mut self.verdicts, 50.0, false),
        );
        out.command_nm
    }
}

/// A received frame with a contract ID.
#[inline(always)]
fn contract_rx(id: u16, data: &[u8]) -> RxFrame<'_> {
    RxFrame {
        id: u32::from(id),
        data,
    }
}

/// The three frames of one sample (encoder, insole, drive) as the node receives them.
#[inline(always)]
fn sample_rx(frames: &[[u8; FRAME_LEN]; 3]) -> [RxFrame<'_>; 3] {
    let [enc, ins, drive] = frames;
    [
        contract_rx(JointEncoder::ID, enc),
        contract_rx(Insole::ID, ins),
        contract_rx(DriveFeedback::ID, drive),
    ]
}

/// The node's worst cycle: the delay horizon at its largest
/// ([`orthosis_estimator::node::MAX_DELAY_HORIZON_CYCLES`], 8) and every sensor reading of 9
/// samples arriving in one cycle, which then steps all 9 (the catch-up after a delay burst,
/// [`orthosis_estimator::node::MAX_STEPS_PER_CYCLE`]). One step of this unit is such a group of
/// 9 cycles: 8 cycles in which only the drive's frame comes (the samples wait) and the cycle that
/// steps the 9 samples; its cost bounds the worst cycle from above.
pub struct NodeCatchUpUnit {
    frames: Vec<[[u8; FRAME_LEN]; 3]>,
    node: Node,
    verdicts: [Verdict; 19],
}

impl NodeCatchUpUnit {
    /// Cycles per step: the samples of a group are stepped together in its last cycle.
    pub const GROUP: usize = orthosis_estimator::node::MAX_STEPS_PER_CYCLE;

    /// The node with the largest horizon over `inputs` (the period, 4500 samples, is a multiple
    /// of both 9 and 15: the groups and the counters stay aligned across repetitions).
    pub fn new(inputs: Inputs) -> Self {
        let frames = NodeUnit::new(inputs).frames;
        let cfg = NodeConfig {
            delay_horizon_cycles: orthosis_estimator::node::MAX_DELAY_HORIZON_CYCLES,
            ..NodeConfig::default()
        };
        let node = Node::new(cfg)
            .unwrap_or_else(|e| panic!("the catch-up node configuration is valid: {e}"));
        Self {
            frames,
            node,
            verdicts: [Verdict::Accepted; 19],
        }
    }

    /// The node (to inspect its state after a run).
    pub fn node(&self) -> &Node {
        &self.node
    }
}

impl Unit for NodeCatchUpUnit {
    type Input = usize;
    const NAME: &'static str = "node_catchup";
    #[inline(always)]
    fn input(&self, k: usize) -> usize {
        k
    }
    #[inline(always)]
    fn run(&mut self, k: &usize) -> f64 {
        let k = *black_box(k);
        let period = self.frames.len();
        let first = k * Self::GROUP;
        let mut acc = 0.0;
        for j in 0..Self::GROUP {
            let c = first + j;
            let drive = &self.frames[c % period][2];
            let mut rx = [contract_rx(DriveFeedback::ID, drive); 19];
            let mut n = 1;
            if j + 1 == Self::GROUP {
                for s in first..=c {
                    let [enc, ins, _] = &self.frames[s % period];
                    rx[n] = contract_rx(JointEncoder::ID, enc);
                    rx[n + 1] = contract_rx(Insole::ID, ins);
                    n += 2;
                }
            }
            let out = black_box(self.node.cycle(
                c as u64,
                &rx[..n],
                &mut self.verdicts[..n],
                50.0,
                false,
            ));
            acc += out.command_nm;
        }
        acc
    }
}
