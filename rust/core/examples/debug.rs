use thruster_biped_core::*;
fn main() {
    let a: Vec<f64> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let design = GaitDesign { step_half_angle: a[0], torso_lean: a[1], swing_clearance: a[2], degree: 6, nominal_stance_velocity: a[3] };
    let gait = design.design().unwrap();
    let mut model = BipedModel::default();
    model.thrusters[0].max_thrust = 100.0;
    let sys = Biped::new(model, gait, ControlParams::default(), SimSettings::default()).unwrap();
    let o = sys.orbit();
    if !o.reaches_impact() { println!("orbit stalls"); return; }
    let start = sys.nominal_start();
    let law = VelocityRecoveryThrust::default();
    let level = law.level(&sys, &start).unwrap();
    print!("v0 {:.3} vmid {:.3} v1 {:.3} post {:.3} period {:.3} | level {:.3} ({:.1} N) ", o.stance_velocity(0.0), o.stance_velocity(0.5), o.stance_velocity(1.0), start.qde[0], o.step_period, level, level*100.0);
    let mut l = VelocityRecoveryThrust::default();
    let r = simulate(&sys, &start, 20, &mut l, false).unwrap();
    let maxr = r.steps.iter().map(|s| s.window.max_friction_ratio).fold(0./0., f64::max);
    let peak = r.steps.iter().map(|s| s.window.peak_thrust).fold(0./0., f64::max);
    let ssm = r.steps.iter().filter_map(|s| s.single_support.as_ref()).map(|s| s.min_friction_margin).fold(1e9, f64::min);
    let tq = r.steps.iter().filter_map(|s| s.single_support.as_ref()).map(|s| s.peak_torque).fold(0.0, f64::max);
    println!("| steps {} term {:?} peakT {:.1} ratio {:.3} ssmargin {:.3} torque {:.2}", r.completed_steps(), r.termination, peak, maxr, ssm, tq);
    let mut z = ZeroThrust;
    let r = simulate(&sys, &start, 20, &mut z, false).unwrap();
    println!("   zero thrust: steps {} term {:?}", r.completed_steps(), r.termination);
}
