//! The paper's Fig. 9 claim: under each ERG torque-limit preset, does the DS window restore the
//! orbit after each single support? For every preset, from the scenario start
//! (`studies::fig9::scenario_start(seed, 0.5)`) and from the nominal start, `steps` gait steps under the
//! NMPC (full mode and thrust only, each with [`NmpcParams::for_system`] and with
//! [`NmpcParams::torque_limited`]), the default thrust law and zero thrust. Per walk: steps walked,
//! window-end invariance error (mean and at steps 1 / 5 / 10 / last), the window-start
//! (post-impact) error, the pre-impact invariance error (how far single support has left the
//! orbit; mean and last), the peak single-support output error `|y|`, the peak applied and commanded
//! single-support torque, and the smallest friction margin / normal force of the windows and of
//! the single supports.
//!
//! `cargo run --release --example erg_nmpc -- [steps=30] [seed=0] [ss|both|sweep]`
//!
//! `ss` (default): the presets limit single support only (`studies::fig9::preset_system`; the window
//! keeps the 5 N m actuator limit, the paper's reading). `both`: the presets limit the window too
//! (`studies::fig9::preset_system_both_phases`). `sweep`: single-support limits below the presets
//! (0.70 to 0.40 N m, window 5 N m), full-mode NMPC and default law only.

use thruster_biped_core::studies::fig9::{preset_system, preset_system_both_phases, scenario_start};
use thruster_biped_core::{
    decode_action, ds_interval, single_support, ActionMode, Biped, BipedState, ControlParams, DsAction, Nmpc, NmpcParams, Phase, PhaseTag,
    ThrustLaw, TorqueLimitPreset, Trajectory, VelocityRecoveryThrust, ZeroThrust,
};

/// A walk's figures.
struct Walk {
    /// Window-end invariance error of each step.
    errors: Vec<f64>,
    /// Parts `(|y|, |y'|, q1' - q1'_nominal)` of the last window-end error.
    last_parts: Option<(f64, f64, f64)>,
    /// Invariance error at each window's start (the post-impact, relabelled state).
    post_impact: Vec<f64>,
    /// Invariance error of the pre-impact state of each completed single support.
    pre_impact: Vec<f64>,
    /// Largest single-support output error `max |q_a - h_d(theta)|` [rad].
    peak_ss_output: f64,
    /// Largest applied / commanded single-support hip torque [N m].
    peak_ss_torque: f64,
    peak_ss_commanded: f64,
    /// Smallest window friction margin and stance normal force [N].
    min_margin: f64,
    min_normal: f64,
    /// Smallest single-support stance friction margin [N].
    min_ss_margin: f64,
    completed: usize,
    end: String,
}

enum Policy {
    Nmpc(Box<Nmpc>),
    Law(Box<dyn ThrustLaw>),
}

fn walk(sys: &Biped, start: &BipedState, steps: usize, mut policy: Policy) -> Walk {
    let mut s = start.clone();
    let mut w = Walk {
        errors: vec![],
        last_parts: None,
        post_impact: vec![],
        pre_impact: vec![],
        peak_ss_output: 0.0,
        peak_ss_torque: 0.0,
        peak_ss_commanded: 0.0,
        min_margin: f64::INFINITY,
        min_normal: f64::INFINITY,
        min_ss_margin: f64::INFINITY,
        completed: 0,
        end: "walked".into(),
    };
    for _ in 0..steps {
        w.post_impact.push(sys.invariance_error(&s).total);
        while let Phase::Window { .. } = s.phase {
            let (thrust, torque) = match &mut policy {
                Policy::Nmpc(n) => {
                    let d = decode_action(sys.model(), n.params.mode, &n.decide(sys, &s).unwrap().action).unwrap();
                    (d.thrust, d.hip_torque)
                }
                Policy::Law(law) => {
                    let mut t = vec![0.0; sys.model().thrusters.len()];
                    law.window_thrust(sys, &s, &mut t).unwrap();
                    (t, thruster_biped_core::HipTorque::Builtin)
                }
            };
            let out = ds_interval(sys, &s, &DsAction { thrust: &thrust, hip_torque: torque }, None).unwrap();
            w.min_margin = w.min_margin.min(out.min_friction_margin);
            w.min_normal = w.min_normal.min(out.min_stance_normal);
            if let Some(t) = out.termination {
                w.end = format!("window: {} in step {}", t.as_str(), w.errors.len() + 1);
                return w;
            }
            s = out.state;
        }
        let e = sys.invariance_error(&s);
        w.errors.push(e.total);
        w.last_parts = Some((e.output, e.output_rate, e.phase_velocity));
        let mut traj = Trajectory::default();
        let ss = single_support(sys, &s, Some(&mut traj)).unwrap();
        w.peak_ss_torque = w.peak_ss_torque.max(ss.peak_torque);
        w.peak_ss_output = w.peak_ss_output.max(ss.peak_output_error);
        w.peak_ss_commanded = w.peak_ss_commanded.max(ss.peak_commanded_torque);
        w.min_ss_margin = w.min_ss_margin.min(ss.min_friction_margin);
        if let Some(t) = ss.termination {
            w.end = format!("SS: {} in step {} (window-end q1' {:.2} rad/s)", t.as_str(), w.errors.len(), s.qd()[0]);
            return w;
        }
        // The last single-support sample is the pre-impact state (recorded at the located event).
        let last = traj.samples.iter().rev().find(|x| x.phase == PhaseTag::SingleSupport).expect("single-support samples");
        let mut pre = s.clone();
        pre.qe = last.qe;
        pre.qde = last.qde;
        w.pre_impact.push(sys.invariance_error(&pre).total);
        s = ss.state;
        w.completed += 1;
    }
    w
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let steps: usize = a.first().map_or(30, |s| s.parse().expect("steps"));
    let seed: u64 = a.get(1).map_or(0, |s| s.parse().expect("seed"));
    let mode = a.get(2).map_or("ss", String::as_str);
    if !["ss", "both", "sweep"].contains(&mode) {
        panic!("third argument must be `ss`, `both` or `sweep`, got {mode:?}");
    }
    let both = mode == "both";
    let picks: Vec<usize> = [1, 5, 10, steps].into_iter().filter(|&k| k <= steps).collect();
    let picks_label = picks.iter().map(|k| k.to_string()).collect::<Vec<_>>().join(" / ");
    println!(
        "{steps} steps, seed {seed}, presets limit {}",
        match mode {
            "both" => "both phases (window and single support)",
            "sweep" => "single support only (window: 5 N m actuator limit), limits below the presets",
            _ => "single support only (window: 5 N m actuator limit)",
        }
    );
    println!(
        "| preset | SS / DS limit [N m] | start | DS policy | walked | window-end error, steps {picks_label} | mean | last window end abs(y) / abs(y') / dq1' | post-impact error mean | pre-impact error mean / last | peak SS abs(y) [rad] | peak SS u applied / cmd [N m] | min window margin / normal [N] | min SS margin [N] |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let cases: Vec<(String, Biped)> = if mode == "sweep" {
        [0.70, 0.65, 0.60, 0.55, 0.50, 0.45, 0.40]
            .into_iter()
            .map(|u| {
                let base = Biped::default();
                let control = ControlParams { single_support_torque_limit: u, ..*base.control() };
                (format!("SS {u:.2}"), base.with_control(control).expect("a positive limit is valid"))
            })
            .collect()
    } else {
        TorqueLimitPreset::ALL
            .into_iter()
            .map(|preset| {
                let base = Biped::default();
                let sys = if both { preset_system_both_phases(&base, preset, true) } else { preset_system(&base, preset, true) };
                (preset.name().to_string(), sys)
            })
            .collect()
    };
    for (case, sys) in &cases {
        let sys = sys.clone();
        for (start_name, start) in [
            (format!("scenario {seed}"), scenario_start(&sys, seed, 0.5).expect("the scenario start is regular")),
            ("nominal".to_string(), sys.nominal_start()),
        ] {
            let nmpc = |p: NmpcParams| Policy::Nmpc(Box::new(Nmpc::new(&sys, p).unwrap()));
            let mut policies = vec![
                ("NMPC full, for_system", nmpc(NmpcParams::for_system(&sys, ActionMode::Full))),
                ("NMPC full, torque_limited", nmpc(NmpcParams::torque_limited(ActionMode::Full))),
                ("NMPC thrust, for_system", nmpc(NmpcParams::for_system(&sys, ActionMode::Thrust))),
                ("NMPC thrust, torque_limited", nmpc(NmpcParams::torque_limited(ActionMode::Thrust))),
                ("default law", Policy::Law(Box::new(VelocityRecoveryThrust::default()))),
                ("zero thrust", Policy::Law(Box::new(ZeroThrust))),
            ];
            if mode == "sweep" {
                policies.retain(|(name, _)| *name == "NMPC full, for_system" || *name == "default law");
            }
            for (name, policy) in policies {
                let w = walk(&sys, &start, steps, policy);
                let at = |k: usize| w.errors.get(k - 1).map_or("-".to_string(), |v| format!("{v:.4}"));
                let errors = picks.iter().map(|&k| at(k)).collect::<Vec<_>>().join(" / ");
                let parts = w.last_parts.map_or("-".to_string(), |(a, b, c)| format!("{a:.4} / {b:.3} / {c:+.3}"));
                let pre_last = w.pre_impact.last().map_or("-".to_string(), |v| format!("{v:.4}"));
                println!(
                    "| {} | {:.2} / {:.2} | {start_name} | {name} | {} of {steps}{} | {errors} | {:.4} | {parts} | {:.4} | {:.4} / {pre_last} | {:.4} | {:.4} / {:.4} | {:.2} / {:.2} | {:.2} |",
                    case,
                    sys.single_support_torque_limit(),
                    sys.model().torque_limit,
                    w.completed,
                    if w.end == "walked" { String::new() } else { format!(" ({})", w.end) },
                    mean(&w.errors),
                    mean(&w.post_impact),
                    mean(&w.pre_impact),
                    w.peak_ss_output,
                    w.peak_ss_torque,
                    w.peak_ss_commanded,
                    w.min_margin,
                    w.min_normal,
                    w.min_ss_margin,
                );
            }
        }
    }
}
