//! Immutable physical parameters of the biped (the `mjModel` of this crate).
//!
//! Sign conventions (see docs/MODEL.md): the robot walks towards +x, y points up.
//! Every link angle is measured from the vertical, clockwise positive, so that a leg with
//! absolute angle `phi` has its foot at `hip - l (sin phi, cos phi)` and the torso mass sits at
//! `hip + l_T (sin phi_T, cos phi_T)`. With `q = (q1, q2, q3)` the absolute angles are
//! `phi_stance = q1`, `phi_swing = q1 + q2`, `phi_torso = q1 + q2 + q3`; `q1 > 0` means the hip is
//! ahead of the stance foot and `phi_torso > 0` is a forward lean.

use crate::error::{parse_named, require_positive, BipedError};

/// One thruster fixed to the torso.
#[derive(Clone, Debug, PartialEq)]
pub struct Thruster {
    /// Distance of the mount point from the hip along the torso axis \[m\] (default: 0.30, at the torso mass).
    pub mount_axial: f64,
    /// Offset of the mount point from the torso axis, along the torso's forward normal \[m\] (default: 0.0).
    pub mount_normal: f64,
    /// Direction of positive thrust in the torso frame: angle from the torso axis (hip towards torso mass),
    /// clockwise positive, i.e. towards the forward normal \[rad\] (default: pi, pushing along the torso
    /// towards the hip, the paper's "thrust along the torso link").
    pub direction: f64,
    /// Largest thrust magnitude \[N\] (default: 60.0).
    pub max_thrust: f64,
    /// Whether the thrust may take both signs (`[-max, max]`) or only `[0, max]` (default: false).
    pub bidirectional: bool,
    /// Disk area of the fan, for the energy model only [m^2] (default: 3.85e-3, a 70 mm ducted
    /// fan).
    pub disk_area: f64,
    /// Figure of merit of the fan, ideal induced power over shaft power, for the energy model only
    /// \[1\] (default: 0.7).
    pub figure_of_merit: f64,
}

/// Density of air for the thrusters' energy model [kg/m^3] (sea level, 15 C).
pub const AIR_DENSITY: f64 = 1.225;

impl Default for Thruster {
    fn default() -> Self {
        Self {
            mount_axial: 0.30,
            mount_normal: 0.0,
            direction: std::f64::consts::PI,
            max_thrust: 60.0,
            bidirectional: false,
            disk_area: std::f64::consts::PI * 0.035 * 0.035,
            figure_of_merit: 0.7,
        }
    }
}

impl Thruster {
    /// Lowest admissible thrust \[N\]: `-max_thrust` when bidirectional, else 0.
    pub fn min_thrust(&self) -> f64 {
        if self.bidirectional {
            -self.max_thrust
        } else {
            0.0
        }
    }

    /// Electrical-side power to hold a static thrust `|thrust|` \[W\], by momentum theory:
    /// `|F|^(3/2) / (FM sqrt(2 rho A))` (docs/MODEL.md §4, energy). A model of what thrust costs,
    /// not part of the dynamics.
    pub fn power(&self, thrust: f64) -> f64 {
        let f = thrust.abs();
        f * f.sqrt() / (self.figure_of_merit * (2.0 * AIR_DENSITY * self.disk_area).sqrt())
    }

    /// Thrust saturated to this thruster's range \[N\].
    pub fn saturate(&self, thrust: f64) -> f64 {
        thrust.clamp(self.min_thrust(), self.max_thrust)
    }
}

/// A named set of thrusters (the env's `thrusters` keyword takes these names).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ThrusterPreset {
    /// The paper's single one-way thruster along the torso, pushing towards the hip
    /// ([`Thruster::default`]).
    #[default]
    Paper,
    /// Two one-way thrusters at the torso mass, their directions [`PAIR_SPLAY`] either side of the
    /// paper's: together they push along the torso as the paper's does, and in different shares
    /// they tilt the net force forwards or backwards (each net force in their cone has one split).
    Pair,
    /// The paper's thruster and the pair's two, all at the torso mass: a net force in the pair's
    /// cone can be made in many ways (a force along the torso by the middle one alone, or by the
    /// outer two), so the allocation is redundant.
    Trio,
}

/// Angle of each thruster of [`ThrusterPreset::Pair`] from the paper's direction \[rad\] (30 degrees).
pub const PAIR_SPLAY: f64 = std::f64::consts::FRAC_PI_6;

impl ThrusterPreset {
    /// Every preset.
    pub const ALL: [ThrusterPreset; 3] = [Self::Paper, Self::Pair, Self::Trio];

    /// Name accepted by [`ThrusterPreset::parse`].
    pub fn as_str(&self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Pair => "pair",
            Self::Trio => "trio",
        }
    }

    /// Parses `"paper"`, `"pair"` or `"trio"`.
    pub fn parse(name: &str) -> Result<Self, BipedError> {
        parse_named(Self::ALL, Self::as_str, "thrusters", "thruster preset", ", or a list of thrusters", name)
    }

    /// The preset's thrusters, each with the thrust limit `max_thrust` \[N\].
    pub fn thrusters(&self, max_thrust: f64) -> Vec<Thruster> {
        let paper = Thruster { max_thrust, ..Thruster::default() };
        match self {
            Self::Paper => vec![paper],
            Self::Pair => [-PAIR_SPLAY, PAIR_SPLAY].iter().map(|d| Thruster { direction: paper.direction + d, ..paper.clone() }).collect(),
            Self::Trio => {
                [0.0, -PAIR_SPLAY, PAIR_SPLAY].iter().map(|d| Thruster { direction: paper.direction + d, ..paper.clone() }).collect()
            }
        }
    }
}

/// Physical parameters of the planar three-link biped with torso thrusters (paper, Table 1).
#[derive(Clone, Debug, PartialEq)]
pub struct BipedModel {
    /// Torso point mass \[kg\] (default: 0.300).
    pub torso_mass: f64,
    /// Hip point mass \[kg\] (default: 0.200).
    pub hip_mass: f64,
    /// Point mass of each leg \[kg\] (default: 0.100).
    pub leg_mass: f64,
    /// Leg length, hip to point foot \[m\] (default: 0.6325).
    pub leg_length: f64,
    /// Distance from the hip to each leg's point mass \[m\] (default: 0.31625, the leg midpoint).
    pub leg_com: f64,
    /// Distance from the hip to the torso point mass \[m\] (default: 0.30).
    pub torso_com: f64,
    /// Gravitational acceleration [m/s^2] (default: 9.81).
    pub gravity: f64,
    /// Static Coulomb friction coefficient of the ground (default: 0.3).
    pub friction: f64,
    /// Saturation of each hip torque u2, u3 [N m] (default: 5.0, well above the gait's needs).
    pub torque_limit: f64,
    /// Thrusters fixed to the torso (default: [`ThrusterPreset::Paper`], one [`Thruster::default`]).
    /// They act in the double-support window, and in single support too when the simulator is
    /// given a thrust there (the env's `thrust_phases="gait"`).
    pub thrusters: Vec<Thruster>,
}

impl Default for BipedModel {
    fn default() -> Self {
        Self {
            torso_mass: 0.300,
            hip_mass: 0.200,
            leg_mass: 0.100,
            leg_length: 0.6325,
            leg_com: 0.6325 / 2.0,
            torso_com: 0.30,
            gravity: 9.81,
            friction: 0.3,
            torque_limit: 5.0,
            thrusters: vec![Thruster::default()],
        }
    }
}

impl BipedModel {
    /// Total mass \[kg\].
    pub fn total_mass(&self) -> f64 {
        self.torso_mass + self.hip_mass + 2.0 * self.leg_mass
    }

    /// Checks that every parameter is finite and physically meaningful.
    pub fn validate(&self) -> Result<(), BipedError> {
        require_positive(&[
            ("torso_mass", self.torso_mass),
            ("hip_mass", self.hip_mass),
            ("leg_mass", self.leg_mass),
            ("leg_length", self.leg_length),
            ("torso_com", self.torso_com),
            ("gravity", self.gravity),
            ("friction", self.friction),
            ("torque_limit", self.torque_limit),
        ])?;
        if !self.leg_com.is_finite() || self.leg_com <= 0.0 || self.leg_com > self.leg_length {
            return Err(BipedError::InvalidParameter {
                name: "leg_com",
                reason: format!("must lie in (0, leg_length], got {}", self.leg_com),
            });
        }
        if self.thrusters.is_empty() {
            return Err(BipedError::InvalidParameter { name: "thrusters", reason: "at least one thruster is needed".into() });
        }
        for t in &self.thrusters {
            let finite = [t.mount_axial, t.mount_normal, t.direction, t.max_thrust].iter().all(|v| v.is_finite());
            if !finite || t.max_thrust < 0.0 {
                return Err(BipedError::InvalidParameter {
                    name: "thrusters",
                    reason: format!("thruster parameters must be finite with max_thrust >= 0, got {t:?}"),
                });
            }
            let energy_model_valid = t.disk_area.is_finite() && t.disk_area > 0.0 && t.figure_of_merit > 0.0 && t.figure_of_merit <= 1.0;
            if !energy_model_valid {
                return Err(BipedError::InvalidParameter {
                    name: "thrusters",
                    reason: format!("disk_area must be finite and > 0, figure_of_merit in (0, 1], got {t:?}"),
                });
            }
        }
        Ok(())
    }
}
