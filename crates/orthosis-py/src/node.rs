//! `NodeConfig`, `CycleResult` and `NodeCore`: the per-cycle core call of the estimator node.

use orthosis_estimator::node::{AssistSource, CycleOutput, Node, NodeConfig, RxFrame, Verdict};
use orthosis_estimator::supervisor::{ShapingConfig, SupervisorConfig};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict, PyDictMethods};

use crate::error::{config_error, error, param_error};
use crate::estimator::{PyEstimates, PyEstimatorConfig};

/// Configuration of the node core: estimators, assist law, supervisor thresholds, limits.
///
/// Parameters
/// ----------
/// estimator : EstimatorConfig, optional
///     The estimators' own model and settings.
/// assist_ratio : float
///     a = motor / wearer torque (default 0.5); the command is a / (1 + a) * T^.
/// source : {"OBS", "GRF", "ID"}
///     Estimate the command follows (default "OBS").
/// hard_limit_nm : float
///     Hard magnitude limit of the command (N m, default 120); the bus can only lower it.
/// rate_limit_nm_per_s : float
///     Rate limit of the command (N m/s, default 2000).
/// cycle_budget_us : float
///     Overrun budget of one core call as measured by the caller (us, default 500).
/// require_drive_feedback : bool
///     Drive feedback frames are a required input (default True).
/// degrade_after, safe_stop_after, recover_after : int
///     Ladder thresholds in cycles (defaults 4, 10, 20).
/// safe_stop_ramp_rising_s, safe_stop_ramp_static_s : float
///     Safe-stop ramp times (s, defaults 0.3, 0.05): the rising one while the wearer is
///     supported (|command| >= 10 N m: mid-rise), the static one otherwise (seated, standing)
///     and for an e-stop; never faster than the rate limit.
/// degraded_ramp_s : float
///     Assist gain ramp in DEGRADED and on ramp-in (s, default 0.1).
/// startup_cycles : int
///     Cycles after start before assisting (default 250).
/// self_check_cycles : int
///     Healthy cycles the self-check needs after a re-enable (default 50).
/// innovation_gate_rad : float
///     Divergence gate on the EKF innovation (rad, default 0.01).
/// max_disturbance_nm, max_disturbance_rate_nm_s : float
///     Divergence gates on z^ and its rate (defaults 150 N m, 5000 N m/s).
/// max_joint_speed_rad_s : float
///     Angle-change plausibility (rad/s, default 15).
#[pyclass(
    name = "NodeConfig",
    module = "orthosis._core",
    frozen,
    skip_from_py_object
)]
#[derive(Clone)]
pub struct PyNodeConfig(pub NodeConfig);

#[pymethods]
impl PyNodeConfig {
    #[new]
    #[pyo3(signature = (estimator=None, assist_ratio=0.5, source="OBS", hard_limit_nm=120.0, rate_limit_nm_per_s=2000.0, cycle_budget_us=500.0, require_drive_feedback=true, degrade_after=4, safe_stop_after=10, recover_after=20, safe_stop_ramp_rising_s=0.3, safe_stop_ramp_static_s=0.05, degraded_ramp_s=0.1, startup_cycles=250, self_check_cycles=50, innovation_gate_rad=0.01, max_disturbance_nm=150.0, max_disturbance_rate_nm_s=5000.0, max_joint_speed_rad_s=15.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        estimator: Option<&PyEstimatorConfig>,
        assist_ratio: f64,
        source: &str,
        hard_limit_nm: f64,
        rate_limit_nm_per_s: f64,
        cycle_budget_us: f64,
        require_drive_feedback: bool,
        degrade_after: i64,
        safe_stop_after: i64,
        recover_after: i64,
        safe_stop_ramp_rising_s: f64,
        safe_stop_ramp_static_s: f64,
        degraded_ramp_s: f64,
        startup_cycles: i64,
        self_check_cycles: i64,
        innovation_gate_rad: f64,
        max_disturbance_nm: f64,
        max_disturbance_rate_nm_s: f64,
        max_joint_speed_rad_s: f64,
    ) -> PyResult<Self> {
        let source = match source {
            "OBS" => AssistSource::Obs,
            "GRF" => AssistSource::Grf,
            "ID" => AssistSource::Id,
            other => {
                return Err(config_error(
                    py,
                    format!("unknown assist source `{other}`: use \"OBS\", \"GRF\" or \"ID\""),
                ))
            }
        };
        if !(assist_ratio.is_finite() && assist_ratio >= 0.0) {
            return Err(error(
                py,
                "ParameterError",
                format!("parameter `assist_ratio` must be finite and >= 0, got {assist_ratio}"),
            ));
        }
        for (name, x) in [
            ("hard_limit_nm", hard_limit_nm),
            ("rate_limit_nm_per_s", rate_limit_nm_per_s),
            ("cycle_budget_us", cycle_budget_us),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(error(
                    py,
                    "ParameterError",
                    format!("parameter `{name}` must be positive and finite, got {x}"),
                ));
            }
        }
        if hard_limit_nm > 300.0 {
            return Err(error(
                py,
                "ParameterError",
                format!("parameter `hard_limit_nm` must be <= 300 (the command frame's range), got {hard_limit_nm}"),
            ));
        }
        let count = |name: &str, x: i64, max: i64| -> PyResult<i64> {
            if (0..=max).contains(&x) {
                Ok(x)
            } else {
                Err(error(
                    py,
                    "ParameterError",
                    format!("parameter `{name}` must be a count of cycles in 0..={max}, got {x}"),
                ))
            }
        };
        let u16_max = i64::from(u16::MAX);
        let degrade_after = count("degrade_after", degrade_after, u16_max)? as u16;
        let safe_stop_after = count("safe_stop_after", safe_stop_after, u16_max)? as u16;
        let recover_after = count("recover_after", recover_after, u16_max)? as u16;
        let self_check_cycles = count("self_check_cycles", self_check_cycles, u16_max)? as u16;
        let startup_cycles = count("startup_cycles", startup_cycles, i64::from(u32::MAX))? as u32;
        if degrade_after == 0
            || safe_stop_after <= degrade_after
            || recover_after == 0
            || self_check_cycles == 0
        {
            return Err(error(
                py,
                "ParameterError",
                "ladder thresholds need 0 < degrade_after < safe_stop_after, recover_after > 0, self_check_cycles > 0",
            ));
        }
        for (name, x) in [
            ("safe_stop_ramp_rising_s", safe_stop_ramp_rising_s),
            ("safe_stop_ramp_static_s", safe_stop_ramp_static_s),
            ("degraded_ramp_s", degraded_ramp_s),
            ("innovation_gate_rad", innovation_gate_rad),
            ("max_disturbance_nm", max_disturbance_nm),
            ("max_disturbance_rate_nm_s", max_disturbance_rate_nm_s),
            ("max_joint_speed_rad_s", max_joint_speed_rad_s),
        ] {
            if !(x.is_finite() && x > 0.0) {
                return Err(error(
                    py,
                    "ParameterError",
                    format!("parameter `{name}` must be positive and finite, got {x}"),
                ));
            }
        }
        let sup = SupervisorConfig {
            degrade_after,
            safe_stop_after,
            recover_after,
            degraded_ramp_s,
            safe_stop_ramp_rising_s,
            safe_stop_ramp_static_s,
            startup_cycles,
            self_check_cycles,
            innovation_gate_rad,
            max_disturbance_nm,
            max_disturbance_rate_nm_s,
            max_joint_speed_rad_s,
            cycle_budget_us,
            require_drive_feedback,
            ..SupervisorConfig::default()
        };
        let cfg = NodeConfig {
            estimator: estimator.map_or_else(Default::default, |e| e.0),
            assist_ratio,
            source,
            supervisor: sup,
            shaping: ShapingConfig {
                hard_limit_nm,
                rate_limit_nm_s: rate_limit_nm_per_s,
                ..ShapingConfig::default()
            },
        };
        Node::new(cfg).map_err(|e| param_error(py, e))?;
        Ok(Self(cfg))
    }

    /// The estimators' configuration.
    #[getter]
    fn estimator(&self) -> PyEstimatorConfig {
        PyEstimatorConfig(self.0.estimator)
    }
    /// a = motor / wearer torque.
    #[getter]
    fn assist_ratio(&self) -> f64 {
        self.0.assist_ratio
    }
    /// Estimate the command follows: "OBS", "GRF" or "ID".
    #[getter]
    fn source(&self) -> &'static str {
        source_name(self.0.source)
    }
    /// Hard magnitude limit of the command (N m).
    #[getter]
    fn hard_limit_nm(&self) -> f64 {
        self.0.shaping.hard_limit_nm
    }
    /// Rate limit of the command (N m/s).
    #[getter]
    fn rate_limit_nm_per_s(&self) -> f64 {
        self.0.shaping.rate_limit_nm_s
    }
    /// Overrun budget of one core call (us).
    #[getter]
    fn cycle_budget_us(&self) -> f64 {
        self.0.supervisor.cycle_budget_us
    }

    /// Every setting as plain Python values (for sidecars and JSON).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let s = &self.0.supervisor;
        let sh = &self.0.shaping;
        d.set_item(
            "estimator",
            PyEstimatorConfig(self.0.estimator)
                .into_pyobject(py)?
                .call_method0("to_dict")?,
        )?;
        d.set_item("assist_ratio", self.0.assist_ratio)?;
        d.set_item("source", source_name(self.0.source))?;
        d.set_item("hard_limit_nm", sh.hard_limit_nm)?;
        d.set_item("rate_limit_nm_per_s", sh.rate_limit_nm_s)?;
        d.set_item("extension_band_rad", sh.extension_band_rad)?;
        d.set_item("extension_stop_rad", sh.extension_stop_rad)?;
        d.set_item("flexion_band_rad", sh.flexion_band_rad)?;
        d.set_item("flexion_stop_rad", sh.flexion_stop_rad)?;
        d.set_item("cycle_budget_us", s.cycle_budget_us)?;
        d.set_item("require_drive_feedback", s.require_drive_feedback)?;
        d.set_item("degrade_after", s.degrade_after)?;
        d.set_item("safe_stop_after", s.safe_stop_after)?;
        d.set_item("recover_after", s.recover_after)?;
        d.set_item("degraded_ramp_s", s.degraded_ramp_s)?;
        d.set_item("safe_stop_ramp_rising_s", s.safe_stop_ramp_rising_s)?;
        d.set_item("safe_stop_ramp_static_s", s.safe_stop_ramp_static_s)?;
        d.set_item("support_threshold_nm", s.support_threshold_nm)?;
        d.set_item("startup_cycles", s.startup_cycles)?;
        d.set_item("max_joint_speed_rad_s", s.max_joint_speed_rad_s)?;
        d.set_item(
            "normal_force_body_weights",
            (s.normal_force_body_weights.0, s.normal_force_body_weights.1),
        )?;
        d.set_item("innovation_gate_rad", s.innovation_gate_rad)?;
        d.set_item("innovation_cycles", s.innovation_cycles)?;
        d.set_item("max_disturbance_nm", s.max_disturbance_nm)?;
        d.set_item("max_disturbance_rate_nm_s", s.max_disturbance_rate_nm_s)?;
        d.set_item("overrun_cycles", s.overrun_cycles)?;
        d.set_item("self_check_cycles", s.self_check_cycles)?;
        d.set_item("max_frame_age_cycles", s.max_frame_age_cycles)?;
        Ok(d)
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let est = PyEstimatorConfig(self.0.estimator)
            .into_pyobject(py)?
            .repr()?
            .to_string();
        crate::convert::repr_from_dict("NodeConfig", &self.to_dict(py)?, &[("estimator", est)])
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

fn source_name(s: AssistSource) -> &'static str {
    match s {
        AssistSource::Obs => "OBS",
        AssistSource::Grf => "GRF",
        AssistSource::Id => "ID",
    }
}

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
}

#[pymethods]
impl PyCycleResult {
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
        Verdict::ALL.iter().map(|v| v.name()).collect()
    }

    #[new]
    #[pyo3(signature = (config=None))]
    fn new(py: Python<'_>, config: Option<&PyNodeConfig>) -> PyResult<Self> {
        let cfg = config.map_or_else(NodeConfig::default, |c| c.0);
        let node = Node::new(cfg).map_err(|e| param_error(py, e))?;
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
    /// previous command went out late. Never raises for bad frames.
    #[pyo3(signature = (cycle, frames, last_call_us=0.0, missed_deadline=false))]
    fn cycle(
        &mut self,
        py: Python<'_>,
        cycle: &Bound<'_, PyAny>,
        frames: &Bound<'_, PyAny>,
        last_call_us: f64,
        missed_deadline: bool,
    ) -> PyResult<PyCycleResult> {
        let cycle: u64 = cycle.extract().map_err(|_| {
            error(
                py,
                "ParameterError",
                format!("cycle must be an integer in 0..2**64, got {}", repr(cycle)),
            )
        })?;
        let items = frames.try_iter().map_err(|_| {
            error(
                py,
                "FrameError",
                format!(
                    "frames must be a list of (can_id, data) pairs, got {}",
                    repr(frames)
                ),
            )
        })?;
        let mut ids: Vec<u32> = Vec::new();
        let mut datas: Vec<Vec<u8>> = Vec::new();
        for (i, item) in items.enumerate() {
            let item = item?;
            let (id, data): (u32, Vec<u8>) = item.extract().map_err(|_| {
                error(
                    py,
                    "FrameError",
                    format!(
                        "frame {i}: each frame must be a (can_id: int in 0..2**32, data: bytes) \
                         pair, got {}",
                        repr(&item)
                    ),
                )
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
        let started = std::time::Instant::now();
        let out = self.inner.cycle(
            cycle,
            &rx,
            &mut self.verdict_buf,
            last_call_us,
            missed_deadline,
        );
        let call_ns = u64::try_from(started.elapsed().as_nanos()).unwrap_or(u64::MAX);
        Ok(PyCycleResult {
            out,
            verdicts: self.verdict_buf.iter().map(|v| *v as u16).collect(),
            command_id: orthosis_estimator::wire::KNEE_TORQUE_COMMAND_ID,
            call_ns,
        })
    }

    /// Received frames by verdict name since the start.
    fn verdict_counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (v, c) in Verdict::ALL.iter().zip(self.inner.verdict_counts().iter()) {
            d.set_item(v.name(), *c)?;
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
}
