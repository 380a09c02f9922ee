//! The immutable system (the `mjModel` of this crate): physical model, gait, controller gains,
//! ERG parameters and simulator settings, validated once, plus the nominal orbit derived from them.

use crate::control::erg::{self, GovernorParams};
use crate::control::hzd::ControlParams;
use crate::control::invariance::{invariance_error, InvarianceError};
use crate::control::zero_dynamics::NominalOrbit;
use crate::error::{require_positive, BipedError};
use crate::model::gait::Gait;
use crate::model::params::BipedModel;
use crate::model::state::{BipedState, Phase};
use crate::physics::impact::apply_swing_impact;
use crate::physics::kinematics::pinned_to_floating;

/// Numerical and timing settings of the hybrid simulator.
#[derive(Clone, Debug, PartialEq)]
pub struct SimSettings {
    /// Runge-Kutta step in single support \[s\] (default: 2e-3; the step-size study in docs/MODEL.md §7
    /// puts its impact-time error at 1.1e-8 s with the ERG on).
    pub ss_step: f64,
    /// Length of one DS control interval, the env's step \[s\] (default: 2e-3).
    pub ds_interval: f64,
    /// Runge-Kutta substeps per DS control interval (default: 4, i.e. 0.5 ms).
    pub ds_substeps: u32,
    /// Control intervals per DS window; window length = `ds_interval * window_intervals` (default: 10, 20 ms).
    pub window_intervals: u32,
    /// Baumgarte time constant holding the feet in contact \[s\] (default: 2e-3).
    pub contact_time_constant: f64,
    /// Longest single-support phase before the step counts as stalled \[s\] (default: 3.0).
    pub max_step_duration: f64,
    /// Hip height below which the robot has fallen \[m\] (default: 0.4).
    pub min_hip_height: f64,
    /// Time tolerance of event location \[s\] (default: 1e-12).
    pub event_tolerance: f64,
    /// Height the swing foot must reach in the second half of the step before its touchdown guard
    /// is armed \[m\] (default: 0.002). Rigid equal legs scuff the ground once near mid-stance; this
    /// keeps that scuff from counting as a step.
    pub touchdown_arm_height: f64,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            ss_step: 2e-3,
            ds_interval: 2e-3,
            ds_substeps: 4,
            window_intervals: 10,
            contact_time_constant: 2e-3,
            max_step_duration: 3.0,
            min_hip_height: 0.4,
            event_tolerance: 1e-12,
            touchdown_arm_height: 0.002,
        }
    }
}

impl SimSettings {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), BipedError> {
        require_positive(&[
            ("ss_step", self.ss_step),
            ("ds_interval", self.ds_interval),
            ("contact_time_constant", self.contact_time_constant),
            ("max_step_duration", self.max_step_duration),
            ("event_tolerance", self.event_tolerance),
        ])?;
        if self.ds_substeps == 0 || self.window_intervals == 0 {
            return Err(BipedError::InvalidParameter { name: "ds_substeps/window_intervals", reason: "must be >= 1".into() });
        }
        if !self.touchdown_arm_height.is_finite() || self.touchdown_arm_height < 0.0 {
            return Err(BipedError::InvalidParameter { name: "touchdown_arm_height", reason: "must be finite and >= 0".into() });
        }
        if !self.min_hip_height.is_finite() {
            return Err(BipedError::InvalidParameter { name: "min_hip_height", reason: "must be finite".into() });
        }
        Ok(())
    }

    /// Window length \[s\].
    pub fn window_duration(&self) -> f64 {
        self.ds_interval * self.window_intervals as f64
    }
}

/// The immutable system: model, gait, controller gains, ERG parameters and settings, plus the
/// nominal orbit derived from them. Its parts are validated once, by the constructors, and read
/// through accessors; a changed part makes a new system (`with_*`), so every `Biped` is valid and
/// its orbit belongs to its model and gait.
#[derive(Clone, Debug)]
pub struct Biped {
    model: BipedModel,
    gait: Gait,
    control: ControlParams,
    settings: SimSettings,
    governor: GovernorParams,
    orbit: NominalOrbit,
}

impl Default for Biped {
    fn default() -> Self {
        Self::new(BipedModel::default(), Gait::default_gait(), ControlParams::default(), SimSettings::default())
            .expect("the default system is valid")
    }
}

impl Biped {
    /// Validates the parts and derives the nominal orbit; the governor is on with
    /// [`GovernorParams::default`].
    pub fn new(model: BipedModel, gait: Gait, control: ControlParams, settings: SimSettings) -> Result<Self, BipedError> {
        Self::with_parts(model, gait, control, settings, GovernorParams::default())
    }

    /// [`Biped::new`] with the governor parameters too.
    pub fn with_parts(
        model: BipedModel,
        gait: Gait,
        control: ControlParams,
        settings: SimSettings,
        governor: GovernorParams,
    ) -> Result<Self, BipedError> {
        model.validate()?;
        gait.validate()?;
        settings.validate()?;
        control.validate()?;
        governor.validate()?;
        let orbit = NominalOrbit::new(&model, &gait);
        Ok(Self { model, gait, control, settings, governor, orbit })
    }

    /// The same system with the physical model `model` (validated; the orbit derived again).
    pub fn with_model(self, model: BipedModel) -> Result<Self, BipedError> {
        Self::with_parts(model, self.gait, self.control, self.settings, self.governor)
    }

    /// The same system with the gait `gait` (validated; the orbit derived again).
    pub fn with_gait(self, gait: Gait) -> Result<Self, BipedError> {
        Self::with_parts(self.model, gait, self.control, self.settings, self.governor)
    }

    /// The same system with the controller gains `control` (validated).
    pub fn with_control(mut self, control: ControlParams) -> Result<Self, BipedError> {
        control.validate()?;
        self.control = control;
        Ok(self)
    }

    /// The same system with the simulator settings `settings` (validated).
    pub fn with_settings(mut self, settings: SimSettings) -> Result<Self, BipedError> {
        settings.validate()?;
        self.settings = settings;
        Ok(self)
    }

    /// The same system with the governor parameters `governor` (validated).
    pub fn with_governor(mut self, governor: GovernorParams) -> Result<Self, BipedError> {
        governor.validate()?;
        self.governor = governor;
        Ok(self)
    }

    /// Physical parameters.
    #[inline]
    pub fn model(&self) -> &BipedModel {
        &self.model
    }

    /// Virtual constraints and nominal speed.
    #[inline]
    pub fn gait(&self) -> &Gait {
        &self.gait
    }

    /// PD gains of the joint controller.
    #[inline]
    pub fn control(&self) -> &ControlParams {
        &self.control
    }

    /// Integration and timing settings.
    #[inline]
    pub fn settings(&self) -> &SimSettings {
        &self.settings
    }

    /// Explicit reference governor of the single-support controller.
    #[inline]
    pub fn governor(&self) -> &GovernorParams {
        &self.governor
    }

    /// The invariance error of `state` against this system's gait and nominal orbit.
    pub fn invariance_error(&self, state: &BipedState) -> InvarianceError {
        invariance_error(&self.gait, &self.orbit, state)
    }

    /// Effective hip-torque limit of the single-support controller [N m]:
    /// `min(control.single_support_torque_limit, model.torque_limit)`. The plain law saturates at it
    /// and the governor takes it as `u_max`; the DS window (built-in controller and decoded
    /// full-mode torques) is held to `model.torque_limit` only.
    #[inline]
    pub fn single_support_torque_limit(&self) -> f64 {
        self.control.single_support_torque_limit.min(self.model.torque_limit)
    }

    /// The nominal orbit (zero dynamics through the gait's nominal start).
    pub fn orbit(&self) -> &NominalOrbit {
        &self.orbit
    }

    /// A single-support state on the zero-dynamics manifold at phase `theta` with stance velocity
    /// `q1_dot`, stance foot at the origin.
    pub fn state_on_manifold(&self, theta: f64, q1_dot: f64) -> BipedState {
        let (q, qd) = self.gait.state_on_manifold(theta, q1_dot);
        let (qe, qde) = pinned_to_floating(&self.model, &q, &qd, 0.0);
        let governor = erg::initial_reference(&self.governor, &self.gait, &q, &qd);
        BipedState { qe, qde, stance_anchor: 0.0, rear_anchor: None, phase: Phase::SingleSupport, time: 0.0, gait_steps: 0, governor }
    }

    /// The nominal start of a step: the nominal orbit just before impact (`theta = 1`), through the
    /// impact map and relabelling, at the beginning of the DS window. The new stance foot is at the
    /// origin.
    pub fn nominal_start(&self) -> BipedState {
        let pre = self.state_on_manifold(1.0, self.orbit.stance_velocity(1.0));
        let (mut state, _) = apply_swing_impact(&self.model, &pre).expect("the nominal orbit reaches its impact");
        let shift = state.stance_anchor;
        state.qe[3] -= shift;
        state.stance_anchor = 0.0;
        state.rear_anchor = state.rear_anchor.map(|x| x - shift);
        state.gait_steps = 0;
        state
    }
}
