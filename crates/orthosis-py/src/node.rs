//! `NodeConfig`, `CycleResult` and `NodeCore`: the per-cycle core call of the estimator node.

use orthosis_estimator::node::{CycleOutput, Node, NodeConfig, RxFrame, Verdict};
use orthosis_estimator::Labelled;
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyDictMethods};

use crate::error::{py_err, FrameError, ParameterError};
use crate::estimator::PyEstimates;
use crate::settings::{self, config_class};

config_class! {
    /// Configuration of the node core: estimators, assist law, command limits, supervisor
    /// thresholds.
    ///
    /// The thresholds' meaning and the reactions they give: `crates/estimator/src/supervisor/` and
    /// docs/safety.md.
    PyNodeConfig(NodeConfig) as "NodeConfig" {
        core: NodeConfig,
        base: NodeConfig::default(),
        values: settings::same,
        // The node's constructor: every check of the core, the estimators' included.
        wrap: |c| Node::new(c).map(|_| c),
    }
}

/// `repr(x)`, shortened, for error messages.
fn repr(x: &Bound<'_, PyAny>) -> String {
    let r = x
        .repr()
        .map_or_else(|_| "<unprintable>".to_owned(), |r| r.to_string());
    if r.chars().count() > 80 {
        let mut s: String = r.chars().take(77).collect();
        s.push_str("...");
        s
    } else {
        r
    }
}

/// One stepped sample as Python sees it: (sample, complete, (ankle, knee, insole) valid,
/// [ID, GRF, OBS] knee torque (N m), (id_valid, grf_valid, obs_valid)).
type SteppedRow = (u64, bool, (bool, bool, bool), [f64; 3], (bool, bool, bool));

/// The result of one `NodeCore.cycle` call.
#[pyclass(
    name = "CycleResult",
    module = "orthosis._core",
    frozen,
    skip_from_py_object
)]
pub struct PyCycleResult {
    out: CycleOutput,
    verdicts: Vec<u16>,
    command_id: u16,
    call_ns: u64,
    stepped: Vec<SteppedRow>,
}

#[pymethods]
impl PyCycleResult {
    /// The sample the estimates belong to (the cycle whose SYNC it was taken on); None before
    /// the first sample was stepped.
    #[getter]
    fn sample(&self) -> Option<u64> {
        self.out.sample
    }
    /// Cycles between the estimates' sample and this cycle (0 in lockstep without delay).
    #[getter]
    fn estimate_age_cycles(&self) -> Option<u64> {
        self.out.sample.map(|_| self.out.estimate_age_cycles)
    }
    /// Samples stepped in this cycle (0 while waiting for a late reading, more on catch-up).
    #[getter]
    fn samples_stepped(&self) -> u8 {
        self.out.samples_stepped
    }
    /// The command held (no fresh, valid sample this cycle): its magnitude did not grow.
    #[getter]
    fn held(&self) -> bool {
        self.out.held
    }
    /// The samples stepped in this cycle, in sample order: tuples
    /// ``(sample, complete, (ankle, knee, insole) valid, (id_nm, grf_nm, obs_nm) knee torques,
    /// (id_valid, grf_valid, obs_valid))``; `complete`: every reading arrived within the
    /// horizon.
    #[getter]
    fn stepped(&self) -> Vec<SteppedRow> {
        self.stepped.clone()
    }
    /// Duration of the core call `Node::cycle` itself (ns), measured in Rust.
    #[getter]
    fn call_ns(&self) -> u64 {
        self.call_ns
    }
    /// CAN ID of the command frame.
    #[getter]
    fn command_id(&self) -> u16 {
        self.command_id
    }
    /// The KneeTorqueCommand frame data to send now (8 bytes).
    #[getter]
    fn command<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.out.command)
    }
    /// The EstimatorStatus frame data to send now, or None (sent every 10th cycle).
    #[getter]
    fn status<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyBytes>> {
        self.out.status.map(|s| PyBytes::new(py, &s))
    }
    /// One verdict code per input frame (0 = accepted and used).
    #[getter]
    fn verdicts(&self) -> Vec<u16> {
        self.verdicts.clone()
    }
    /// Cycle index.
    #[getter]
    fn cycle(&self) -> u64 {
        self.out.cycle
    }
    /// Cycle instant (us) = cycle * dt.
    #[getter]
    fn time_us(&self) -> u64 {
        self.out.estimates.time_us
    }
    /// Command (N m), > 0 extends the knee.
    #[getter]
    fn command_nm(&self) -> f64 {
        self.out.command_nm
    }
    /// Command mode: OFF, ASSIST, DEGRADED or ZERO_TORQUE.
    #[getter]
    fn mode(&self) -> &'static str {
        self.out.mode.label()
    }
    /// Supervisor state: INIT, CALIBRATING, STANDBY, ASSIST, DEGRADED or SAFE_STOP.
    #[getter]
    fn state(&self) -> &'static str {
        self.out.state.label()
    }
    /// Fault code name (NONE without a fault).
    #[getter]
    fn fault(&self) -> &'static str {
        self.out.fault.label()
    }
    /// Knee torque estimates (N m).
    #[getter]
    fn id_nm(&self) -> f64 {
        self.out.estimates.id.y
    }
    /// GRF knee torque (N m).
    #[getter]
    fn grf_nm(&self) -> f64 {
        self.out.estimates.grf.y
    }
    /// OBS knee torque (N m).
    #[getter]
    fn obs_nm(&self) -> f64 {
        self.out.estimates.obs.y
    }
    /// ID estimate valid this cycle.
    #[getter]
    fn id_valid(&self) -> bool {
        self.out.estimates.id_valid
    }
    /// GRF estimate valid this cycle.
    #[getter]
    fn grf_valid(&self) -> bool {
        self.out.estimates.grf_valid
    }
    /// OBS estimate valid this cycle.
    #[getter]
    fn obs_valid(&self) -> bool {
        self.out.estimates.obs_valid
    }
    /// Validity of (ankle, knee, insole) this cycle.
    #[getter]
    fn inputs_valid(&self) -> (bool, bool, bool) {
        let i = self.out.inputs;
        (i.ankle, i.knee, i.insole)
    }
    /// Drive feedback valid this cycle.
    #[getter]
    fn drive_valid(&self) -> bool {
        self.out.drive_valid
    }
    /// Last motor torque reported by the drive (N m).
    #[getter]
    fn motor_nm(&self) -> f64 {
        self.out.motor_nm
    }
    /// Knee torque of the assist source (N m).
    #[getter]
    fn source_nm(&self) -> f64 {
        self.out.source_nm
    }
    /// The wearer's share: source estimate minus the motor torque (N m).
    #[getter]
    fn wearer_nm(&self) -> f64 {
        self.out.source_nm - self.out.motor_nm
    }
    /// Active torque limit (N m).
    #[getter]
    fn limit_nm(&self) -> f64 {
        self.out.limit_nm
    }
    /// Frames rejected since the start.
    #[getter]
    fn rejected_total(&self) -> u64 {
        self.out.rejected_total
    }
    /// The full estimates of the cycle.
    #[getter]
    fn estimates(&self) -> PyEstimates {
        PyEstimates(self.out.estimates)
    }
    fn __repr__(&self) -> String {
        format!(
            "CycleResult(cycle={}, state={}, mode={}, fault={}, command_nm={:.3}, obs_nm={:.3})",
            self.out.cycle,
            self.out.state.label(),
            self.out.mode.label(),
            self.out.fault.label(),
            self.out.command_nm,
            self.out.estimates.obs.y
        )
    }
}

/// The estimator node's core: one `cycle` call per cycle does decode, E2E check,
/// plausibility, estimation, supervision, the assist law, command shaping and encoding.
///
/// Parameters
/// ----------
/// config : NodeConfig, optional
#[pyclass(name = "NodeCore", module = "orthosis._core", skip_from_py_object)]
pub struct PyNodeCore {
    inner: Box<Node>,
    verdict_buf: Vec<Verdict>,
}

#[pymethods]
impl PyNodeCore {
    /// Verdict names by code.
    #[classattr]
    #[allow(non_snake_case)]
    fn VERDICTS() -> Vec<&'static str> {
        Verdict::ALL.iter().map(|v| v.label()).collect()
    }

    #[new]
    #[pyo3(signature = (config=None))]
    fn new(config: Option<&PyNodeConfig>) -> PyResult<Self> {
        let cfg = config.map_or_else(NodeConfig::default, |c| c.0);
        let node = Node::new(cfg).map_err(py_err)?;
        Ok(Self {
            inner: Box::new(node),
            verdict_buf: Vec::with_capacity(64),
        })
    }

    /// The configuration.
    #[getter]
    fn config(&self) -> PyNodeConfig {
        PyNodeConfig(*self.inner.config())
    }

    /// One cycle. `frames`: list of `(can_id, data)` received for this cycle in arrival order;
    /// `last_call_us`: the previous call's duration (overrun check); `missed_deadline`: the
    /// previous command went out late; `sync_late`: this cycle's SYNC went out too late after
    /// the sample instant for its readings to be used (they are LATE, the sample lost). Never
    /// raises for bad frames.
    #[pyo3(signature = (cycle, frames, last_call_us=0.0, missed_deadline=false, sync_late=false))]
    fn cycle(
        &mut self,
        cycle: &Bound<'_, PyAny>,
        frames: &Bound<'_, PyAny>,
        last_call_us: f64,
        missed_deadline: bool,
        sync_late: bool,
    ) -> PyResult<PyCycleResult> {
        let cycle: u64 = cycle.extract().map_err(|_| {
            ParameterError::new_err(format!(
                "cycle must be an integer in 0..2**64, got {}",
                repr(cycle)
            ))
        })?;
        let items = frames.try_iter().map_err(|_| {
            FrameError::new_err(format!(
                "frames must be a list of (can_id, data) pairs, got {}",
                repr(frames)
            ))
        })?;
        let mut ids: Vec<u32> = Vec::new();
        let mut datas: Vec<Vec<u8>> = Vec::new();
        for (i, item) in items.enumerate() {
            let item = item?;
            let (id, data): (u32, Vec<u8>) = item.extract().map_err(|_| {
                FrameError::new_err(format!(
                    "frame {i}: each frame must be a (can_id: int in 0..2**32, data: bytes) \
                     pair, got {}",
                    repr(&item)
                ))
            })?;
            ids.push(id);
            datas.push(data);
        }
        let n = ids.len();
        let rx: Vec<RxFrame<'_>> = ids
            .iter()
            .zip(datas.iter())
            .map(|(id, d)| RxFrame {
                id: *id,
                data: d.as_slice(),
            })
            .collect();
        self.verdict_buf.clear();
        self.verdict_buf.resize(n, Verdict::Overflow);
        // The per-cycle core call itself (decode, check, estimate, supervise, shape, encode),
        // timed in Rust: the figure the overrun check and the timing reports use (DESIGN.md
        // section 8), free of the Python-side argument conversion and of the interpreter.
        if sync_late {
            self.inner.sync_late();
        }
        let started = std::time::Instant::now();
        let out = self.inner.cycle(
            cycle,
            &rx,
            &mut self.verdict_buf,
            last_call_us,
            missed_deadline,
        );
        let call_ns = u64::try_from(started.elapsed().as_nanos()).unwrap_or(u64::MAX);
        let stepped = self
            .inner
            .stepped_samples()
            .map(|st| {
                let e = &st.estimates;
                (
                    st.sample,
                    st.complete,
                    (st.inputs.ankle, st.inputs.knee, st.inputs.insole),
                    [e.id.y, e.grf.y, e.obs.y],
                    (e.id_valid, e.grf_valid, e.obs_valid),
                )
            })
            .collect();
        Ok(PyCycleResult {
            out,
            verdicts: self.verdict_buf.iter().map(|v| *v as u16).collect(),
            command_id: orthosis_estimator::wire::KNEE_TORQUE_COMMAND_ID,
            call_ns,
            stepped,
        })
    }

    /// The KneeTorqueCommand frame to send at the start of the next cycle, before anything
    /// else: the SYNC its sensors sample on (before the first cycle an OFF command at zero).
    fn sync_frame<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        PyBytes::new(py, &self.inner.sync_frame())
    }

    /// Samples stepped so far and lost (stepped without a reading): a dict with ``stepped``,
    /// ``lost``, ``lost_encoder``, ``lost_insole``.
    fn sample_counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let c = self.inner.sample_counts();
        let d = PyDict::new(py);
        d.set_item("stepped", c.stepped)?;
        d.set_item("lost", c.lost)?;
        d.set_item("lost_encoder", c.lost_encoder)?;
        d.set_item("lost_insole", c.lost_insole)?;
        Ok(d)
    }

    /// Received frames by verdict name since the start.
    fn verdict_counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (v, c) in Verdict::ALL.iter().zip(self.inner.verdict_counts().iter()) {
            d.set_item(v.label(), *c)?;
        }
        Ok(d)
    }

    /// Supervisor state name.
    #[getter]
    fn state(&self) -> &'static str {
        self.inner.supervisor().state().label()
    }

    /// Fault code name.
    #[getter]
    fn fault(&self) -> &'static str {
        self.inner.supervisor().fault().label()
    }

    /// The key settings (dt, the assist law, the hard limit, the delay horizon) and the state:
    /// supervisor state and fault, samples stepped and lost, the next sample to step.
    fn __repr__(&self) -> String {
        let c = self.inner.config();
        let n = self.inner.sample_counts();
        format!(
            "NodeCore(dt={:?}, assist_ratio={:?}, source='{}', hard_limit_nm={:?}, \
             delay_horizon_cycles={}, state='{}', fault='{}', samples_stepped={}, \
             samples_lost={}, next_sample={})",
            c.estimator.dt,
            c.assist_ratio,
            c.source.label(),
            c.shaping.hard_limit_nm,
            c.delay_horizon_cycles,
            self.inner.supervisor().state().label(),
            self.inner.supervisor().fault().label(),
            n.stepped,
            n.lost,
            self.inner.next_sample()
        )
    }
}
